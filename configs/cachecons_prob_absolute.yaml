# CACHECONS, probabilistic cache selection (s/(40+s))^2
description: "CACHECONS, probabilistic cache selection (s/(40+s))^2"
behaviour:
  name: cachecons
  params: {selection: prob_absolute, k_absolute: 40.0}
pucks: {count: 40, colours: 2}
robots: {count: 4}
steps: 100000
seed: 0

