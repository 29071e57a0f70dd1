# CACHECONS under cluster shifts every 10,000 steps, one colour (supplementary material)
description: "CACHECONS under cluster shifts every 10,000 steps, one colour (supplementary material)"
behaviour:
  name: cachecons
  params: {}
pucks: {count: 40, colours: 1}
robots: {count: 4}
steps: 100000
seed: 0
disturbances: {shift_every: 10000, shift_distance_m: 1.0}
