# The number of robots (REFERENCE section 6): CACHECONS with 1, 2, 4 and 8
# robots, 40 pucks of 2 colours.
description: "CACHECONS with 1, 2, 4 and 8 robots"
base: ../standard.yaml
grid:
  robots.count: [1, 2, 4, 8]
trials: 20
steps: 100000
