# CACHECONS on rendered fisheye images (the design's simulator camera)
description: "CACHECONS on rendered fisheye images (the design's simulator camera)"
behaviour:
  name: cachecons
  params: {}
pucks: {count: 40, colours: 2}
robots: {count: 4}
steps: 20000
seed: 0
camera: {type: rendered, face_px: 64}
