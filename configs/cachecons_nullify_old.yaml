# CACHECONS, separation by clearing conflicting older caches
description: "CACHECONS, separation by clearing conflicting older caches"
behaviour:
  name: cachecons
  params: {separation: nullify_old}
pucks: {count: 40, colours: 2}
robots: {count: 4}
steps: 100000
seed: 0

