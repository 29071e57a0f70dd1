# BHD with 2 colours, as the original simulator also ran it
description: "BHD with 2 colours, as the original simulator also ran it"
behaviour:
  name: bhd
  params: {}
pucks: {count: 40, colours: 2}
robots: {count: 4}
steps: 100000
seed: 0

