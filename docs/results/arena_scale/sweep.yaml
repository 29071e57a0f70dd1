format: cachecons-sweep/1
source: configs/experiments/arena_scale.yaml
description: PROBSEEK and CACHECONS in arenas of scale 1, 2, 4 and 8
trials: 10
steps: 20000
columns:
- behaviour.name
- arena.scale
conditions:
- label: probseek arena.scale=1
  overrides:
    behaviour.name: probseek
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
- label: probseek arena.scale=2
  overrides:
    behaviour.name: probseek
    arena.scale: 2
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 2.0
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
- label: probseek arena.scale=4
  overrides:
    behaviour.name: probseek
    arena.scale: 4
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 4.0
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
- label: probseek arena.scale=8
  overrides:
    behaviour.name: probseek
    arena.scale: 8
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 8.0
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
- label: cachecons arena.scale=1
  overrides:
    behaviour.name: cachecons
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
- label: cachecons arena.scale=2
  overrides:
    behaviour.name: cachecons
    arena.scale: 2
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 2.0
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
- label: cachecons arena.scale=4
  overrides:
    behaviour.name: cachecons
    arena.scale: 4
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 4.0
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
- label: cachecons arena.scale=8
  overrides:
    behaviour.name: cachecons
    arena.scale: 8
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 8.0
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
version: 0.1.0
