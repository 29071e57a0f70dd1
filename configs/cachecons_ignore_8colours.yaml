# CacheCons_Ignore with 8 colours (Fig. 7)
description: "CacheCons_Ignore with 8 colours (Fig. 7)"
behaviour:
  name: cachecons
  params: {separation: ignore}
pucks: {count: 40, colours: 8}
robots: {count: 4}
steps: 100000
seed: 0

