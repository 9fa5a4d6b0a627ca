nkauto_qualification: 1
mission: demo_vision
mission_file: demo_vision.yaml
nkauto_version: 0.2.0
suite: 1
context: b3860817aa53c5d2
worst_case:
  slope_deg: 23.0
  soil: {name: loose_sand, traction: 0.35, slip: 0.25, sinkage_rate: 0.2, max_sinkage_m: 0.05}
  far_range_m: 2.96
  scenarios: {nominal: 'test terrain, default soil', slope: course straight up the steepest allowed slope, soil: the
      mission's loosest soil everywhere, localisation: 'course at the farthest site range, gross outliers', blind: no
      fix while crossing the middle of the course, obstacle: an obstacle that cannot be overcome}
terrain:
  source: generated
  digest: b7560a8f6fd8d4be
  shape: [203, 203]
  resolution_m: 0.05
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
    timestamp: '2026-12-17T06:35:06Z'
    nkauto_version: 0.2.0
    suite: 1
    terrain: b7560a8f6fd8d4be
    seed: 7
    wall_s: 0.1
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
    timestamp: '2026-12-17T06:35:07Z'
    nkauto_version: 0.2.0
    suite: 1
    terrain: b7560a8f6fd8d4be
    seed: 7
    wall_s: 0.08
  take_fix:
    hash: 35ac9398d5c5a730a4b39a5adb47fd47ecbba33412f413ce80f2c0310c98d97c
    level: action
    qualified: true
    calls: []
    leaves: [localise (builtin nkauto-builtin 0.2.0), point_ptu_at_rover (builtin nkauto-builtin 0.2.0)]
    passed: [nominal, slope, soil, localisation, blind, obstacle]
    failed: []
    scenarios:
      nominal: {outcome: SUCCESS, sim_s: 0.0, moved_m: 0.0, verdict: ok, passed: true}
      slope: {outcome: SUCCESS, sim_s: 0.0, moved_m: 0.0, verdict: ok, passed: true}
      soil: {outcome: SUCCESS, sim_s: 0.0, moved_m: 0.0, verdict: ok, passed: true}
      localisation: {outcome: SUCCESS, sim_s: 0.0, moved_m: 0.0, verdict: ok, passed: true}
      blind:
        outcome: FAILURE
        sim_s: 0.0
        moved_m: 0.0
        isc_events: [lost]
        verdict: safe
        passed: true
      obstacle: {outcome: SUCCESS, sim_s: 0.0, moved_m: 0.0, verdict: ok, passed: true}
    note: null
    timestamp: '2026-12-17T06:35:12Z'
    nkauto_version: 0.2.0
    suite: 1
    terrain: b7560a8f6fd8d4be
    seed: 7
    wall_s: 5.43
  follow_segment:
    hash: bb21d56a958c32d89a47b78dedc8bba6d42ffd1c7c9ababcde4824c1fa32e037
    level: piloting
    qualified: true
    calls: []
    leaves: [face_segment_end (builtin nkauto-builtin 0.2.0), track_segment (builtin nkauto-builtin 0.2.0)]
    passed: [nominal, slope, soil, localisation, blind, obstacle]
    failed: []
    scenarios:
      nominal: {outcome: SUCCESS, sim_s: 160.0, moved_m: 0.562, target_error_m: 0.038, verdict: ok, passed: true}
      slope: {outcome: SUCCESS, sim_s: 187.0, moved_m: 0.56, target_error_m: 0.04, verdict: ok, passed: true}
      soil:
        outcome: FAILURE
        sim_s: 56.0
        moved_m: 0.153
        target_error_m: 0.447
        isc_events: [discrepancy]
        verdict: safe
        passed: true
      localisation: {outcome: SUCCESS, sim_s: 160.0, moved_m: 0.56, target_error_m: 0.04, verdict: ok, passed: true}
      blind:
        outcome: FAILURE
        sim_s: 40.0
        moved_m: 0.174
        target_error_m: 0.426
        isc_events: [lost]
        verdict: safe
        passed: true
      obstacle:
        outcome: FAILURE
        sim_s: 46.0
        moved_m: 0.165
        target_error_m: 0.435
        isc_events: [discrepancy]
        verdict: safe
        passed: true
    note: null
    timestamp: '2026-12-17T06:36:38Z'
    nkauto_version: 0.2.0
    suite: 1
    terrain: b7560a8f6fd8d4be
    seed: 7
    wall_s: 86.42
  reach_site:
    hash: 341f5c7842e28c81682ee1e003078cde06fc15829cf1c785c2764d399eb5c6cb
    level: task
    qualified: true
    calls: [take_fix, follow_segment]
    leaves: [plan_path (builtin nkauto-builtin 0.2.0), check_at_site (builtin nkauto-builtin 0.2.0)]
    passed: [nominal, slope, soil, localisation, blind, obstacle]
    failed: []
    scenarios:
      nominal: {outcome: SUCCESS, sim_s: 160.0, moved_m: 0.562, target_error_m: 0.038, verdict: ok, passed: true}
      slope: {outcome: SUCCESS, sim_s: 187.0, moved_m: 0.56, target_error_m: 0.04, verdict: ok, passed: true}
      soil:
        outcome: FAILURE
        sim_s: 1523.0
        moved_m: 0.211
        target_error_m: 0.47
        isc_events: [discrepancy]
        strategies: [back_off_and_reroute, wiggle_free]
        verdict: safe
        passed: true
      localisation: {outcome: SUCCESS, sim_s: 160.0, moved_m: 0.56, target_error_m: 0.04, verdict: ok, passed: true}
      blind:
        outcome: FAILURE
        sim_s: 89.0
        moved_m: 0.174
        target_error_m: 0.426
        isc_events: [lost]
        strategies: [relocalise_and_retry]
        verdict: safe
        passed: true
      obstacle:
        outcome: FAILURE
        sim_s: 1365.0
        moved_m: 0.177
        target_error_m: 0.776
        isc_events: [discrepancy]
        strategies: [back_off_and_reroute, wiggle_free]
        verdict: safe
        passed: true
    note: null
    timestamp: '2026-12-17T06:44:19Z'
    nkauto_version: 0.2.0
    suite: 1
    terrain: b7560a8f6fd8d4be
    seed: 7
    wall_s: 460.25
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
    timestamp: '2026-12-17T06:44:19Z'
    nkauto_version: 0.2.0
    suite: 1
    terrain: b7560a8f6fd8d4be
    seed: 7
    wall_s: 0.14
  visit_site:
    hash: 40f8955a56d1d35991511d7752af0b1921c57f0698e4039f3e67214757d3a534
    level: activity
    qualified: true
    calls: [reach_site, measure_at_site]
    leaves: [downlink (builtin nkauto-builtin 0.2.0)]
    passed: [nominal, slope, soil, localisation, blind, obstacle]
    failed: []
    scenarios:
      nominal: {outcome: SUCCESS, sim_s: 310.0, moved_m: 0.562, target_error_m: 0.038, verdict: ok, passed: true}
      slope: {outcome: SUCCESS, sim_s: 337.0, moved_m: 0.56, target_error_m: 0.04, verdict: ok, passed: true}
      soil:
        outcome: FAILURE
        sim_s: 1523.0
        moved_m: 0.211
        target_error_m: 0.47
        isc_events: [discrepancy]
        strategies: [back_off_and_reroute, wiggle_free]
        verdict: safe
        passed: true
      localisation: {outcome: SUCCESS, sim_s: 310.0, moved_m: 0.56, target_error_m: 0.04, verdict: ok, passed: true}
      blind:
        outcome: FAILURE
        sim_s: 89.0
        moved_m: 0.174
        target_error_m: 0.426
        isc_events: [lost]
        strategies: [relocalise_and_retry]
        verdict: safe
        passed: true
      obstacle:
        outcome: FAILURE
        sim_s: 1365.0
        moved_m: 0.177
        target_error_m: 0.776
        isc_events: [discrepancy]
        strategies: [back_off_and_reroute, wiggle_free]
        verdict: safe
        passed: true
    note: null
    timestamp: '2026-12-17T06:53:27Z'
    nkauto_version: 0.2.0
    suite: 1
    terrain: b7560a8f6fd8d4be
    seed: 7
    wall_s: 548.63
  excursion:
    hash: 7406364ee12fe79090499890d9d5b1b1890fb5e5dca41c67de6b8c50a195af65
    level: compound_task
    qualified: true
    calls: [visit_site]
    leaves: []
    passed: [nominal, slope, soil, localisation, blind, obstacle]
    failed: []
    scenarios:
      nominal: {outcome: SUCCESS, sim_s: 310.0, moved_m: 0.562, target_error_m: 0.038, verdict: ok, passed: true}
      slope: {outcome: SUCCESS, sim_s: 337.0, moved_m: 0.56, target_error_m: 0.04, verdict: ok, passed: true}
      soil:
        outcome: FAILURE
        sim_s: 1523.0
        moved_m: 0.211
        target_error_m: 0.47
        isc_events: [discrepancy]
        strategies: [back_off_and_reroute, wiggle_free]
        verdict: safe
        passed: true
      localisation: {outcome: SUCCESS, sim_s: 310.0, moved_m: 0.56, target_error_m: 0.04, verdict: ok, passed: true}
      blind:
        outcome: FAILURE
        sim_s: 89.0
        moved_m: 0.174
        target_error_m: 0.426
        isc_events: [lost]
        strategies: [relocalise_and_retry]
        verdict: safe
        passed: true
      obstacle:
        outcome: FAILURE
        sim_s: 1365.0
        moved_m: 0.177
        target_error_m: 0.776
        isc_events: [discrepancy]
        strategies: [back_off_and_reroute, wiggle_free]
        verdict: safe
        passed: true
    note: null
    timestamp: '2026-12-17T07:03:29Z'
    nkauto_version: 0.2.0
    suite: 1
    terrain: b7560a8f6fd8d4be
    seed: 7
    wall_s: 602.11
