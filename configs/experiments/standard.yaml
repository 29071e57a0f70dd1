# The paper's standard comparison (section 4.2.1, Figs. 7-9): BHD, PROBSEEK and
# CACHECONS on 40 pucks of one colour, 4 robots, 100,000 steps, 20 paired trials.
description: "BHD, PROBSEEK and CACHECONS, 1 colour (Figs. 7-9)"
base: ../standard.yaml
conditions:
  - {label: BHD, behaviour.name: bhd, pucks.colours: 1}
  - {label: PROBSEEK, behaviour.name: probseek, pucks.colours: 1}
  - {label: CACHECONS, behaviour.name: cachecons, pucks.colours: 1}
trials: 20
steps: 100000
