# CACHECONS, 40 pucks of 8 colours (section 4.2.2)
description: "CACHECONS, 40 pucks of 8 colours (section 4.2.2)"
behaviour:
  name: cachecons
  params: {}
pucks: {count: 40, colours: 8}
robots: {count: 4}
steps: 100000
seed: 0

