# PROBSEEK in the standard configuration (k1 = 1, k2 = 8)
description: "PROBSEEK in the standard configuration (k1 = 1, k2 = 8)"
behaviour:
  name: probseek
  params: {}
pucks: {count: 40, colours: 2}
robots: {count: 4}
steps: 100000
seed: 0

