format: cachecons-sweep/1
source: configs/experiments/standard.yaml
description: BHD, PROBSEEK and CACHECONS, 1 colour (Figs. 7-9)
trials: 20
steps: 100000
columns:
- behaviour.name
- pucks.colours
conditions:
- label: BHD
  overrides:
    behaviour.name: bhd
    pucks.colours: 1
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 100000
    arena:
      scale: 1.0
    pucks:
      count: 40
      colours: 1
      modified_placement: false
    robots:
      count: 4
    behaviour:
      name: bhd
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
    description: CACHECONS in the standard configuration
- label: PROBSEEK
  overrides:
    behaviour.name: probseek
    pucks.colours: 1
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 100000
    arena:
      scale: 1.0
    pucks:
      count: 40
      colours: 1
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
    description: CACHECONS in the standard configuration
- label: CACHECONS
  overrides:
    behaviour.name: cachecons
    pucks.colours: 1
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 100000
    arena:
      scale: 1.0
    pucks:
      count: 40
      colours: 1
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
    description: CACHECONS in the standard configuration
version: 0.1.0
