# CACHECONS_INFORMED with 8 colours (Fig. 12)
description: "CACHECONS_INFORMED with 8 colours (Fig. 12)"
behaviour:
  name: cachecons
  params: {n_informed: 4}
pucks: {count: 40, colours: 8}
robots: {count: 4}
steps: 100000
seed: 0

