# BHD, 40 pucks of one colour (section 4.2.1; BHD only clusters)
description: "BHD, 40 pucks of one colour (section 4.2.1; BHD only clusters)"
behaviour:
  name: bhd
  params: {}
pucks: {count: 40, colours: 1}
robots: {count: 4}
steps: 100000
seed: 0

