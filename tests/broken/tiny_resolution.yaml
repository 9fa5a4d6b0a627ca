nkauto: 1
name: broken
world:
  terrain:
    generate: {size_m: [20, 20], resolution_m: 1e-320}
  lander: {position_m: [0, 0], radius_m: 0.5}
  imaging_head: {height_m: 1.5}
  rover: {start: {position_m: [0.9, 0]}}
  tether: {budget_m: 30}
plugins: {rover: pymunk_world}
sites:
  A: {position_m: [2, 1]}
plan:
  - excursion: {sites: [A]}
