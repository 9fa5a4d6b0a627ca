# The ISC fault catalogue, one entry per fault kind (docs/isc.md), for campaigns over any mission:
#   nkauto campaign missions/demo.yaml --faults nkauto:catalogue --runs 45 --workers 2
#   nkauto campaign missions/ring_survey.yaml --faults nkauto:catalogue --runs 200 --workers 2
# Each fault starts at a share of the mission's fault-free run (start_frac; the campaign simulates
# that run once), so the catalogue fits missions of any length (the shares were the ring's
# 2 000-12 000 s of a 24 000 s run). Run i injects entry i mod 15; its start is jittered by
# +-25 % per run. Faults of the world
# appear by place (ahead_m on the rover's path once it drives after start_s), so they hit the
# rover in every run whatever the start jitter. The link faults matter only while the rover
# waits for the operator (ptu_offset); alone they must leave the mission unharmed. So must the
# lever shadow: it falls only while the cab levers are raised (a reconfiguration for visibility).
nkauto: 1
faults:
  - {kind: slip_patch, start_frac: 0.08, ahead_m: 0.5, radius_m: 0.6, severity: 0.5}
  - {kind: loose_soil, start_frac: 0.12, ahead_m: 0.5, radius_m: 0.4, severity: 0.36}
  - {kind: cab_on_rock, start_frac: 0.17, ahead_m: 0.5, radius_m: 0.03, height_m: 0.06}
  - {kind: degraded_track, start_frac: 0.21, track: left, factor: 0.7}
  - {kind: dead_led, start_frac: 0.25, led: 1}
  - {kind: ih_vibration, start_frac: 0.29, duration_s: 3000, rate: 0.1, vibration_px: 1.0, size_m: 0.4}
  - {kind: illumination_change, start_frac: 0.33, duration_s: 3000, period_s: 60, dark_s: 30, depth: 0.1}
  - {kind: ptu_offset, start_frac: 0.38, offset_deg: 1.0}
  - {kind: localisation_dropout, start_frac: 0.42, duration_s: 30}
  - {kind: link_blackout, start_frac: 0.46, duration_s: 1800}
  - {kind: link_delay, start_frac: 0.46, duration_s: 3600, extra_s: 600}
  - {kind: plugin_raises, start_frac: 0.50, duration_s: 120}
  - {kind: blooming, start_frac: 0.27, duration_s: 120, gain: 200}
  - {kind: occluding_rock, start_frac: 0.31, led: 2}
  - {kind: lever_shadow, start_frac: 0.35, leds: [2, 3], attenuation: 0.1, min_angle_deg: 10}
