nkauto: 1
name: broken
world:
  terrain:
    generate: {size_m: [8, 8], resolution_m: 0.1}
  lander: {position_m: [0, 0], radius_m: 0.5}
  imaging_head: {height_m: 1.5}
  rover: {start: {position_m: [0.9, 0]}}
  tether: {budget_m: 30}
plugins: {rover: pymunk_world, localiser: truth_noise, planner: hierarchical_astar}
sites:
  A: {position_m: [2, 1]}
plan:
  - excursion: {sites: [A]}
ground:
  dem: terrain/no_such_dem.yaml
