nkauto: 1
name: minimal
description: "smallest useful mission"
seed: 7
include: [lib/standard.yaml]
world:
  terrain:
    generate: {size_m: [20, 20], resolution_m: 0.1, relief_m: 0.05, wavelength_m: 4, slope_deg: [2, 0]}
  soil:
    - {name: loose_sand, circle: {center_m: [3, 0], radius_m: "50 cm"}, traction: 0.35, slip: 0.25}
  rocks:
    - {polygon_m: [[1, 2], [1, 2.2], [1.2, 2]], height_m: "10 cm"}   # clockwise: fixed silently
    - {circle: {center_m: [-2, -2], radius_m: 0.1}, height_m: 0.05}
  rock_field: {count: 10, seed: 3}
  lander: {position_m: [0, 0], radius_m: "30 cm", tether_anchor_m: [0.3, 0]}
  imaging_head: {height_m: 1.5}
  rover:
    start: {position_m: [0.9, 0], heading_deg: 90}
    max_speed_m_s: "5 mm/s"
  tether: {budget_m: 30}
control: {heading_tolerance_deg: 3, time_limit_s: "2 h"}
plugins:
  rover: pymunk_world
  localiser: truth_noise
  planner: straight_line
  options: {truth_noise: {sigma_m: 0.005}}
sites:
  A: {position_m: [2, 1], priority: 2, comment: basalt}
  B: {position_m: ["-150 cm", 3]}
routines:
  - name: excursion
    level: compound_task
    params: {sites: sites}
    tree: {sequence: [{visit_all: {sites: $sites}}]}
plan:
  - excursion: {sites: [A, B]}
faults:
  - {kind: loose_soil, start_s: "1 min", traction: 0.2}
