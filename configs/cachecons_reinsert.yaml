# CACHECONS under random reinsertion of all pucks every 10,000 steps, one colour
description: "CACHECONS under random reinsertion of all pucks every 10,000 steps, one colour"
behaviour:
  name: cachecons
  params: {}
pucks: {count: 40, colours: 1}
robots: {count: 4}
steps: 100000
seed: 0
disturbances: {shuffle_every: 10000}
