# CACHECONS, a new cache only away from other colours' caches
description: "CACHECONS, a new cache only away from other colours' caches"
behaviour:
  name: cachecons
  params: {separation: accept_isolated}
pucks: {count: 40, colours: 2}
robots: {count: 4}
steps: 100000
seed: 0

