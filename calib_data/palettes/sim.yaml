# Colour classes of the simulator's rendered camera (platforms.pybullet_sim).
# Puck discs are drawn at full saturation with these hues; the renderer's
# shading changes value and saturation but keeps the hue.  OpenCV HSV, H 0-179.
# Radii and areas are for 160x120.  Robots have blue tops, walls are black.
format: cachecons-palette/1
name: sim
reference_size: [160, 120]
obstacle:
  hsv: [[[0, 0, 0], [179, 255, 45]]]
  erode_px: 0
  min_area_px: 0
  display_bgr: [20, 20, 20]
robot:
  hsv: [[[112, 120, 40], [128, 255, 255]]]
  erode_px: 0
  min_area_px: 2
  display_bgr: [200, 60, 20]
pucks:
  - name: red
    hsv: [[[0, 90, 60], [5, 255, 255]], [[174, 90, 60], [179, 255, 255]]]
    erode_px: 0
    min_area_px: 1
    display_bgr: [23, 23, 235]
  - name: green
    hsv: [[[55, 90, 60], [65, 255, 255]]]
    erode_px: 0
    min_area_px: 1
    display_bgr: [23, 235, 23]
  - name: yellow
    hsv: [[[23, 90, 60], [33, 255, 255]]]
    erode_px: 0
    min_area_px: 1
    display_bgr: [23, 221, 235]
  - name: magenta
    hsv: [[[155, 90, 60], [165, 255, 255]]]
    erode_px: 0
    min_area_px: 1
    display_bgr: [164, 23, 235]
  - name: cyan
    hsv: [[[85, 90, 60], [95, 255, 255]]]
    erode_px: 0
    min_area_px: 1
    display_bgr: [235, 235, 23]
  - name: orange
    hsv: [[[8, 90, 60], [18, 255, 255]]]
    erode_px: 0
    min_area_px: 1
    display_bgr: [23, 115, 235]
  - name: purple
    hsv: [[[137, 90, 60], [147, 255, 255]]]
    erode_px: 0
    min_area_px: 1
    display_bgr: [235, 23, 178]
  - name: lime
    hsv: [[[39, 90, 60], [49, 255, 255]]]
    erode_px: 0
    min_area_px: 1
    display_bgr: [23, 235, 136]
