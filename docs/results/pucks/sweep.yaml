format: cachecons-sweep/1
source: configs/experiments/pucks.yaml
description: PROBSEEK and CACHECONS with 20, 40, 80 and 160 pucks, 2 colours
trials: 10
steps: 20000
columns:
- behaviour.name
- pucks.count
conditions:
- label: probseek pucks.count=20
  overrides:
    behaviour.name: probseek
    pucks.count: 20
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 1.0
    pucks:
      count: 20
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
- label: probseek pucks.count=40
  overrides:
    behaviour.name: probseek
    pucks.count: 40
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
- label: probseek pucks.count=80
  overrides:
    behaviour.name: probseek
    pucks.count: 80
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 1.0
    pucks:
      count: 80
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
- label: probseek pucks.count=160
  overrides:
    behaviour.name: probseek
    pucks.count: 160
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 1.0
    pucks:
      count: 160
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
- label: cachecons pucks.count=20
  overrides:
    behaviour.name: cachecons
    pucks.count: 20
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 1.0
    pucks:
      count: 20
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
- label: cachecons pucks.count=40
  overrides:
    behaviour.name: cachecons
    pucks.count: 40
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
- label: cachecons pucks.count=80
  overrides:
    behaviour.name: cachecons
    pucks.count: 80
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 1.0
    pucks:
      count: 80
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
- label: cachecons pucks.count=160
  overrides:
    behaviour.name: cachecons
    pucks.count: 160
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 1.0
    pucks:
      count: 160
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
version: 0.1.0
