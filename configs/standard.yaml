# The paper's standard configuration (section 4.1): CACHECONS, 40 pucks of
# 2 colours, 4 robots, the original arena, 100,000 steps.
description: "CACHECONS in the standard configuration"
behaviour:
  name: cachecons
pucks: {count: 40, colours: 2}
robots: {count: 4}
arena: {scale: 1.0}
camera: {type: projected, view: paper}
steps: 100000
seed: 0
outputs:
  every: 100
  snapshots: [0, 1000, 5000, 20000, 50000, 100000]
