# CACHECONS, 40 pucks of one colour
description: "CACHECONS, 40 pucks of one colour"
behaviour:
  name: cachecons
  params: {}
pucks: {count: 40, colours: 1}
robots: {count: 4}
steps: 100000
seed: 0

