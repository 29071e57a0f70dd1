# The SRV-1 emulator (cachecons srv1-emulator configs/srv1/emulator.yaml): four
# emulated robots in the standard arena with 40 pucks of 2 colours, backed by the
# pybullet simulator, and an overhead camera over HTTP.  emulator_platform.yaml
# is the srv1 platform config that drives it (made by --write-platform-config).
format: cachecons-srv1-emulator/1
seed: 0
arena: {scale: 1.0}
pucks: {count: 40, colours: 2}
host: 127.0.0.1
robots:
  - {port: 10101, tag: 0}
  - {port: 10102, tag: 1}
  - {port: 10103, tag: 2}
  - {port: 10104, tag: 3}
reply: at_once                 # or after_run: "#M" once the run is over
drive: {speed_at_100_m_s: 0.201, track_m: 0.10}
tag_offset_m: [-0.05, 0.0]     # the tags sit on the middle of the robots' tops
jpeg_quality: 85
overhead:
  port: 10100
  image_size: [1024, 1024]
  height_m: 2.4
  tilt_deg: 4.0
  tag_size_m: 0.08
  tag_height_m: 0.10
# Faults to try the platform's handling with (robot index, from its Nth request):
faults: []
#  - {robot: 1, kind: silent, after: 200, count: 30}
#  - {robot: 2, kind: slow, after: 100, count: 10, delay_s: 1.5}
#  - {robot: 3, kind: truncated, after: 50, count: 3}
#  - {robot: 0, kind: wrong_header, after: 80, count: 2}
