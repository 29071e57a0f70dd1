# The srv1 platform for four real SRV-1 robots (the paper's 113-116) and an
# overhead camera.  docs/hardware.md says how to make each file named here:
# the robots' calibrations (cachecons calibrate), the overhead camera's two
# homographies (fit_homography, at the tags' height and at the pucks' tops),
# and the measured drive constants.  Paths are relative to this file.
# A trial uses it as:  platform: {name: srv1, params: {config: configs/srv1/robots.yaml}}
format: cachecons-srv1/1
resolution: [320, 240]          # as in the paper
timeout_s: 1.0                  # every reply (a drive's: its run plus this)
connect_timeout_s: 2.0
retry: {first_s: 0.5, longest_s: 10.0}   # reconnecting a robot that went down
robots:
  - {id: 113, host: 192.168.0.113, port: 10001, tag: 0, calibration: calibrations/robot113_320x240.npz, palette: srv1, tag_offset_m: [-0.03, 0.0]}
  - {id: 114, host: 192.168.0.114, port: 10001, tag: 1, calibration: calibrations/robot114_320x240.npz, palette: srv1, tag_offset_m: [-0.03, 0.0]}
  - {id: 115, host: 192.168.0.115, port: 10001, tag: 2, calibration: calibrations/robot115_320x240.npz, palette: srv1, tag_offset_m: [-0.03, 0.0]}
  - {id: 116, host: 192.168.0.116, port: 10001, tag: 3, calibration: calibrations/robot116_320x240.npz, palette: srv1, tag_offset_m: [-0.03, 0.0]}
overhead:
  source: 0                     # OpenCV capture device 0; or http://camera/snapshot.jpg, or a folder
  timeout_s: 2.0
  tags: {homography: overhead_tags_homography.yaml, hold_s: 1.0, size_m: 0.08}
  pucks: {homography: overhead_pucks_homography.yaml, palette: srv1}
drive:
  run_s: 0.075                  # the paper's 75 ms
  speed_at_100_m_s: 0.201       # measure: drive 100/100 for 2.55 s, divide the distance by 2.55
  track_m: 0.10                 # measure: spin 100/-100 for 2.55 s: 2 * speed / turn rate
  wait_for_run: true            # take the next images with the robots at rest
log_every_s: 10
