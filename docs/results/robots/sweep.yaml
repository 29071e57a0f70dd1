format: cachecons-sweep/1
source: /work/sweeps_wt/configs/experiments/robots.yaml
description: PROBSEEK and CACHECONS with 1, 2, 3, 4, 7, 8 and 64 robots
trials: 10
steps: 20000
columns:
- behaviour.name
- robots.count
conditions:
- label: probseek robots.count=1
  overrides:
    behaviour.name: probseek
    robots.count: 1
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
      count: 1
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
- label: probseek robots.count=2
  overrides:
    behaviour.name: probseek
    robots.count: 2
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
      count: 2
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
- label: probseek robots.count=3
  overrides:
    behaviour.name: probseek
    robots.count: 3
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
      count: 3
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
- label: probseek robots.count=4
  overrides:
    behaviour.name: probseek
    robots.count: 4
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
- label: probseek robots.count=7
  overrides:
    behaviour.name: probseek
    robots.count: 7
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
      count: 7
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
- label: probseek robots.count=8
  overrides:
    behaviour.name: probseek
    robots.count: 8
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
      count: 8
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
- label: probseek robots.count=64
  overrides:
    behaviour.name: probseek
    robots.count: 64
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
- label: cachecons robots.count=1
  overrides:
    behaviour.name: cachecons
    robots.count: 1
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
      count: 1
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
- label: cachecons robots.count=2
  overrides:
    behaviour.name: cachecons
    robots.count: 2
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
      count: 2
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
- label: cachecons robots.count=3
  overrides:
    behaviour.name: cachecons
    robots.count: 3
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
      count: 3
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
- label: cachecons robots.count=4
  overrides:
    behaviour.name: cachecons
    robots.count: 4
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
- label: cachecons robots.count=7
  overrides:
    behaviour.name: cachecons
    robots.count: 7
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
      count: 7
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
- label: cachecons robots.count=8
  overrides:
    behaviour.name: cachecons
    robots.count: 8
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
      count: 8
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
- label: cachecons robots.count=64
  overrides:
    behaviour.name: cachecons
    robots.count: 64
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
