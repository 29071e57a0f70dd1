# CACHECONS with periodic memory erasing: each robot erases its caches with probability 0.001 per step (supplementary material)
description: "CACHECONS with memory erasing, probability 0.001 per step"
behaviour:
  name: cachecons
  params: {forget_prob: 0.001}
pucks: {count: 40, colours: 2}
robots: {count: 4}
steps: 100000
seed: 0
