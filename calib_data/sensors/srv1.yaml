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
noise: {read_dn: 2.88652, shot_dn: 0.0394}
blur: {sigma_px: 0.3, sigma_y_px: 0.2}
jpeg: {quality: 94, sampling: '4:2:2'}
sizes:
- size: [160, 120]
  read_dn: 1.12688
  shot_dn: 0.21012
  blur_px: 0.6
  blur_y_px: 0.4
- size: [320, 240]
  read_dn: 2.9055
  shot_dn: 0.03878
  blur_px: 0.6
  blur_y_px: 0.4
- size: [640, 480]
  read_dn: 3.65758
  shot_dn: 0.00437
  blur_px: 0.6
  blur_y_px: 0.6
residuals: {circle_rms_px: 0.49222, circle_centre_spread_px: 3.33809, circle_radius_spread_px: 0.20271,
  circle_edge_angle_deg: 92.40129, circle_edge_angle_spread_deg: 0.30983, colour_red_dn: 14.22093, colour_green_dn: 17.50968,
  colour_floor_dn: 12.40072, colour_wall_dn: 7.87099, colour_robot_dn: 25.40189, colour_border_dn: 19.16219,
  noise_dark_real_dn: 1.29957, noise_dark_model_dn: 1.29159, noise_bright_real_dn: 1.56913, noise_bright_model_dn: 1.63561,
  sharpness_u_real: 1.16388, sharpness_u_model: 1.19595, sharpness_v_real: 1.46362, sharpness_v_model: 1.4915,
  blockiness_real: 1.19896, blockiness_model: 1.25588, noise_dark_real_dn_160x120: 1.21146, noise_dark_model_dn_160x120: 1.28112,
  noise_bright_real_dn_160x120: 2.6101, noise_bright_model_dn_160x120: 2.90377, sharpness_u_real_160x120: 1.21191,
  sharpness_u_model_160x120: 1.2092, sharpness_v_real_160x120: 1.49533, sharpness_v_model_160x120: 1.5037,
  blockiness_real_160x120: 1.0856, blockiness_model_160x120: 1.08744, noise_dark_real_dn_320x240: 1.29957,
  noise_dark_model_dn_320x240: 1.29946, noise_bright_real_dn_320x240: 1.56913, noise_bright_model_dn_320x240: 1.63561,
  sharpness_u_real_320x240: 1.16388, sharpness_u_model_320x240: 1.19662, sharpness_v_real_320x240: 1.46362,
  sharpness_v_model_320x240: 1.49185, blockiness_real_320x240: 1.19896, blockiness_model_320x240: 1.25519,
  noise_dark_real_dn_640x480: 1.18533, noise_dark_model_dn_640x480: 1.18626, noise_bright_real_dn_640x480: 1.24455,
  noise_bright_model_dn_640x480: 1.25006, sharpness_u_real_640x480: 1.27093, sharpness_u_model_640x480: 1.15969,
  sharpness_v_real_640x480: 1.23205, sharpness_v_model_640x480: 1.19186, blockiness_real_640x480: 1.16149,
  blockiness_model_640x480: 1.31913}
