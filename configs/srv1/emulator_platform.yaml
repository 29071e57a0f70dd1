# srv1 platform config for the emulator (cachecons srv1-emulator --write-platform-config)
format: cachecons-srv1/1
resolution: [320, 240]
timeout_s: 1.0
retry: {first_s: 0.5, longest_s: 5.0}
robots:
- id: 0
  host: 127.0.0.1
  port: 10101
  tag: 0
  calibration: ../../calib_data/sim/calibration_320x240.npz
  palette: sim
  tag_offset_m: [-0.05, 0.0]
- id: 1
  host: 127.0.0.1
  port: 10102
  tag: 1
  calibration: ../../calib_data/sim/calibration_320x240.npz
  palette: sim
  tag_offset_m: [-0.05, 0.0]
- id: 2
  host: 127.0.0.1
  port: 10103
  tag: 2
  calibration: ../../calib_data/sim/calibration_320x240.npz
  palette: sim
  tag_offset_m: [-0.05, 0.0]
- id: 3
  host: 127.0.0.1
  port: 10104
  tag: 3
  calibration: ../../calib_data/sim/calibration_320x240.npz
  palette: sim
  tag_offset_m: [-0.05, 0.0]
overhead:
  source: http://127.0.0.1:10100/frame.jpg
  timeout_s: 2.0
  tags: {homography: emulator_platform_tags_homography.yaml, hold_s: 1.0, size_m: 0.08,
    quad_decimate: 2.0}
  pucks: {homography: emulator_platform_pucks_homography.yaml, palette: sim}
drive: {run_s: 0.075, speed_at_100_m_s: 0.201, track_m: 0.1, wait_for_run: false}
