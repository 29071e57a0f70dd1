# CACHECONS with memory erasing (probability 0.001 per step) under cluster shifts every 10,000 steps
description: "CACHECONS with memory erasing (probability 0.001 per step) under cluster shifts every 10,000 steps"
behaviour:
  name: cachecons
  params: {forget_prob: 0.001}
pucks: {count: 40, colours: 1}
robots: {count: 4}
steps: 100000
seed: 0
disturbances: {shift_every: 10000, shift_distance_m: 1.0}
