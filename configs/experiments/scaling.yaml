# Beyond the paper: does cache consensus scale?  PROBSEEK and CACHECONS with the
# density held (10 pucks per robot, 2 colours, the arena's area proportional to
# the robots: scale 1, 2, 4 for 4, 16, 64 robots), paired by seed.  The report
# gives STC, TWC and final PC against the swarm size, the rival clusters per
# colour at the end (one is consensus) and the cache-point variance over time.
description: "Density held: PROBSEEK and CACHECONS with 4, 16 and 64 robots, 10 pucks per robot"
base: ../standard.yaml
conditions:
  - {label: "PROBSEEK, 4 robots", behaviour.name: probseek, robots.count: 4, pucks.count: 40, arena.scale: 1}
  - {label: "CACHECONS, 4 robots", behaviour.name: cachecons, robots.count: 4, pucks.count: 40, arena.scale: 1}
  - {label: "PROBSEEK, 16 robots", behaviour.name: probseek, robots.count: 16, pucks.count: 160, arena.scale: 2}
  - {label: "CACHECONS, 16 robots", behaviour.name: cachecons, robots.count: 16, pucks.count: 160, arena.scale: 2}
  - {label: "PROBSEEK, 64 robots", behaviour.name: probseek, robots.count: 64, pucks.count: 640, arena.scale: 4}
  - {label: "CACHECONS, 64 robots", behaviour.name: cachecons, robots.count: 64, pucks.count: 640, arena.scale: 4}
trials: 10
steps: 20000
