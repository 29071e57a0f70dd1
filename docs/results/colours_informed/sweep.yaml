format: cachecons-sweep/1
source: configs/experiments/colours_informed.yaml
description: PROBSEEK, CACHECONS, CacheCons_Ignore and CACHECONS_INFORMED at 2, 4
  and 8 colours (Figs. 7, 11, 12)
trials: 20
steps: 20000
columns:
- behaviour.name
- pucks.colours
- behaviour.params.separation
- behaviour.params.n_informed
conditions:
- label: PROBSEEK, 2 colours
  overrides:
    behaviour.name: probseek
    pucks.colours: 2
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
    description: CACHECONS in the standard configuration
- label: CACHECONS, 2 colours
  overrides:
    behaviour.name: cachecons
    pucks.colours: 2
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
    description: CACHECONS in the standard configuration
- label: CACHECONS_IGNORE, 2 colours
  overrides:
    behaviour.name: cachecons
    behaviour.params.separation: ignore
    pucks.colours: 2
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
      params:
        separation: ignore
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
- label: CACHECONS_INFORMED, 2 colours
  overrides:
    behaviour.name: cachecons
    behaviour.params.n_informed: 4
    pucks.colours: 2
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
      params:
        n_informed: 4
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
- label: PROBSEEK, 4 colours
  overrides:
    behaviour.name: probseek
    pucks.colours: 4
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 1.0
    pucks:
      count: 40
      colours: 4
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
- label: CACHECONS, 4 colours
  overrides:
    behaviour.name: cachecons
    pucks.colours: 4
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 1.0
    pucks:
      count: 40
      colours: 4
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
- label: CACHECONS_IGNORE, 4 colours
  overrides:
    behaviour.name: cachecons
    behaviour.params.separation: ignore
    pucks.colours: 4
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 1.0
    pucks:
      count: 40
      colours: 4
      modified_placement: false
    robots:
      count: 4
    behaviour:
      name: cachecons
      params:
        separation: ignore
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
- label: CACHECONS_INFORMED, 4 colours
  overrides:
    behaviour.name: cachecons
    behaviour.params.n_informed: 4
    pucks.colours: 4
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 1.0
    pucks:
      count: 40
      colours: 4
      modified_placement: false
    robots:
      count: 4
    behaviour:
      name: cachecons
      params:
        n_informed: 4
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
- label: PROBSEEK, 8 colours
  overrides:
    behaviour.name: probseek
    pucks.colours: 8
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 1.0
    pucks:
      count: 40
      colours: 8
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
- label: CACHECONS, 8 colours
  overrides:
    behaviour.name: cachecons
    pucks.colours: 8
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 1.0
    pucks:
      count: 40
      colours: 8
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
- label: CACHECONS_IGNORE, 8 colours
  overrides:
    behaviour.name: cachecons
    behaviour.params.separation: ignore
    pucks.colours: 8
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 1.0
    pucks:
      count: 40
      colours: 8
      modified_placement: false
    robots:
      count: 4
    behaviour:
      name: cachecons
      params:
        separation: ignore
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
- label: CACHECONS_INFORMED, 8 colours
  overrides:
    behaviour.name: cachecons
    behaviour.params.n_informed: 4
    pucks.colours: 8
  config:
    platform:
      name: pybullet_sim
      params: {}
    steps: 20000
    arena:
      scale: 1.0
    pucks:
      count: 40
      colours: 8
      modified_placement: false
    robots:
      count: 4
    behaviour:
      name: cachecons
      params:
        n_informed: 4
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
