format: cachecons-sensor/1
name: srv1
description: The srv1 camera, fitted by tools.calibration.sensor_fit to the grid images of robots 113,
  114, 115 at 320x240 against the simulator's render of the same grid.
reference_size: [160, 120]
lens:
  centre_px: [78.58203, 61.42051]
  radius_px: 79.05993
  edge_px: 3.0
  vignette: [-0.04284, -0.06093]
light:
  matrix:
  - [0.41496, 0.35353, 0.23152]
  - [-0.01989, 0.88766, 0.13223]
  - [-0.28387, -0.25719, 1.54106]
  white_balance: [0.58357, 0.54958, 0.59438]
  black: [0.16562, 0.20419, 0.16513]
  gamma: 0.8
noise: {read_dn: 2.88846, shot_dn: 0.03905}
blur: {sigma_px: 0.3, sigma_y_px: 0.2}
jpeg: {quality: 94, sampling: '4:2:2'}
sizes:
- size: [160, 120]
  read_dn: 1.13071
  shot_dn: 0.21316
  blur_px: 0.6
  blur_y_px: 0.4
- size: [320, 240]
  read_dn: 2.90961
  shot_dn: 0.03867
  blur_px: 0.6
  blur_y_px: 0.4
- size: [640, 480]
  read_dn: 3.65454
  shot_dn: 0.00468
  blur_px: 0.6
  blur_y_px: 0.6
residuals: {circle_rms_px: 0.49222, circle_centre_spread_px: 3.33809, circle_radius_spread_px: 0.20271,
  circle_edge_angle_deg: 92.40129, circle_edge_angle_spread_deg: 0.30983, colour_red_dn: 14.22093, colour_green_dn: 17.50968,
  colour_floor_dn: 12.40072, colour_wall_dn: 7.87099, colour_robot_dn: 25.40189, colour_border_dn: 19.16219,
  noise_dark_real_dn: 1.29957, noise_dark_model_dn: 1.29179, noise_bright_real_dn: 1.56913, noise_bright_model_dn: 1.63472,
  sharpness_u_real: 1.16388, sharpness_u_model: 1.19594, sharpness_v_real: 1.46362, sharpness_v_model: 1.49356,
  blockiness_real: 1.19896, blockiness_model: 1.2563, noise_dark_real_dn_160x120: 1.21146, noise_dark_model_dn_160x120: 1.26766,
  noise_bright_real_dn_160x120: 2.6101, noise_bright_model_dn_160x120: 2.90366, sharpness_u_real_160x120: 1.21191,
  sharpness_u_model_160x120: 1.21545, sharpness_v_real_160x120: 1.49533, sharpness_v_model_160x120: 1.50499,
  blockiness_real_160x120: 1.0856, blockiness_model_160x120: 1.09253, noise_dark_real_dn_320x240: 1.29957,
  noise_dark_model_dn_320x240: 1.29981, noise_bright_real_dn_320x240: 1.56913, noise_bright_model_dn_320x240: 1.63614,
  sharpness_u_real_320x240: 1.16388, sharpness_u_model_320x240: 1.19687, sharpness_v_real_320x240: 1.46362,
  sharpness_v_model_320x240: 1.49206, blockiness_real_320x240: 1.19896, blockiness_model_320x240: 1.25551,
  noise_dark_real_dn_640x480: 1.18533, noise_dark_model_dn_640x480: 1.18446, noise_bright_real_dn_640x480: 1.24455,
  noise_bright_model_dn_640x480: 1.2518, sharpness_u_real_640x480: 1.27093, sharpness_u_model_640x480: 1.16005,
  sharpness_v_real_640x480: 1.23205, sharpness_v_model_640x480: 1.19255, blockiness_real_640x480: 1.16149,
  blockiness_model_640x480: 1.31884}
