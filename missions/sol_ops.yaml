# sol_ops: one sol of operations end to end over the space link (docs/operations.md).
#   nkauto sol-ops missions/sol_ops.yaml --seed 0 --report out/sol_ops
# The lander's stereo panorama goes down by CFDP; the ground calibrates the Imaging Head, builds
# the DEM from the panorama, orders and plans the sites on it under the tether budget, qualifies
# the routines and uplinks the compound task; the rover visits the sites autonomously while
# telemetry comes down; a PTU offset injected on the way makes the ISC ask the operator, over the
# same link (20 min each way); the rover carries on through a gap between passes; at the end of
# the sol the run's telemetry file goes down.
# The ring_survey terrain and the rocks near the lander; the sites lie in the sector that the
# panorama sees (1-4 m in front of the lander), so the ground plans on what it has seen.
# On board the rover is localised by stereo_pose through the head calibrated at the previous
# sol (calibration/sol_ops.yaml, from a panorama of terrain only:
#   nkauto panorama --mission missions/sol_ops.yaml --size 512x512 out/pano_sol && \
#   nkauto calibrate out/pano_sol -o missions/calibration/sol_ops.yaml);
# a re-plan after a recovery is made on the ground's DEM of this sol, which went up with the task.
nkauto: 1
name: sol_ops
description: A sol of six sites in front of the lander, planned on the DEM from the panorama, with a PTU offset.
seed: 3
include: [nkauto:standard]

world:
  terrain:
    heightmap: terrain/ring.npy     # 360 x 360 cells of 10 cm
    resolution_m: 0.1
    origin_m: [-18, -18]
  lander: {position_m: [0, 0], radius_m: 0.5, tether_anchor_m: [0.5, 0]}
  imaging_head: {height_m: 1.5}
  rover:
    start: {position_m: [1.0, 0.0], heading_deg: 0}
    max_speed_m_s: "5 mm/s"
  tether: {budget_m: 40}
  rocks:
    - {circle: {center_m: [1.45, 3.42], radius_m: 0.09}, height_m: 0.2}
    - {circle: {center_m: [1.95, -2.17], radius_m: 0.129}, height_m: 0.2}
    - {circle: {center_m: [4.6, -1.37], radius_m: 0.078}, height_m: 0.12}
    - {circle: {center_m: [4.71, 4.04], radius_m: 0.123}, height_m: 0.02}
    - {circle: {center_m: [1.83, -2.59], radius_m: 0.138}, height_m: 0.05}
    - {circle: {center_m: [1.66, 2.76], radius_m: 0.05}, height_m: 0.02}
    - {circle: {center_m: [1.89, -2.73], radius_m: 0.14}, height_m: 0.05}
    - {circle: {center_m: [2.62, 0.72], radius_m: 0.092}, height_m: 0.12}
    - {circle: {center_m: [2.18, -1.44], radius_m: 0.129}, height_m: 0.12}
    - {circle: {center_m: [5.94, 2.42], radius_m: 0.122}, height_m: 0.12}
    - {circle: {center_m: [2.48, 2.01], radius_m: 0.096}, height_m: 0.05}
    - {circle: {center_m: [5.17, -0.58], radius_m: 0.087}, height_m: 0.02}
    - {circle: {center_m: [2.7, -2.92], radius_m: 0.136}, height_m: 0.02}

control:
  rate_hz: 1
  on_track_margin_m: 0.05
  off_track_margin_m: 0.25
  tolerance_m: 0.04
  heading_tolerance_deg: 3
  time_limit_s: 30000
  fix_interval_s: 5

plugins:
  rover: pymunk_world
  localiser: stereo_pose        # the real chain: the Imaging Head's images (docs/vision.md)
  perception: active_marker
  planner: hierarchical_astar
  options:
    stereo_pose: {calibration: calibration/sol_ops.yaml}

sites:
  S1: {position_m: [2.0, 0.3], priority: 1}
  S2: {position_m: [3.0, 1.3], priority: 2}
  S3: {position_m: [2.2, 1.6], priority: 2}
  S4: {position_m: [3.5, 0.4], priority: 1}
  S5: {position_m: [3.2, -1.4], priority: 2}
  S6: {position_m: [2.3, -0.9], priority: 1}

plan:
  - excursion: {sites: [S1, S2, S3, S4, S5, S6]}   # the ground orders them and drops what it cannot reach

# One fault, on the way (run time, from the start of the execution): the Imaging Head's PTU
# slips by 2 deg, every fix turns about the head; the ISC suspects a PTU offset and asks the operator.
faults:
  - {kind: ptu_offset, start_s: 1500, offset_deg: 2.0}

operations:
  link:
    delay_s: 1200              # 20 min one way (the seed's worst case)
    uplink_bit_s: 2000
    downlink_bit_s: 32000
    loss: 0.01                 # 1 % of the frames lost, both directions
    blackouts:                 # unplanned: what is sent meanwhile is lost (Mars time from the start of the sol)
      - {start_s: 11000, end_s: 11600}
    contacts:                  # planned passes: between them the radios hold their queues
      - {start_s: 0, end_s: 15000}
      - {start_s: 16800, end_s: 40000}
  panorama:
    rings: 2
    segments: 6
    image_px: [512, 512]
    tilt_deg: [-46, -32]   # ring 0 sees the ground 0.95-2.2 m away, ring 1 1.6-4 m
    pan_start_deg: -37.5
    pan_step_deg: 15
    capture_s: 30
  terrain:
    method: seed_ncc_dp
    resolution_m: 0.05
  telemetry:
    housekeeping_s: 600
  ground:                     # from the last panorama file on the ground to the uplink:
    computer_factor: 1.0      # the ground's measured computation (calibration, DEM, planning,
    review_s: 1800            # qualification) x this, plus the operators' review
