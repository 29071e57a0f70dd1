# PROBSEEK, 40 pucks of 8 colours
description: "PROBSEEK, 40 pucks of 8 colours"
behaviour:
  name: probseek
  params: {}
pucks: {count: 40, colours: 8}
robots: {count: 4}
steps: 100000
seed: 0

