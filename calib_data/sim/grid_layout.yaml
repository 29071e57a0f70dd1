format: cachecons-grid/1
description: "the grid sim-calibrate lays out: the paper's, with the nearest row on the simulated gripper's centre"
units: cm
rows: [36.6, 26.44, 16.28, 6.12]
columns: [30.48, 20.32, 10.16, 0, -10.16, -20.32, -30.48]
disc_radius: 2.1
