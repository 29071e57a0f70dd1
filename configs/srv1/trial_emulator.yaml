# CACHECONS on the emulated SRV-1 robots, through the srv1 platform.  Start the
# emulator first, in another shell:
#   cachecons srv1-emulator configs/srv1/emulator.yaml
# then:
#   cachecons trial configs/srv1/trial_emulator.yaml
# (paths are relative to the repository's root).  As in the paper's runs on
# the real robots: 5000 steps, 75 ms drives.
description: CACHECONS on four emulated SRV-1 robots
platform:
  name: srv1
  params: {config: configs/srv1/emulator_platform.yaml}
behaviour: {name: cachecons}
pucks: {count: 40, colours: 2}
robots: {count: 4}
steps: 5000
outputs: {every: 50, snapshots: [0, 5000]}
