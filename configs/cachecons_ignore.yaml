# CacheCons_Ignore: cache separation ignored (Fig. 7)
description: "CacheCons_Ignore: cache separation ignored (Fig. 7)"
behaviour:
  name: cachecons
  params: {separation: ignore}
pucks: {count: 40, colours: 2}
robots: {count: 4}
steps: 100000
seed: 0

