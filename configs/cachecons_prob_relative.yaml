# CACHECONS, probabilistic cache selection on the size difference (d/(8+d))^2
description: "CACHECONS, probabilistic cache selection on the size difference (d/(8+d))^2"
behaviour:
  name: cachecons
  params: {selection: prob_relative, k_relative: 8.0}
pucks: {count: 40, colours: 2}
robots: {count: 4}
steps: 100000
seed: 0

