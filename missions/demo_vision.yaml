# demo_vision: the demo mission localised by the Imaging Head (stereo_pose, active markers).
#   nkauto dry-run missions/demo_vision.yaml --report out/demo_vision
# Every control tick (1 Hz) takes a real fix: the LEDs flash, a region of interest around the
# predicted rover is captured by both cameras, detected and estimated (about 20 ms a fix).
# The head the localiser believes is calibration/demo_vision.yaml, made from this mission's head
# (at half resolution; the near sites do not need more, docs/calibration.md):
#   nkauto panorama --mission missions/demo_vision.yaml --size 512x512 out/pano_demo && \
#   nkauto calibrate out/pano_demo -o missions/calibration/demo_vision.yaml
nkauto: 1
name: demo_vision
description: Three sites near the lander on gentle terrain, a loose-sand patch and a few rocks off the path.
seed: 7
include: [lib/standard.yaml]

world:
  terrain:
    heightmap: terrain/demo.npy     # 240 x 240 cells of 5 cm
    resolution_m: 0.05
    origin_m: [-6, -6]
  soil:
    - name: loose_sand
      circle: {center_m: [3.6, 1.8], radius_m: 0.6}
      traction: 0.35
      slip: 0.25
      sinkage_rate: 0.2
      max_sinkage_m: 0.05
  rocks:
    - {circle: {center_m: [2.2, -0.2], radius_m: 0.12}, height_m: 0.15}
    - {circle: {center_m: [1.2, 1.3], radius_m: 0.08}, height_m: 0.05}
    - {polygon_m: [[3.0, -1.6], [3.3, -1.5], [3.2, -1.2], [2.9, -1.3]], height_m: 0.2}
  lander: {position_m: [0, 0], radius_m: 0.5, tether_anchor_m: [0.5, 0]}
  imaging_head: {height_m: 1.5}
  rover:
    start: {position_m: [0.8, 0.0], heading_deg: 0}
    max_speed_m_s: "5 mm/s"
  tether: {budget_m: 30}

control:
  rate_hz: 1
  on_track_margin_m: 0.05
  off_track_margin_m: 0.25
  tolerance_m: 0.04
  heading_tolerance_deg: 3
  time_limit_s: 6000

plugins:
  rover: pymunk_world
  localiser: stereo_pose      # Imaging Head stereo model-based pose estimation (plugin vision)
  perception: active_marker
  planner: straight_line      # test double until the planning plugin lands
  options:
    stereo_pose: {calibration: calibration/demo_vision.yaml}

sites:
  A: {position_m: [2.0, 0.9], priority: 1, comment: "layered outcrop"}
  B: {position_m: [2.9, -0.6], priority: 2, comment: "dark pebble"}
  C: {position_m: [1.6, -1.7], priority: 1, comment: "dust-free rock face"}

plan:
  - excursion: {sites: [A, B, C]}
