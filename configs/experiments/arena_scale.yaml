# The arena's size (the paper's supplementary material, REFERENCE section 6):
# PROBSEEK and CACHECONS in arenas 1, 2, 4 and 8 times as wide, 40 pucks of
# 2 colours, 4 robots, paired by seed.  The paper: "increasing the size of the
# environment also appears to impact PROBSEEK more profoundly".
description: "PROBSEEK and CACHECONS in arenas of scale 1, 2, 4 and 8"
base: ../standard.yaml
grid:
  behaviour.name: [probseek, cachecons]
  arena.scale: [1, 2, 4, 8]
trials: 20
steps: 100000
