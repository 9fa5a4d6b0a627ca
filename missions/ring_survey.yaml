# ring_survey: the seed's scenario - about twenty sites in the annulus 5-15 m around the lander,
# visited in order around the ring under one tether budget.
#   nkauto dry-run missions/ring_survey.yaml --report out/ring
# Sites and rocks come from terrain/make_ring_layout.py (seeded).
# The real chain: stereo_pose localises from the Imaging Head's images (the range policy picks
# single or stacked marker sequences or passive features per fix, docs/vision.md) through the
# head calibrated from a panorama of terrain only:
#   nkauto panorama --mission missions/ring_survey.yaml out/pano_ring && \
#   nkauto calibrate out/pano_ring -o missions/calibration/ring_survey.yaml
# The plans are made on the ground's DEM, built from an all-round panorama of this mission's own
# world (three rings, 24 segments; 91 % of the cells seen, the rest are the shadows of rocks;
# S13 and S14 of the seeded layout lay in two of them and are moved 0.3 m to the nearest seen ground,
# as an operator picking sites on the DEM would):
#   nkauto panorama --mission missions/ring_survey.yaml --world --rings 3 --tilt=-44,-26,-9 \
#     --segments 24 --pan-start=0 out/pano_ring_world && \
#   nkauto terrain out/pano_ring_world --calibration missions/calibration/ring_survey.yaml \
#     --resolution 0.05 --extent=-16,-16,16,16 -o missions/terrain/ring_ground.yaml
nkauto: 1
name: ring_survey
description: Twenty sites around the lander in one sol-long excursion, 120 rocks kept off the legs.
seed: 3
include: [nkauto:standard]

world:
  terrain:
    heightmap: terrain/ring.npy     # 360 x 360 cells of 10 cm
    resolution_m: 0.1
    origin_m: [-18, -18]
  soil:
    - name: loose_sand
      circle: {center_m: [-12.5, 4.0], radius_m: 1.0}
      traction: 0.35
      slip: 0.25
      sinkage_rate: 0.2
      max_sinkage_m: 0.05
  lander: {position_m: [0, 0], radius_m: 0.5, tether_anchor_m: [0.5, 0]}
  imaging_head: {height_m: 1.5}
  rover:
    start: {position_m: [0.8, 0.0], heading_deg: 0}
    max_speed_m_s: "5 mm/s"
  tether: {budget_m: 100}
  rocks:
    - {circle: {center_m: [-5.27, 7.94], radius_m: 0.074}, height_m: 0.12}
    - {circle: {center_m: [-10.63, -11.72], radius_m: 0.111}, height_m: 0.05}
    - {circle: {center_m: [-2.82, -5.99], radius_m: 0.045}, height_m: 0.12}
    - {circle: {center_m: [13.88, 0.78], radius_m: 0.147}, height_m: 0.02}
    - {circle: {center_m: [2.98, -13.25], radius_m: 0.036}, height_m: 0.05}
    - {circle: {center_m: [-12.67, 5.72], radius_m: 0.105}, height_m: 0.02}
    - {circle: {center_m: [1.45, 3.42], radius_m: 0.09}, height_m: 0.2}
    - {circle: {center_m: [7.48, 5.95], radius_m: 0.134}, height_m: 0.2}
    - {circle: {center_m: [-3.67, 1.46], radius_m: 0.1}, height_m: 0.05}
    - {circle: {center_m: [5.95, -5.12], radius_m: 0.084}, height_m: 0.05}
    - {circle: {center_m: [9.39, -1.76], radius_m: 0.063}, height_m: 0.2}
    - {circle: {center_m: [1.95, -2.17], radius_m: 0.129}, height_m: 0.2}
    - {circle: {center_m: [13.51, 5.33], radius_m: 0.059}, height_m: 0.12}
    - {circle: {center_m: [13.02, -2.18], radius_m: 0.048}, height_m: 0.2}
    - {circle: {center_m: [6.51, -7.05], radius_m: 0.106}, height_m: 0.2}
    - {circle: {center_m: [13.32, -8.54], radius_m: 0.122}, height_m: 0.12}
    - {circle: {center_m: [6.43, -6.95], radius_m: 0.106}, height_m: 0.2}
    - {circle: {center_m: [2.97, 8.88], radius_m: 0.099}, height_m: 0.05}
    - {circle: {center_m: [1.25, -6.27], radius_m: 0.129}, height_m: 0.02}
    - {circle: {center_m: [12.75, 4.98], radius_m: 0.117}, height_m: 0.2}
    - {circle: {center_m: [9.25, -9.58], radius_m: 0.089}, height_m: 0.2}
    - {circle: {center_m: [5.3, 7.8], radius_m: 0.145}, height_m: 0.05}
    - {circle: {center_m: [-1.29, 15.77], radius_m: 0.145}, height_m: 0.12}
    - {circle: {center_m: [-0.36, -3.17], radius_m: 0.128}, height_m: 0.02}
    - {circle: {center_m: [4.6, -1.37], radius_m: 0.078}, height_m: 0.12}
    - {circle: {center_m: [4.71, 4.04], radius_m: 0.123}, height_m: 0.02}
    - {circle: {center_m: [-2.09, -5.62], radius_m: 0.085}, height_m: 0.12}
    - {circle: {center_m: [10.0, -2.09], radius_m: 0.052}, height_m: 0.02}
    - {circle: {center_m: [11.41, 10.46], radius_m: 0.099}, height_m: 0.02}
    - {circle: {center_m: [-15.17, -4.91], radius_m: 0.135}, height_m: 0.02}
    - {circle: {center_m: [-11.29, 3.78], radius_m: 0.061}, height_m: 0.05}
    - {circle: {center_m: [3.05, -14.07], radius_m: 0.127}, height_m: 0.2}
    - {circle: {center_m: [0.5, 2.54], radius_m: 0.097}, height_m: 0.05}
    - {circle: {center_m: [9.7, -3.34], radius_m: 0.072}, height_m: 0.02}
    - {circle: {center_m: [5.8, -13.34], radius_m: 0.083}, height_m: 0.05}
    - {circle: {center_m: [1.83, -2.59], radius_m: 0.138}, height_m: 0.05}
    - {circle: {center_m: [0.87, -9.78], radius_m: 0.057}, height_m: 0.02}
    - {circle: {center_m: [-0.72, -5.45], radius_m: 0.031}, height_m: 0.2}
    - {circle: {center_m: [0.55, 7.37], radius_m: 0.035}, height_m: 0.05}
    - {circle: {center_m: [-4.82, 14.06], radius_m: 0.044}, height_m: 0.05}
    - {circle: {center_m: [1.58, -11.22], radius_m: 0.071}, height_m: 0.05}
    - {circle: {center_m: [-11.43, -2.75], radius_m: 0.138}, height_m: 0.2}
    - {circle: {center_m: [-6.77, -6.4], radius_m: 0.138}, height_m: 0.12}
    - {circle: {center_m: [-2.82, -0.48], radius_m: 0.142}, height_m: 0.2}
    - {circle: {center_m: [6.49, 12.62], radius_m: 0.061}, height_m: 0.05}
    - {circle: {center_m: [-1.93, -3.49], radius_m: 0.131}, height_m: 0.02}
    - {circle: {center_m: [1.32, 3.99], radius_m: 0.078}, height_m: 0.02}
    - {circle: {center_m: [8.11, 7.33], radius_m: 0.1}, height_m: 0.05}
    - {circle: {center_m: [6.7, 6.09], radius_m: 0.084}, height_m: 0.2}
    - {circle: {center_m: [-1.35, 2.62], radius_m: 0.107}, height_m: 0.05}
    - {circle: {center_m: [13.63, -4.18], radius_m: 0.118}, height_m: 0.2}
    - {circle: {center_m: [-1.67, -3.73], radius_m: 0.099}, height_m: 0.05}
    - {circle: {center_m: [-0.54, 14.05], radius_m: 0.109}, height_m: 0.12}
    - {circle: {center_m: [-5.04, -4.67], radius_m: 0.148}, height_m: 0.02}
    - {circle: {center_m: [-15.1, 2.14], radius_m: 0.055}, height_m: 0.2}
    - {circle: {center_m: [-10.89, -7.29], radius_m: 0.12}, height_m: 0.12}
    - {circle: {center_m: [-1.11, 4.86], radius_m: 0.049}, height_m: 0.02}
    - {circle: {center_m: [1.23, -8.36], radius_m: 0.075}, height_m: 0.02}
    - {circle: {center_m: [-9.13, 12.33], radius_m: 0.076}, height_m: 0.12}
    - {circle: {center_m: [-10.98, -2.41], radius_m: 0.058}, height_m: 0.2}
    - {circle: {center_m: [1.66, 2.76], radius_m: 0.05}, height_m: 0.02}
    - {circle: {center_m: [-6.34, -1.94], radius_m: 0.061}, height_m: 0.05}
    - {circle: {center_m: [10.9, -3.84], radius_m: 0.128}, height_m: 0.02}
    - {circle: {center_m: [1.43, -5.44], radius_m: 0.13}, height_m: 0.12}
    - {circle: {center_m: [1.89, -2.73], radius_m: 0.14}, height_m: 0.05}
    - {circle: {center_m: [-0.68, -4.52], radius_m: 0.088}, height_m: 0.02}
    - {circle: {center_m: [-2.3, -1.98], radius_m: 0.13}, height_m: 0.12}
    - {circle: {center_m: [2.62, 0.72], radius_m: 0.092}, height_m: 0.12}
    - {circle: {center_m: [9.84, -5.36], radius_m: 0.115}, height_m: 0.02}
    - {circle: {center_m: [-11.88, 7.88], radius_m: 0.051}, height_m: 0.12}
    - {circle: {center_m: [-2.25, 2.82], radius_m: 0.134}, height_m: 0.2}
    - {circle: {center_m: [2.18, -1.44], radius_m: 0.129}, height_m: 0.12}
    - {circle: {center_m: [0.62, -2.71], radius_m: 0.052}, height_m: 0.12}
    - {circle: {center_m: [-2.08, -7.25], radius_m: 0.062}, height_m: 0.02}
    - {circle: {center_m: [4.28, -6.81], radius_m: 0.045}, height_m: 0.05}
    - {circle: {center_m: [5.94, 2.42], radius_m: 0.122}, height_m: 0.12}
    - {circle: {center_m: [-11.1, 2.77], radius_m: 0.086}, height_m: 0.02}
    - {circle: {center_m: [11.5, 0.68], radius_m: 0.043}, height_m: 0.05}
    - {circle: {center_m: [2.48, 2.01], radius_m: 0.096}, height_m: 0.05}
    - {circle: {center_m: [-11.09, -1.57], radius_m: 0.124}, height_m: 0.05}
    - {circle: {center_m: [11.55, 2.57], radius_m: 0.04}, height_m: 0.05}
    - {circle: {center_m: [6.35, -12.41], radius_m: 0.041}, height_m: 0.12}
    - {circle: {center_m: [6.12, 8.42], radius_m: 0.066}, height_m: 0.2}
    - {circle: {center_m: [5.59, -9.13], radius_m: 0.103}, height_m: 0.2}
    - {circle: {center_m: [-2.2, 14.48], radius_m: 0.088}, height_m: 0.02}
    - {circle: {center_m: [12.06, 3.97], radius_m: 0.055}, height_m: 0.2}
    - {circle: {center_m: [-4.65, -5.49], radius_m: 0.065}, height_m: 0.2}
    - {circle: {center_m: [-11.58, 6.57], radius_m: 0.06}, height_m: 0.2}
    - {circle: {center_m: [0.78, 5.25], radius_m: 0.09}, height_m: 0.12}
    - {circle: {center_m: [-14.5, 0.2], radius_m: 0.098}, height_m: 0.12}
    - {circle: {center_m: [5.17, -0.58], radius_m: 0.087}, height_m: 0.02}
    - {circle: {center_m: [-0.72, -6.02], radius_m: 0.062}, height_m: 0.02}
    - {circle: {center_m: [-14.78, -5.87], radius_m: 0.125}, height_m: 0.12}
    - {circle: {center_m: [-9.16, 7.13], radius_m: 0.127}, height_m: 0.12}
    - {circle: {center_m: [4.49, -12.51], radius_m: 0.105}, height_m: 0.2}
    - {circle: {center_m: [1.43, 13.13], radius_m: 0.036}, height_m: 0.2}
    - {circle: {center_m: [-11.47, 9.49], radius_m: 0.039}, height_m: 0.12}
    - {circle: {center_m: [-10.47, -8.97], radius_m: 0.042}, height_m: 0.2}
    - {circle: {center_m: [-14.12, 1.19], radius_m: 0.041}, height_m: 0.2}
    - {circle: {center_m: [2.7, -2.92], radius_m: 0.136}, height_m: 0.02}
    - {circle: {center_m: [-6.69, 13.47], radius_m: 0.1}, height_m: 0.12}
    - {circle: {center_m: [7.01, 0.75], radius_m: 0.037}, height_m: 0.12}
    - {circle: {center_m: [-2.98, 0.94], radius_m: 0.08}, height_m: 0.02}
    - {circle: {center_m: [-2.1, 1.93], radius_m: 0.108}, height_m: 0.02}
    - {circle: {center_m: [0.25, -9.04], radius_m: 0.097}, height_m: 0.02}
    - {circle: {center_m: [-2.18, 2.73], radius_m: 0.102}, height_m: 0.02}
    - {circle: {center_m: [10.2, -9.76], radius_m: 0.145}, height_m: 0.12}
    - {circle: {center_m: [-7.12, -2.8], radius_m: 0.037}, height_m: 0.2}
    - {circle: {center_m: [-12.91, -7.98], radius_m: 0.035}, height_m: 0.12}
    - {circle: {center_m: [11.99, -1.12], radius_m: 0.042}, height_m: 0.2}
    - {circle: {center_m: [6.2, 4.96], radius_m: 0.143}, height_m: 0.02}
    - {circle: {center_m: [-5.34, -10.81], radius_m: 0.102}, height_m: 0.02}
    - {circle: {center_m: [-7.83, 3.71], radius_m: 0.126}, height_m: 0.2}
    - {circle: {center_m: [-0.79, -6.71], radius_m: 0.11}, height_m: 0.12}
    - {circle: {center_m: [-2.42, -7.79], radius_m: 0.05}, height_m: 0.02}
    - {circle: {center_m: [3.11, -12.56], radius_m: 0.12}, height_m: 0.05}
    - {circle: {center_m: [-12.33, 10.16], radius_m: 0.14}, height_m: 0.05}
    - {circle: {center_m: [-5.54, 11.38], radius_m: 0.041}, height_m: 0.2}
    - {circle: {center_m: [11.79, 4.9], radius_m: 0.109}, height_m: 0.05}
    - {circle: {center_m: [-4.31, 1.59], radius_m: 0.13}, height_m: 0.02}

control:
  rate_hz: 1
  on_track_margin_m: 0.05
  off_track_margin_m: 0.25
  tolerance_m: 0.04
  heading_tolerance_deg: 3
  time_limit_s: 40000
  fix_interval_s: 5

plugins:
  rover: pymunk_world
  localiser: stereo_pose        # nkauto_vision: Imaging Head stereo, range policy (docs/vision.md)
  perception: active_marker
  planner: hierarchical_astar  # nkauto_planning: corridor + refinement + validated PSL
  options:
    stereo_pose: {calibration: calibration/ring_survey.yaml}

sites:
  S01: {position_m: [9.74, 0.36], priority: 1}
  S02: {position_m: [10.19, 3.33], priority: 2}
  S03: {position_m: [10.08, 6.53], priority: 3}
  S04: {position_m: [6.94, 9.33], priority: 1}
  S05: {position_m: [4.37, 11.34], priority: 2}
  S06: {position_m: [-0.15, 8.45], priority: 3}
  S07: {position_m: [-2.34, 7.39], priority: 1}
  S08: {position_m: [-3.84, 4.78], priority: 2}
  S09: {position_m: [-4.51, 3.37], priority: 3}
  S10: {position_m: [-6.09, 1.84], priority: 1}
  S11: {position_m: [-8.68, -0.06], priority: 2}
  S12: {position_m: [-9.93, -3.73], priority: 3}
  S13: {position_m: [-10.51, -7.61], priority: 1, comment: "moved 0.3 m out of a rock's shadow"}
  S14: {position_m: [-8.19, -10.05], priority: 2, comment: "moved 0.3 m out of a rock's shadow"}
  S15: {position_m: [-2.67, -9.66], priority: 3}
  S16: {position_m: [0.2, -8.03], priority: 1}
  S17: {position_m: [2.12, -6.5], priority: 2}
  S18: {position_m: [3.06, -4.54], priority: 3}
  S19: {position_m: [4.54, -3.05], priority: 1}
  S20: {position_m: [6.59, -2.45], priority: 2}

plan:
  - excursion: {sites: [S01, S02, S03, S04, S05, S06, S07, S08, S09, S10]}
  - excursion: {sites: [S11, S12, S13, S14, S15, S16, S17, S18, S19, S20]}

ground:
  dem: terrain/ring_ground.yaml   # the DEM the ground built from the all-round panorama (see the header)
