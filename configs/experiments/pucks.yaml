# The number of pucks (the paper's supplementary material, REFERENCE section 6):
# PROBSEEK and CACHECONS with 20, 40, 80 and 160 pucks of 2 colours, 4 robots,
# the scale-1 arena, paired by seed.  The paper: "the gap in performance between
# CACHECONS and PROBSEEK appears to widen as the number of pucks is increased".
description: "PROBSEEK and CACHECONS with 20, 40, 80 and 160 pucks, 2 colours"
base: ../standard.yaml
grid:
  behaviour.name: [probseek, cachecons]
  pucks.count: [20, 40, 80, 160]
trials: 20
steps: 100000
