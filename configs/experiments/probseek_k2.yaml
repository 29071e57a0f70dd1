# PROBSEEK's k2 (the original's supplementary sweep, REFERENCE section 6; its
# best was 8, the paper's value), standard configuration: 40 pucks of 2 colours.
description: "PROBSEEK k2 in {1, 2, 4, 8, 16}, 2 colours"
base: ../probseek.yaml
grid:
  behaviour.params.k2: [1, 2, 4, 8, 16]
trials: 20
steps: 100000
