heights: ring_ground_heights.npy
resolution: 0.05
origin:
- -16.0
- -16.0
imaging_head:
- 0.0
- 0.0
- 1.533001132036675
