format: cachecons-sensor/1
name: srv1
description: The SRV-1 camera, fitted by tools.calibration.sensor_fit to the grid images of robots 113,
  114, 115 at 320x240 against the simulator's render of the same grid.
reference_size: [160, 120]
lens:
  centre_px: [75.15277, 58.95221]
  radius_px: 75.77862
  edge_px: 3.0
  vignette: [-0.04284, -0.06093]
light:
  matrix:
  - [0.27336, 0.41774, 0.30891]
  - [0.03043, 0.77742, 0.19215]
  - [-1.32459, 0.06965, 2.25494]
  white_balance: [0.46251, 0.51898, 0.47485]
  black: [0.00217, 0.01023, 0.0073]
  gamma: 1.99615
noise: {read_dn: 3.23502, shot_dn: 0.0383}
blur: {sigma_px: 0.25}
jpeg: {quality: 94}
residuals: {circle_rms_px: 0.49222, circle_centre_spread_px: 3.33809, circle_radius_spread_px: 0.20271,
  colour_red_dn: 14.96447, colour_green_dn: 25.04078, colour_floor_dn: 12.92233, colour_wall_dn: 8.02466,
  colour_robot_dn: 23.83302, colour_border_dn: 9.65715, noise_dark_real_dn: 1.29957, noise_dark_model_dn: 1.2857,
  noise_bright_real_dn: 1.56913, noise_bright_model_dn: 1.61314, sharpness_real: 0.26432, sharpness_model: 0.25726,
  blockiness_real: 1.19896, blockiness_model: 1.14781}
