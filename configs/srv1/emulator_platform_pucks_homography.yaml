format: cachecons-homography/1
image_to_arena:
- [0.002186831810308079, -1.5174193917417138e-20, -1.1185644709725826]
- [-0.0, -0.0021922164626458403, 1.1205966232884823]
- [0.0, 6.3826642576809e-05, 1.0]
plane_z_m: 0.01
note: 'srv1 emulator: its overhead camera''s puck-top plane'
