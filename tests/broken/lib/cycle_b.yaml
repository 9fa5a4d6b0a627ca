nkauto: 1
routines: []
include:
  - cycle_a.yaml
