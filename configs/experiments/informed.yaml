# Informed caches (section 4.3, Fig. 12): CACHECONS against CACHECONS_INFORMED
# (every robot's caches preset on a circle of 6/8 of the arena width, never
# reassigned) at 2, 4 and 8 colours, paired by seed.
description: "CACHECONS against CACHECONS_INFORMED at 2, 4 and 8 colours (Fig. 12)"
base: ../standard.yaml
conditions:
  - {label: "CACHECONS, 2 colours", behaviour.name: cachecons, pucks.colours: 2}
  - {label: "CACHECONS_INFORMED, 2 colours", behaviour.name: cachecons, behaviour.params.n_informed: 4, pucks.colours: 2}
  - {label: "CACHECONS, 4 colours", behaviour.name: cachecons, pucks.colours: 4}
  - {label: "CACHECONS_INFORMED, 4 colours", behaviour.name: cachecons, behaviour.params.n_informed: 4, pucks.colours: 4}
  - {label: "CACHECONS, 8 colours", behaviour.name: cachecons, pucks.colours: 8}
  - {label: "CACHECONS_INFORMED, 8 colours", behaviour.name: cachecons, behaviour.params.n_informed: 4, pucks.colours: 8}
trials: 20
steps: 100000
