format: cachecons-homography/1
image_to_arena:
- [0.0021044824952755575, 1.460278075734704e-20, -1.0764427963334475]
- [-0.0, -0.0021100677464058765, 1.0720786787379548]
- [0.0, 6.3826642576809e-05, 1.0]
plane_z_m: 0.1
note: 'srv1 emulator: its overhead camera''s tag plane'
