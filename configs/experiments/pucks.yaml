# The number of pucks (REFERENCE section 6): CACHECONS with 20, 40, 80 and 160
# pucks of 2 colours, otherwise the standard configuration.
description: "CACHECONS with 20, 40, 80 and 160 pucks, 2 colours"
base: ../standard.yaml
grid:
  pucks.count: [20, 40, 80, 160]
trials: 20
steps: 100000
