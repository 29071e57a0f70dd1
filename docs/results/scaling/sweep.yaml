format: cachecons-sweep/1
source: /work/sweeps_wt/configs/experiments/scaling.yaml
description: 'Density held: PROBSEEK and CACHECONS with 4, 16 and 64 robots, 10 pucks
  per robot'
trials: 10
steps: 20000
columns:
- behaviour.name
- robots.count
- pucks.count
- arena.scale
conditions:
- label: PROBSEEK, 4 robots
  overrides:
    behaviour.name: probseek
    robots.count: 4
    pucks.count: 40
    arena.scale: 1
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 1.0
    pucks:
      count: 40
      colours: 2
      modified_placement: false
    robots:
      count: 4
    behaviour:
      name: probseek
      params: {}
    camera:
      type: projected
      view: paper
      max_range_m: null
      face_px: null
    disturbances:
      shift_every: 0
      shift_distance_m: 1.0
      shuffle_every: 0
    outputs:
      every: 100
      snapshots:
      - 0
      - 1000
      - 5000
      - 20000
      - 50000
      - 100000
      video: false
      video_every: 20
      progress: true
      flush_every_s: 5.0
      trace_every: 10
    description: CACHECONS in the standard configuration
- label: CACHECONS, 4 robots
  overrides:
    behaviour.name: cachecons
    robots.count: 4
    pucks.count: 40
    arena.scale: 1
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 1.0
    pucks:
      count: 40
      colours: 2
      modified_placement: false
    robots:
      count: 4
    behaviour:
      name: cachecons
      params: {}
    camera:
      type: projected
      view: paper
      max_range_m: null
      face_px: null
    disturbances:
      shift_every: 0
      shift_distance_m: 1.0
      shuffle_every: 0
    outputs:
      every: 100
      snapshots:
      - 0
      - 1000
      - 5000
      - 20000
      - 50000
      - 100000
      video: false
      video_every: 20
      progress: true
      flush_every_s: 5.0
      trace_every: 10
    description: CACHECONS in the standard configuration
- label: PROBSEEK, 16 robots
  overrides:
    behaviour.name: probseek
    robots.count: 16
    pucks.count: 160
    arena.scale: 2
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 2.0
    pucks:
      count: 160
      colours: 2
      modified_placement: false
    robots:
      count: 16
    behaviour:
      name: probseek
      params: {}
    camera:
      type: projected
      view: paper
      max_range_m: null
      face_px: null
    disturbances:
      shift_every: 0
      shift_distance_m: 1.0
      shuffle_every: 0
    outputs:
      every: 100
      snapshots:
      - 0
      - 1000
      - 5000
      - 20000
      - 50000
      - 100000
      video: false
      video_every: 20
      progress: true
      flush_every_s: 5.0
      trace_every: 10
    description: CACHECONS in the standard configuration
- label: CACHECONS, 16 robots
  overrides:
    behaviour.name: cachecons
    robots.count: 16
    pucks.count: 160
    arena.scale: 2
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 2.0
    pucks:
      count: 160
      colours: 2
      modified_placement: false
    robots:
      count: 16
    behaviour:
      name: cachecons
      params: {}
    camera:
      type: projected
      view: paper
      max_range_m: null
      face_px: null
    disturbances:
      shift_every: 0
      shift_distance_m: 1.0
      shuffle_every: 0
    outputs:
      every: 100
      snapshots:
      - 0
      - 1000
      - 5000
      - 20000
      - 50000
      - 100000
      video: false
      video_every: 20
      progress: true
      flush_every_s: 5.0
      trace_every: 10
    description: CACHECONS in the standard configuration
- label: PROBSEEK, 64 robots
  overrides:
    behaviour.name: probseek
    robots.count: 64
    pucks.count: 640
    arena.scale: 4
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 4.0
    pucks:
      count: 640
      colours: 2
      modified_placement: false
    robots:
      count: 64
    behaviour:
      name: probseek
      params: {}
    camera:
      type: projected
      view: paper
      max_range_m: null
      face_px: null
    disturbances:
      shift_every: 0
      shift_distance_m: 1.0
      shuffle_every: 0
    outputs:
      every: 100
      snapshots:
      - 0
      - 1000
      - 5000
      - 20000
      - 50000
      - 100000
      video: false
      video_every: 20
      progress: true
      flush_every_s: 5.0
      trace_every: 10
    description: CACHECONS in the standard configuration
- label: CACHECONS, 64 robots
  overrides:
    behaviour.name: cachecons
    robots.count: 64
    pucks.count: 640
    arena.scale: 4
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 4.0
    pucks:
      count: 640
      colours: 2
      modified_placement: false
    robots:
      count: 64
    behaviour:
      name: cachecons
      params: {}
    camera:
      type: projected
      view: paper
      max_range_m: null
      face_px: null
    disturbances:
      shift_every: 0
      shift_distance_m: 1.0
      shuffle_every: 0
    outputs:
      every: 100
      snapshots:
      - 0
      - 1000
      - 5000
      - 20000
      - 50000
      - 100000
      video: false
      video_every: 20
      progress: true
      flush_every_s: 5.0
      trace_every: 10
    description: CACHECONS in the standard configuration
version: 0.1.0
