heights: demo_ground_heights.npy
resolution: 0.05
origin:
- -1.0
- -3.5
imaging_head:
- 0.0
- 0.0
- 1.445970461868738
