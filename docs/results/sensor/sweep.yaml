format: cachecons-sweep/1
source: /work/sensor_wt/configs/experiments/sensor.yaml
description: 'CACHECONS, rendered camera: clean image with the sim palette against
  the SRV-1 sensor model with the srv1 palette, without and with perception''s dot
  area'
trials: 20
steps: 3000
columns:
- behaviour.name
- camera.type
- camera.sensor
- platform.params.palette
- camera.dot_area_m2
conditions:
- label: clean render, sim palette
  overrides:
    behaviour.name: cachecons
    camera.type: rendered
    camera.sensor: none
    platform.params.palette: sim
  config:
    platform:
      name: pybullet_sim
      params:
        palette: sim
    steps: 3000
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
      type: rendered
      view: paper
      max_range_m: null
      face_px: null
      sensor: none
      sensor_spread: 0.0
      dot_area_m2: 0.0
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
- label: SRV-1 sensor, srv1 palette
  overrides:
    behaviour.name: cachecons
    camera.type: rendered
    camera.sensor: srv1
    platform.params.palette: srv1
  config:
    platform:
      name: pybullet_sim
      params:
        palette: srv1
    steps: 3000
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
      type: rendered
      view: paper
      max_range_m: null
      face_px: null
      sensor: srv1
      sensor_spread: 0.0
      dot_area_m2: 0.0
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
- label: SRV-1 sensor, srv1 palette, dot area
  overrides:
    behaviour.name: cachecons
    camera.type: rendered
    camera.sensor: srv1
    platform.params.palette: srv1
    camera.dot_area_m2: 0.0027
  config:
    platform:
      name: pybullet_sim
      params:
        palette: srv1
    steps: 3000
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
      type: rendered
      view: paper
      max_range_m: null
      face_px: null
      sensor: srv1
      sensor_spread: 0.0
      dot_area_m2: 0.0027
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
