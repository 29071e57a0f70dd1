# The arena's size (REFERENCE section 6): CACHECONS in arenas 1, 2, 4 and 8
# times as wide, 40 pucks of 2 colours, 4 robots.
description: "CACHECONS in arenas of scale 1, 2, 4 and 8"
base: ../standard.yaml
grid:
  arena.scale: [1, 2, 4, 8]
trials: 20
steps: 100000
