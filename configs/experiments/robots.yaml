# The number of robots (the paper's supplementary material, REFERENCE section 6):
# PROBSEEK and CACHECONS with 1, 2, 3, 4, 7, 8 and 64 robots, 40 pucks of
# 2 colours, the scale-1 arena, paired by seed.  The authors ran {1, 2, 4, 8},
# then {3, 7}, then 64 ("we ... identified the number at which peak performance
# was achieved").  64 robots start crowded: drawn anywhere, then pushed apart
# (platforms/pybullet_sim/placement.py).
description: "PROBSEEK and CACHECONS with 1, 2, 3, 4, 7, 8 and 64 robots"
base: ../standard.yaml
grid:
  behaviour.name: [probseek, cachecons]
  robots.count: [1, 2, 3, 4, 7, 8, 64]
trials: 20
steps: 100000
