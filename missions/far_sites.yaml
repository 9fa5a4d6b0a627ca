# far_sites: four sites 8-18 m out, beyond the single-sequence marker range, localised by the
# Imaging Head alone: single flashing sequences near the lander, stacked sequences of the standing
# rover at mid range, passive features (silhouette and edges) beyond the marker range. The range
# policy of stereo_pose picks the mode for each fix (docs/vision.md); the report lists the modes
# used and the handovers.
#   nkauto dry-run missions/far_sites.yaml --report out/far_sites
# The head the localiser believes is calibration/far_sites.yaml, made from this mission's head:
#   nkauto panorama --mission missions/far_sites.yaml out/pano_far && \
#   nkauto calibrate out/pano_far -o missions/calibration/far_sites.yaml
# The plans are made on the ground's DEM, built from an all-round panorama of this mission's own
# world (86 % of the cells seen; the rest are the shadows of rocks):
#   nkauto panorama --mission missions/far_sites.yaml --world --rings 3 --tilt=-44,-26,-9 \
#     --segments 24 --pan-start=0 out/pano_far_world && \
#   nkauto terrain out/pano_far_world --calibration missions/calibration/far_sites.yaml \
#     --resolution 0.05 --extent=-16,-16,16,16 -o missions/terrain/far_sites_ground.yaml
nkauto: 1
name: far_sites
description: Four sites 8-18 m out along the north-east of the ring terrain, 26 rocks kept off the legs.
seed: 11
include: [nkauto:standard]

world:
  terrain:
    heightmap: terrain/ring.npy     # 360 x 360 cells of 10 cm, +-18 m
    resolution_m: 0.1
    origin_m: [-18, -18]
  lander: {position_m: [0, 0], radius_m: 0.5, tether_anchor_m: [0.5, 0]}
  imaging_head: {height_m: 1.5}
  rover:
    start: {position_m: [0.8, 0.0], heading_deg: 0}
    max_speed_m_s: "5 mm/s"
  tether: {budget_m: 60}
  rocks:
    - {circle: {center_m: [13.88, 0.78], radius_m: 0.147}, height_m: 0.02}
    - {circle: {center_m: [7.48, 5.95], radius_m: 0.134}, height_m: 0.2}
    - {circle: {center_m: [13.51, 5.33], radius_m: 0.059}, height_m: 0.12}
    - {circle: {center_m: [2.97, 8.88], radius_m: 0.099}, height_m: 0.05}
    - {circle: {center_m: [12.75, 4.98], radius_m: 0.117}, height_m: 0.2}
    - {circle: {center_m: [5.3, 7.8], radius_m: 0.145}, height_m: 0.05}
    - {circle: {center_m: [4.6, -1.37], radius_m: 0.078}, height_m: 0.12}
    - {circle: {center_m: [4.71, 4.04], radius_m: 0.123}, height_m: 0.02}
    - {circle: {center_m: [11.41, 10.46], radius_m: 0.099}, height_m: 0.02}
    - {circle: {center_m: [6.49, 12.62], radius_m: 0.061}, height_m: 0.05}
    - {circle: {center_m: [8.11, 7.33], radius_m: 0.1}, height_m: 0.05}
    - {circle: {center_m: [6.7, 6.09], radius_m: 0.084}, height_m: 0.2}
    - {circle: {center_m: [1.66, 2.76], radius_m: 0.05}, height_m: 0.02}
    - {circle: {center_m: [2.62, 0.72], radius_m: 0.092}, height_m: 0.12}
    - {circle: {center_m: [2.18, -1.44], radius_m: 0.129}, height_m: 0.12}
    - {circle: {center_m: [5.94, 2.42], radius_m: 0.122}, height_m: 0.12}
    - {circle: {center_m: [11.5, 0.68], radius_m: 0.043}, height_m: 0.05}
    - {circle: {center_m: [2.48, 2.01], radius_m: 0.096}, height_m: 0.05}
    - {circle: {center_m: [11.55, 2.57], radius_m: 0.04}, height_m: 0.05}
    - {circle: {center_m: [6.12, 8.42], radius_m: 0.066}, height_m: 0.2}
    - {circle: {center_m: [12.06, 3.97], radius_m: 0.055}, height_m: 0.2}
    - {circle: {center_m: [5.17, -0.58], radius_m: 0.087}, height_m: 0.02}
    - {circle: {center_m: [7.01, 0.75], radius_m: 0.037}, height_m: 0.12}
    - {circle: {center_m: [11.99, -1.12], radius_m: 0.042}, height_m: 0.2}
    - {circle: {center_m: [6.2, 4.96], radius_m: 0.143}, height_m: 0.02}
    - {circle: {center_m: [11.79, 4.9], radius_m: 0.109}, height_m: 0.05}

control:
  rate_hz: 1
  on_track_margin_m: 0.05
  off_track_margin_m: 0.25
  tolerance_m: 0.04
  heading_tolerance_deg: 3
  time_limit_s: 12000
  fix_interval_s: 3               # dead reckoning between fixes (a passive fix costs ~0.3 s of computing)

plugins:
  rover: pymunk_world
  localiser: stereo_pose
  perception: active_marker
  planner: hierarchical_astar
  options:
    stereo_pose: {calibration: calibration/far_sites.yaml}

sites:
  F1: {position_m: [7.9, 1.4], priority: 1, comment: "8 m: stacked sequences"}
  F2: {position_m: [9.2, 7.7], priority: 1, comment: "12 m: passive features"}
  F3: {position_m: [10.6, 10.6], priority: 2, comment: "15 m"}
  F4: {position_m: [12.7, 12.7], priority: 1, comment: "18 m"}

plan:
  - excursion: {sites: [F1, F2, F3, F4]}

ground:
  dem: terrain/far_sites_ground.yaml   # the DEM the ground built from the all-round panorama (see the header)
