# CACHECONS_INFORMED: preset caches on a circle of 6/8 of the arena width, never reassigned (Fig. 12)
description: "CACHECONS_INFORMED: preset caches on a circle of 6/8 of the arena width, never reassigned (Fig. 12)"
behaviour:
  name: cachecons
  params: {n_informed: 4}
pucks: {count: 40, colours: 2}
robots: {count: 4}
steps: 100000
seed: 0

