# CACHECONS seeing up to 60 cm with the model calibration (not the paper's 35 cm region)
description: "CACHECONS seeing up to 60 cm with the model calibration (not the paper's 35 cm region)"
behaviour:
  name: cachecons
  params: {}
pucks: {count: 40, colours: 2}
robots: {count: 4}
steps: 100000
seed: 0
camera: {type: projected, view: range, max_range_m: 0.6}
