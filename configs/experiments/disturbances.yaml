# Disturbances (the supplementary material, REFERENCE section 6): every 10,000
# steps all pucks are shifted 1 m (shift) or placed anew at random (shuffle),
# one colour. CACHECONS, CACHECONS with memory erasing (each robot erases its
# caches with probability 0.001 per step) and PROBSEEK under each.
description: "Shift and shuffle every 10,000 steps, 1 colour: CACHECONS, CACHECONS with forgetting, PROBSEEK"
base: ../standard.yaml
conditions:
  - {label: "CACHECONS, shift", behaviour.name: cachecons, pucks.colours: 1, disturbances.shift_every: 10000}
  - {label: "CACHECONS_FORGET, shift", behaviour.name: cachecons, behaviour.params.forget_prob: 0.001, pucks.colours: 1, disturbances.shift_every: 10000}
  - {label: "PROBSEEK, shift", behaviour.name: probseek, pucks.colours: 1, disturbances.shift_every: 10000}
  - {label: "CACHECONS, shuffle", behaviour.name: cachecons, pucks.colours: 1, disturbances.shuffle_every: 10000}
  - {label: "CACHECONS_FORGET, shuffle", behaviour.name: cachecons, behaviour.params.forget_prob: 0.001, pucks.colours: 1, disturbances.shuffle_every: 10000}
  - {label: "PROBSEEK, shuffle", behaviour.name: probseek, pucks.colours: 1, disturbances.shuffle_every: 10000}
trials: 20
steps: 100000
