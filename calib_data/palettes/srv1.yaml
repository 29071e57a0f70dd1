# Colour classes of the real SRV-1 images (../shared/srv1_data): red and green
# pucks on a white floor, black walls, blue robots.  OpenCV HSV: H 0-179.
# Erosion radii and minimum areas are for 160x120 and scale with the image.
# Puck classes keep erosion off: at 160x120 a 3x3 erosion wipes out pucks
# beyond about 0.3 m.  The robot class needs a minimum area so that the small
# blue tape marks on the floor do not count as robots.
format: cachecons-palette/1
name: srv1
reference_size: [160, 120]
obstacle:
  hsv: [[[0, 0, 0], [179, 255, 55]]]
  erode_px: 0
  min_area_px: 0
  display_bgr: [30, 30, 30]
robot:
  hsv: [[[98, 110, 35], [130, 255, 255]]]
  erode_px: 0
  min_area_px: 8
  display_bgr: [200, 80, 20]
pucks:
  - name: red
    hsv: [[[0, 62, 150], [10, 255, 255]], [[163, 62, 150], [179, 255, 255]]]
    erode_px: 0
    min_area_px: 2
    display_bgr: [40, 40, 220]
  - name: green
    hsv: [[[50, 40, 80], [95, 255, 255]]]
    erode_px: 0
    min_area_px: 2
    display_bgr: [60, 190, 60]
