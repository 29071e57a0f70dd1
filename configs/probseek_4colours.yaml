# PROBSEEK, 40 pucks of 4 colours
description: "PROBSEEK, 40 pucks of 4 colours"
behaviour:
  name: probseek
  params: {}
pucks: {count: 40, colours: 4}
robots: {count: 4}
steps: 100000
seed: 0

