# Colour counts (section 4.2.2, Fig. 7): PROBSEEK, CACHECONS and CacheCons_Ignore
# (cache separation ignored) on 40 pucks of 1, 2, 4 and 8 colours, 4 robots,
# 100,000 steps, 20 paired trials. BHD only clusters: it is in standard.yaml.
description: "PROBSEEK, CACHECONS and CacheCons_Ignore at 1, 2, 4 and 8 colours (Fig. 7)"
base: ../standard.yaml
conditions:
  - {label: "PROBSEEK, 1 colour", behaviour.name: probseek, pucks.colours: 1}
  - {label: "CACHECONS, 1 colour", behaviour.name: cachecons, pucks.colours: 1}
  - {label: "CACHECONS_IGNORE, 1 colour", behaviour.name: cachecons, behaviour.params.separation: ignore, pucks.colours: 1}
  - {label: "PROBSEEK, 2 colours", behaviour.name: probseek, pucks.colours: 2}
  - {label: "CACHECONS, 2 colours", behaviour.name: cachecons, pucks.colours: 2}
  - {label: "CACHECONS_IGNORE, 2 colours", behaviour.name: cachecons, behaviour.params.separation: ignore, pucks.colours: 2}
  - {label: "PROBSEEK, 4 colours", behaviour.name: probseek, pucks.colours: 4}
  - {label: "CACHECONS, 4 colours", behaviour.name: cachecons, pucks.colours: 4}
  - {label: "CACHECONS_IGNORE, 4 colours", behaviour.name: cachecons, behaviour.params.separation: ignore, pucks.colours: 4}
  - {label: "PROBSEEK, 8 colours", behaviour.name: probseek, pucks.colours: 8}
  - {label: "CACHECONS, 8 colours", behaviour.name: cachecons, pucks.colours: 8}
  - {label: "CACHECONS_IGNORE, 8 colours", behaviour.name: cachecons, behaviour.params.separation: ignore, pucks.colours: 8}
trials: 20
steps: 100000
