nkauto_qualification: 1
mission: sol_ops
mission_file: sol_ops.yaml
nkauto_version: 0.2.0
suite: 1
context: 05bfd5b99653b776
worst_case:
  slope_deg: 23.0
  soil: {name: default, traction: 0.7, slip: 0.03, sinkage_rate: 0.0, max_sinkage_m: 0.0}
  far_range_m: 3.52
  scenarios: {nominal: 'test terrain, default soil', slope: course straight up the steepest allowed slope, soil: the
      mission's loosest soil everywhere, localisation: 'course at the farthest site range, gross outliers', blind: no
      fix while crossing the middle of the course, obstacle: an obstacle that cannot be overcome}
terrain:
  source: generated
  digest: 0223a95d1eedda85
  shape: [113, 113]
  resolution_m: 0.1
routines:
  lower_instrument:
    hash: b9e79fd77a967b115047c7e11ff5804fb259d72f667508f4d3c53ac1946b1893
    level: actuation
    qualified: true
    calls: []
    leaves: [set_cab_levers (builtin nkauto-builtin 0.2.0), wait (builtin nkauto-builtin 0.2.0)]
    passed: [nominal, slope, soil, localisation, blind, obstacle]
    failed: []
    scenarios:
      nominal: {outcome: SUCCESS, sim_s: 20.0, moved_m: 0.0, verdict: ok, passed: true}
      slope: {outcome: SUCCESS, sim_s: 20.0, moved_m: 0.0, verdict: ok, passed: true}
      soil: {outcome: SUCCESS, sim_s: 20.0, moved_m: 0.0, verdict: ok, passed: true}
      localisation: {outcome: SUCCESS, sim_s: 20.0, moved_m: 0.0, verdict: ok, passed: true}
      blind: {outcome: SUCCESS, sim_s: 20.0, moved_m: 0.0, verdict: ok, passed: true}
      obstacle: {outcome: SUCCESS, sim_s: 20.0, moved_m: 0.0, verdict: ok, passed: true}
    note: null
    timestamp: '2026-12-18T17:24:17Z'
    nkauto_version: 0.2.0
    suite: 1
    terrain: 0223a95d1eedda85
    seed: 3
    wall_s: 1.62
  raise_instrument:
    hash: a28eb1202e304aa496109863872624987ed445286d8cdc1b26166ce7b205892e
    level: actuation
    qualified: true
    calls: []
    leaves: [set_cab_levers (builtin nkauto-builtin 0.2.0), wait (builtin nkauto-builtin 0.2.0)]
    passed: [nominal, slope, soil, localisation, blind, obstacle]
    failed: []
    scenarios:
      nominal: {outcome: SUCCESS, sim_s: 10.0, moved_m: 0.0, verdict: ok, passed: true}
      slope: {outcome: SUCCESS, sim_s: 10.0, moved_m: 0.0, verdict: ok, passed: true}
      soil: {outcome: SUCCESS, sim_s: 10.0, moved_m: 0.0, verdict: ok, passed: true}
      localisation: {outcome: SUCCESS, sim_s: 10.0, moved_m: 0.0, verdict: ok, passed: true}
      blind: {outcome: SUCCESS, sim_s: 10.0, moved_m: 0.0, verdict: ok, passed: true}
      obstacle: {outcome: SUCCESS, sim_s: 10.0, moved_m: 0.0, verdict: ok, passed: true}
    note: null
    timestamp: '2026-12-18T17:24:17Z'
    nkauto_version: 0.2.0
    suite: 1
    terrain: 0223a95d1eedda85
    seed: 3
    wall_s: 0.05
  take_fix:
    hash: 35ac9398d5c5a730a4b39a5adb47fd47ecbba33412f413ce80f2c0310c98d97c
    level: action
    qualified: true
    calls: []
    leaves: [localise (builtin nkauto-builtin 0.2.0), point_ptu_at_rover (builtin nkauto-builtin 0.2.0)]
    passed: [nominal, slope, soil, localisation, blind, obstacle]
    failed: []
    scenarios:
      nominal: {outcome: SUCCESS, sim_s: 1.4, moved_m: 0.0, verdict: ok, passed: true}
      slope: {outcome: SUCCESS, sim_s: 1.4, moved_m: 0.0, verdict: ok, passed: true}
      soil: {outcome: SUCCESS, sim_s: 1.4, moved_m: 0.0, verdict: ok, passed: true}
      localisation: {outcome: SUCCESS, sim_s: 0.3, moved_m: 0.0, verdict: ok, passed: true}
      blind:
        outcome: FAILURE
        sim_s: 0.0
        moved_m: 0.0
        isc_events: [lost]
        verdict: safe
        passed: true
      obstacle: {outcome: SUCCESS, sim_s: 1.4, moved_m: 0.0, verdict: ok, passed: true}
    note: null
    timestamp: '2026-12-18T17:24:18Z'
    nkauto_version: 0.2.0
    suite: 1
    terrain: 0223a95d1eedda85
    seed: 3
    wall_s: 0.53
  follow_segment:
    hash: bb21d56a958c32d89a47b78dedc8bba6d42ffd1c7c9ababcde4824c1fa32e037
    level: piloting
    qualified: true
    calls: []
    leaves: [face_segment_end (builtin nkauto-builtin 0.2.0), track_segment (builtin nkauto-builtin 0.2.0)]
    passed: [nominal, slope, soil, localisation, blind, obstacle]
    failed: []
    scenarios:
      nominal: {outcome: SUCCESS, sim_s: 170.1, moved_m: 0.572, target_error_m: 0.028, verdict: ok, passed: true}
      slope: {outcome: SUCCESS, sim_s: 207.1, moved_m: 0.571, target_error_m: 0.03, verdict: ok, passed: true}
      soil: {outcome: SUCCESS, sim_s: 170.1, moved_m: 0.572, target_error_m: 0.028, verdict: ok, passed: true}
      localisation: {outcome: SUCCESS, sim_s: 181.3, moved_m: 0.593, target_error_m: 0.007, verdict: ok, passed: true}
      blind:
        outcome: FAILURE
        sim_s: 42.8
        moved_m: 0.177
        target_error_m: 0.423
        isc_events: [lost]
        verdict: safe
        passed: true
      obstacle:
        outcome: FAILURE
        sim_s: 105.1
        moved_m: 0.165
        target_error_m: 0.435
        isc_events: [no_progress]
        verdict: safe
        passed: true
    note: null
    timestamp: '2026-12-18T17:24:20Z'
    nkauto_version: 0.2.0
    suite: 1
    terrain: 0223a95d1eedda85
    seed: 3
    wall_s: 2.39
  reach_site:
    hash: 7de31afa38344568980f0be7c39cd3d59f232ce5d60d755de8d75a05833e9cee
    level: task
    qualified: true
    calls: [take_fix, follow_segment]
    leaves: [plan_path (builtin nkauto-builtin 0.2.0), check_at_site (builtin nkauto-builtin 0.2.0)]
    passed: [nominal, slope, soil, localisation, blind, obstacle]
    failed: []
    scenarios:
      nominal: {outcome: SUCCESS, sim_s: 169.4, moved_m: 0.571, target_error_m: 0.029, verdict: ok, passed: true}
      slope: {outcome: SUCCESS, sim_s: 207.4, moved_m: 0.571, target_error_m: 0.029, verdict: ok, passed: true}
      soil: {outcome: SUCCESS, sim_s: 169.4, moved_m: 0.571, target_error_m: 0.029, verdict: ok, passed: true}
      localisation: {outcome: SUCCESS, sim_s: 187.4, moved_m: 0.589, target_error_m: 0.011, verdict: ok, passed: true}
      blind:
        outcome: SUCCESS
        sim_s: 992.5
        moved_m: 0.629
        target_error_m: 0.029
        isc_events: [lost]
        strategies: [back_into_view, relocalise_and_retry]
        verdict: ok
        passed: true
      obstacle:
        outcome: FAILURE
        sim_s: 1519.8
        moved_m: 0.376
        target_error_m: 0.976
        isc_events: [no_progress]
        strategies: [back_off_and_reroute, back_off_and_retry, wiggle_free]
        verdict: safe
        passed: true
    note: null
    timestamp: '2026-12-18T17:24:27Z'
    nkauto_version: 0.2.0
    suite: 1
    terrain: 0223a95d1eedda85
    seed: 3
    wall_s: 7.3
  measure_at_site:
    hash: 2a168a08096703b3d92ce2bcc3d2becb3242b94a5c5b7fd47ec4863788bda605
    level: task
    qualified: true
    calls: [lower_instrument, raise_instrument]
    leaves: [measure (builtin nkauto-builtin 0.2.0)]
    passed: [nominal, slope, soil, localisation, blind, obstacle]
    failed: []
    scenarios:
      nominal: {outcome: SUCCESS, sim_s: 40.0, moved_m: 0.0, verdict: ok, passed: true}
      slope: {outcome: SUCCESS, sim_s: 40.0, moved_m: 0.0, verdict: ok, passed: true}
      soil: {outcome: SUCCESS, sim_s: 40.0, moved_m: 0.0, verdict: ok, passed: true}
      localisation: {outcome: SUCCESS, sim_s: 40.0, moved_m: 0.0, verdict: ok, passed: true}
      blind: {outcome: SUCCESS, sim_s: 40.0, moved_m: 0.0, verdict: ok, passed: true}
      obstacle: {outcome: SUCCESS, sim_s: 40.0, moved_m: 0.0, verdict: ok, passed: true}
    note: null
    timestamp: '2026-12-18T17:24:27Z'
    nkauto_version: 0.2.0
    suite: 1
    terrain: 0223a95d1eedda85
    seed: 3
    wall_s: 0.05
  visit_site:
    hash: 09a8491a2eb3491d690419a9a578f9864a532ffb77c0ac93a6fe7177d7d2e086
    level: activity
    qualified: true
    calls: [reach_site, measure_at_site]
    leaves: [downlink (builtin nkauto-builtin 0.2.0)]
    passed: [nominal, slope, soil, localisation, blind, obstacle]
    failed: []
    scenarios:
      nominal: {outcome: SUCCESS, sim_s: 319.8, moved_m: 0.571, target_error_m: 0.029, verdict: ok, passed: true}
      slope: {outcome: SUCCESS, sim_s: 357.8, moved_m: 0.571, target_error_m: 0.029, verdict: ok, passed: true}
      soil: {outcome: SUCCESS, sim_s: 319.8, moved_m: 0.571, target_error_m: 0.029, verdict: ok, passed: true}
      localisation: {outcome: SUCCESS, sim_s: 337.4, moved_m: 0.589, target_error_m: 0.011, verdict: ok, passed: true}
      blind:
        outcome: SUCCESS
        sim_s: 1142.8
        moved_m: 0.629
        target_error_m: 0.029
        isc_events: [lost]
        strategies: [back_into_view, relocalise_and_retry]
        verdict: ok
        passed: true
      obstacle:
        outcome: FAILURE
        sim_s: 1519.8
        moved_m: 0.376
        target_error_m: 0.976
        isc_events: [no_progress]
        strategies: [back_off_and_reroute, back_off_and_retry, wiggle_free]
        verdict: safe
        passed: true
    note: null
    timestamp: '2026-12-18T17:24:34Z'
    nkauto_version: 0.2.0
    suite: 1
    terrain: 0223a95d1eedda85
    seed: 3
    wall_s: 6.79
  excursion:
    hash: 051d11bd93b278ea33ea875b7dc54a0dc76e1ab7b03a0a8978511bc385e740b8
    level: compound_task
    qualified: true
    calls: [visit_site]
    leaves: []
    passed: [nominal, slope, soil, localisation, blind, obstacle]
    failed: []
    scenarios:
      nominal: {outcome: SUCCESS, sim_s: 319.8, moved_m: 0.571, target_error_m: 0.029, verdict: ok, passed: true}
      slope: {outcome: SUCCESS, sim_s: 357.8, moved_m: 0.571, target_error_m: 0.029, verdict: ok, passed: true}
      soil: {outcome: SUCCESS, sim_s: 319.8, moved_m: 0.571, target_error_m: 0.029, verdict: ok, passed: true}
      localisation: {outcome: SUCCESS, sim_s: 337.4, moved_m: 0.589, target_error_m: 0.011, verdict: ok, passed: true}
      blind:
        outcome: SUCCESS
        sim_s: 1142.8
        moved_m: 0.629
        target_error_m: 0.029
        isc_events: [lost]
        strategies: [back_into_view, relocalise_and_retry]
        verdict: ok
        passed: true
      obstacle:
        outcome: FAILURE
        sim_s: 1519.8
        moved_m: 0.376
        target_error_m: 0.976
        isc_events: [no_progress]
        strategies: [back_off_and_reroute, back_off_and_retry, wiggle_free]
        verdict: safe
        passed: true
    note: null
    timestamp: '2026-12-18T17:24:40Z'
    nkauto_version: 0.2.0
    suite: 1
    terrain: 0223a95d1eedda85
    seed: 3
    wall_s: 6.17
