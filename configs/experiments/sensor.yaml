# The simulated SRV-1 camera (docs/camera.md): CACHECONS with the rendered camera,
# its clean image read with the simulator's palette, against the same images
# through the SRV-1 sensor model (calib_data/sensors/srv1.yaml) read with the
# real robots' palette (calib_data/palettes/srv1.yaml, fitted to real images),
# paired by seed.  The criterion: STC within the noise of the clean camera.  The third
# condition reads the modelled images with perception's dot area (camera.dot_area_m2,
# visionmap.touching: the SRV-1 camera's, from the real grid images), which splits a
# blob that holds several touching pucks: the real palette merges touching pucks.
description: "CACHECONS, rendered camera: clean image with the sim palette against the SRV-1 sensor model with the srv1 palette, without and with perception's dot area"
base: ../standard.yaml
conditions:
  - {label: "clean render, sim palette", behaviour.name: cachecons, camera.type: rendered, camera.sensor: none, platform.params.palette: sim}
  - {label: "SRV-1 sensor, srv1 palette", behaviour.name: cachecons, camera.type: rendered, camera.sensor: srv1, platform.params.palette: srv1}
  - {label: "SRV-1 sensor, srv1 palette, dot area", behaviour.name: cachecons, camera.type: rendered, camera.sensor: srv1, platform.params.palette: srv1, camera.dot_area_m2: 0.0027}
trials: 20
steps: 3000
