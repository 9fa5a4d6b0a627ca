# A small fault catalogue for the campaign tests (run i injects entry i mod 3).
nkauto: 1
faults:
  - {kind: degraded_track, start_s: 50, track: left, factor: 0.6}
  - {kind: localisation_dropout, start_s: 100, duration_s: 20}
  - {kind: loose_soil, start_s: 0, center_m: [1.45, 0.25], radius_m: 0.3}
