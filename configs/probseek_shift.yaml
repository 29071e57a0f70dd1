# PROBSEEK under cluster shifts every 10,000 steps, one colour
description: "PROBSEEK under cluster shifts every 10,000 steps, one colour"
behaviour:
  name: probseek
  params: {}
pucks: {count: 40, colours: 1}
robots: {count: 4}
steps: 100000
seed: 0
disturbances: {shift_every: 10000, shift_distance_m: 1.0}
