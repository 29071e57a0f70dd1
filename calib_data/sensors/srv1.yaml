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
  - [0.32006, 0.38826, 0.29168]
  - [0.03435, 0.80006, 0.16559]
  - [-1.30564, -0.00284, 2.30848]
  white_balance: [0.46628, 0.52708, 0.49572]
  black: [0.00329, 0.01467, 0.01031]
  gamma: 1.85887
noise: {read_dn: 2.99054, shot_dn: 0.03258}
blur: {sigma_px: 0.3, sigma_y_px: 0.2}
jpeg: {quality: 94, sampling: '4:2:2'}
sizes:
- size: [160, 120]
  read_dn: 1.6978
  shot_dn: 0.1895
  blur_px: 0.6
  blur_y_px: 0.4
- size: [320, 240]
  read_dn: 2.99631
  shot_dn: 0.03231
  blur_px: 0.6
  blur_y_px: 0.4
- size: [640, 480]
  read_dn: 3.6315
  shot_dn: 0.00729
  blur_px: 0.6
  blur_y_px: 0.6
residuals: {circle_rms_px: 0.49222, circle_centre_spread_px: 3.33809, circle_radius_spread_px: 0.20271,
  circle_edge_angle_deg: 92.40129, circle_edge_angle_spread_deg: 0.30983, colour_red_dn: 9.21833, colour_green_dn: 15.8801,
  colour_floor_dn: 11.29936, colour_wall_dn: 7.85503, colour_robot_dn: 23.77632, colour_border_dn: 9.91526,
  noise_dark_real_dn: 1.29957, noise_dark_model_dn: 1.30462, noise_bright_real_dn: 1.56913, noise_bright_model_dn: 1.60869,
  sharpness_u_real: 1.16388, sharpness_u_model: 1.21573, sharpness_v_real: 1.46362, sharpness_v_model: 1.50958,
  blockiness_real: 1.19896, blockiness_model: 1.24374, noise_dark_real_dn_160x120: 1.21146, noise_dark_model_dn_160x120: 1.19502,
  noise_bright_real_dn_160x120: 2.6101, noise_bright_model_dn_160x120: 2.75804, sharpness_u_real_160x120: 1.21191,
  sharpness_u_model_160x120: 1.23878, sharpness_v_real_160x120: 1.49533, sharpness_v_model_160x120: 1.49886,
  blockiness_real_160x120: 1.0856, blockiness_model_160x120: 1.10074, noise_dark_real_dn_320x240: 1.29957,
  noise_dark_model_dn_320x240: 1.29587, noise_bright_real_dn_320x240: 1.56913, noise_bright_model_dn_320x240: 1.60666,
  sharpness_u_real_320x240: 1.16388, sharpness_u_model_320x240: 1.2154, sharpness_v_real_320x240: 1.46362,
  sharpness_v_model_320x240: 1.50991, blockiness_real_320x240: 1.19896, blockiness_model_320x240: 1.24303,
  noise_dark_real_dn_640x480: 1.18533, noise_dark_model_dn_640x480: 1.18828, noise_bright_real_dn_640x480: 1.24455,
  noise_bright_model_dn_640x480: 1.25422, sharpness_u_real_640x480: 1.27093, sharpness_u_model_640x480: 1.18068,
  sharpness_v_real_640x480: 1.23205, sharpness_v_model_640x480: 1.21027, blockiness_real_640x480: 1.16149,
  blockiness_model_640x480: 1.32326}
