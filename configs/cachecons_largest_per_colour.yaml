# CACHECONS considering the largest cluster of every colour as a cache (the original code) instead of L (the paper)
description: "CACHECONS considering the largest cluster of every colour as a cache (the original code) instead of L (the paper)"
behaviour:
  name: cachecons
  params: {candidate: largest_per_colour}
pucks: {count: 40, colours: 2}
robots: {count: 4}
steps: 100000
seed: 0

