# CACHECONS, 40 pucks of 4 colours (section 4.2.2)
description: "CACHECONS, 40 pucks of 4 colours (section 4.2.2)"
behaviour:
  name: cachecons
  params: {}
pucks: {count: 40, colours: 4}
robots: {count: 4}
steps: 100000
seed: 0

