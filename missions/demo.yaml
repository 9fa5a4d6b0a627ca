# demo: three sites near the lander, end to end on the real chain: the Imaging Head's stereo
# images localise the rover (stereo_pose, active markers), the hierarchical A* plans on the
# terrain, the pymunk world drives. About half a minute of wall time.
#   nkauto dry-run missions/demo.yaml --report out/demo
# A fix (the LEDs flash, both cameras capture a window round the predicted rover, detection and
# pose) at least every control.fix_interval_s, dead reckoning between; arrivals and off-track
# decisions always wait for a real fix. The head the localiser believes is calibration/demo.yaml,
# made from this mission's (perturbed) head at half resolution (the near sites need no more,
# docs/calibration.md):
#   nkauto panorama --mission missions/demo.yaml --size 512x512 out/pano_demo && \
#   nkauto calibrate out/pano_demo -o missions/calibration/demo.yaml
# Plans are made on the ground's DEM, terrain/demo_ground.yaml, built from a panorama of this
# mission's own world through the calibrated head (three rings, so that the ground beside the
# lander is seen; ground it did not see cannot be planned through):
#   nkauto panorama --mission missions/demo.yaml --world --size 512x512 --rings 3 \
#     --tilt=-50,-36,-22 --segments 8 --pan-start=-60 out/pano_demo_world && \
#   nkauto terrain out/pano_demo_world --calibration missions/calibration/demo.yaml \
#     --resolution 0.05 --extent=-1,-3.5,5,3.5 -o missions/terrain/demo_ground.yaml
nkauto: 1
name: demo
description: Three sites near the lander on gentle terrain, a loose-sand patch and a few rocks off the path.
seed: 7
include: [nkauto:standard]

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
  fix_interval_s: 5

plugins:
  rover: pymunk_world
  localiser: stereo_pose       # nkauto_vision: Imaging Head stereo, range policy (docs/vision.md)
  perception: active_marker
  planner: hierarchical_astar  # nkauto_planning: corridor + refinement + validated PSL
  options:
    stereo_pose: {calibration: calibration/demo.yaml}

sites:
  A: {position_m: [2.0, 0.9], priority: 1, comment: "layered outcrop"}
  B: {position_m: [2.9, -0.6], priority: 2, comment: "dark pebble"}
  C: {position_m: [1.6, -1.7], priority: 1, comment: "dust-free rock face"}

plan:
  - excursion: {sites: [A, B, C]}

ground:
  dem: terrain/demo_ground.yaml   # the DEM the ground built from the panorama (see the header)
