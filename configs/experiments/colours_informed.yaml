# The colour-count sweep and informed caches in one sweep, for the committed
# reproduction: PROBSEEK, CACHECONS, CacheCons_Ignore and CACHECONS_INFORMED at
# 2, 4 and 8 colours, paired by seed. It holds every condition of informed.yaml
# and the 2-8 colour ones of colours.yaml, so CACHECONS runs once for both.
description: "PROBSEEK, CACHECONS, CacheCons_Ignore and CACHECONS_INFORMED at 2, 4 and 8 colours (Figs. 7, 11, 12)"
base: ../standard.yaml
conditions:
  - {label: "PROBSEEK, 2 colours", behaviour.name: probseek, pucks.colours: 2}
  - {label: "CACHECONS, 2 colours", behaviour.name: cachecons, pucks.colours: 2}
  - {label: "CACHECONS_IGNORE, 2 colours", behaviour.name: cachecons, behaviour.params.separation: ignore, pucks.colours: 2}
  - {label: "CACHECONS_INFORMED, 2 colours", behaviour.name: cachecons, behaviour.params.n_informed: 4, pucks.colours: 2}
  - {label: "PROBSEEK, 4 colours", behaviour.name: probseek, pucks.colours: 4}
  - {label: "CACHECONS, 4 colours", behaviour.name: cachecons, pucks.colours: 4}
  - {label: "CACHECONS_IGNORE, 4 colours", behaviour.name: cachecons, behaviour.params.separation: ignore, pucks.colours: 4}
  - {label: "CACHECONS_INFORMED, 4 colours", behaviour.name: cachecons, behaviour.params.n_informed: 4, pucks.colours: 4}
  - {label: "PROBSEEK, 8 colours", behaviour.name: probseek, pucks.colours: 8}
  - {label: "CACHECONS, 8 colours", behaviour.name: cachecons, pucks.colours: 8}
  - {label: "CACHECONS_IGNORE, 8 colours", behaviour.name: cachecons, behaviour.params.separation: ignore, pucks.colours: 8}
  - {label: "CACHECONS_INFORMED, 8 colours", behaviour.name: cachecons, behaviour.params.n_informed: 4, pucks.colours: 8}
trials: 20
steps: 100000
