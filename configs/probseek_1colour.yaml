# PROBSEEK, 40 pucks of one colour (section 4.2.1)
description: "PROBSEEK, 40 pucks of one colour (section 4.2.1)"
behaviour:
  name: probseek
  params: {}
pucks: {count: 40, colours: 1}
robots: {count: 4}
steps: 100000
seed: 0

