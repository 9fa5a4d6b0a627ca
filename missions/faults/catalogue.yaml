# The ISC fault catalogue, one entry per fault kind (docs/isc.md), for campaigns over
# missions/ring_survey.yaml:
#   nkauto campaign missions/ring_survey.yaml --faults missions/faults/catalogue.yaml --runs 200 --workers 2
# Run i injects entry i mod 15; its start_s is jittered by +-25 % per run. Faults of the world
# appear by place (ahead_m on the rover's path once it drives after start_s), so they hit the
# rover in every run whatever the start jitter. The link faults matter only while the rover
# waits for the operator (ptu_offset); alone they must leave the mission unharmed. So must the
# lever shadow: it falls only while the cab levers are raised (a reconfiguration for visibility).
nkauto: 1
faults:
  - {kind: slip_patch, start_s: 2000, ahead_m: 0.5, radius_m: 0.6, severity: 0.5}
  - {kind: loose_soil, start_s: 3000, ahead_m: 0.5, radius_m: 0.4, severity: 0.36}
  - {kind: cab_on_rock, start_s: 4000, ahead_m: 0.5, radius_m: 0.03, height_m: 0.06}
  - {kind: degraded_track, start_s: 5000, track: left, factor: 0.7}
  - {kind: dead_led, start_s: 6000, led: 1}
  - {kind: ih_vibration, start_s: 7000, duration_s: 3000, rate: 0.1, vibration_px: 1.0, size_m: 0.4}
  - {kind: illumination_change, start_s: 8000, duration_s: 3000, period_s: 60, dark_s: 30, depth: 0.1}
  - {kind: ptu_offset, start_s: 9000, offset_deg: 1.0}
  - {kind: localisation_dropout, start_s: 10000, duration_s: 30}
  - {kind: link_blackout, start_s: 11000, duration_s: 1800}
  - {kind: link_delay, start_s: 11000, duration_s: 3600, extra_s: 600}
  - {kind: plugin_raises, start_s: 12000, duration_s: 120}
  - {kind: blooming, start_s: 6500, duration_s: 120, gain: 200}
  - {kind: occluding_rock, start_s: 7500, led: 2}
  - {kind: lever_shadow, start_s: 8500, leds: [2, 3], attenuation: 0.1, min_angle_deg: 10}
