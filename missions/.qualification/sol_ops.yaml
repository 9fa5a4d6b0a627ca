nkauto_qualification: 1
mission: sol_ops
mission_file: sol_ops.yaml
nkauto_version: 0.1.0
suite: 1
context: cd943ef6bb5c56b2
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
    hash: be0471348e43680fd08cddd56e0843e35424ddcb06c257682b047e7181136151
    level: actuation
    qualified: true
    calls: []
    leaves: [set_cab_levers (builtin nkauto-builtin 0.1.0), wait (builtin nkauto-builtin 0.1.0)]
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
    timestamp: '2026-12-14T01:54:31Z'
    nkauto_version: 0.1.0
    suite: 1
    terrain: 0223a95d1eedda85
    seed: 3
    wall_s: 0.03
  raise_instrument:
    hash: 2bace8d35782c584566f6617624948908ae6da4779d584538e46c97e2268cacb
    level: actuation
    qualified: true
    calls: []
    leaves: [set_cab_levers (builtin nkauto-builtin 0.1.0), wait (builtin nkauto-builtin 0.1.0)]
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
    timestamp: '2026-12-14T01:54:31Z'
    nkauto_version: 0.1.0
    suite: 1
    terrain: 0223a95d1eedda85
    seed: 3
    wall_s: 0.02
  take_fix:
    hash: d21beec0d174233b156f74148a9e2da5e72edc1b583c28aa32d6812600129a42
    level: action
    qualified: true
    calls: []
    leaves: [localise (builtin nkauto-builtin 0.1.0), point_ptu_at_rover (builtin nkauto-builtin 0.1.0)]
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
    timestamp: '2026-12-14T01:54:31Z'
    nkauto_version: 0.1.0
    suite: 1
    terrain: 0223a95d1eedda85
    seed: 3
    wall_s: 0.02
  follow_segment:
    hash: d81908560e6d25c8adf1d13fb65f228d5fe8568e8a6dd35c6fcf95de731eb3c0
    level: piloting
    qualified: true
    calls: []
    leaves: [face_segment_end (builtin nkauto-builtin 0.1.0), track_segment (builtin nkauto-builtin 0.1.0)]
    passed: [nominal, slope, soil, localisation, blind, obstacle]
    failed: []
    scenarios:
      nominal: {outcome: SUCCESS, sim_s: 162.0, moved_m: 0.562, target_error_m: 0.038, verdict: ok, passed: true}
      slope: {outcome: SUCCESS, sim_s: 199.0, moved_m: 0.561, target_error_m: 0.039, verdict: ok, passed: true}
      soil: {outcome: SUCCESS, sim_s: 162.0, moved_m: 0.562, target_error_m: 0.038, verdict: ok, passed: true}
      localisation: {outcome: SUCCESS, sim_s: 170.0, moved_m: 0.56, target_error_m: 0.04, verdict: ok, passed: true}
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
    timestamp: '2026-12-14T01:54:32Z'
    nkauto_version: 0.1.0
    suite: 1
    terrain: 0223a95d1eedda85
    seed: 3
    wall_s: 1.18
  reach_site:
    hash: 26e64ff36063f9212ee90bc79eb100bee02adc627f50a1f0007edf25664def4e
    level: task
    qualified: true
    calls: [take_fix, follow_segment]
    leaves: [plan_path (builtin nkauto-builtin 0.1.0), check_at_site (builtin nkauto-builtin 0.1.0)]
    passed: [nominal, slope, soil, localisation, blind, obstacle]
    failed: []
    scenarios:
      nominal: {outcome: SUCCESS, sim_s: 162.0, moved_m: 0.562, target_error_m: 0.038, verdict: ok, passed: true}
      slope: {outcome: SUCCESS, sim_s: 199.0, moved_m: 0.561, target_error_m: 0.039, verdict: ok, passed: true}
      soil: {outcome: SUCCESS, sim_s: 162.0, moved_m: 0.562, target_error_m: 0.038, verdict: ok, passed: true}
      localisation: {outcome: SUCCESS, sim_s: 170.0, moved_m: 0.56, target_error_m: 0.04, verdict: ok, passed: true}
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
        sim_s: 1364.0
        moved_m: 0.377
        target_error_m: 0.977
        isc_events: [discrepancy]
        strategies: [back_off_and_reroute, wiggle_free]
        verdict: safe
        passed: true
    note: null
    timestamp: '2026-12-14T01:54:34Z'
    nkauto_version: 0.1.0
    suite: 1
    terrain: 0223a95d1eedda85
    seed: 3
    wall_s: 2.13
  measure_at_site:
    hash: da621943f768cddd891d0c63cb31331c4634c5593df57a79596ad3f52c0352bb
    level: task
    qualified: true
    calls: [lower_instrument, raise_instrument]
    leaves: [measure (builtin nkauto-builtin 0.1.0)]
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
    timestamp: '2026-12-14T01:54:34Z'
    nkauto_version: 0.1.0
    suite: 1
    terrain: 0223a95d1eedda85
    seed: 3
    wall_s: 0.03
  visit_site:
    hash: 9c770c349d06b709de8e402df193d610c7507d5cfd48a53f4ac2f95c328abddf
    level: activity
    qualified: true
    calls: [reach_site, measure_at_site]
    leaves: [downlink (builtin nkauto-builtin 0.1.0)]
    passed: [nominal, slope, soil, localisation, blind, obstacle]
    failed: []
    scenarios:
      nominal: {outcome: SUCCESS, sim_s: 312.0, moved_m: 0.562, target_error_m: 0.038, verdict: ok, passed: true}
      slope: {outcome: SUCCESS, sim_s: 349.0, moved_m: 0.561, target_error_m: 0.039, verdict: ok, passed: true}
      soil: {outcome: SUCCESS, sim_s: 312.0, moved_m: 0.562, target_error_m: 0.038, verdict: ok, passed: true}
      localisation: {outcome: SUCCESS, sim_s: 320.0, moved_m: 0.56, target_error_m: 0.04, verdict: ok, passed: true}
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
        sim_s: 1364.0
        moved_m: 0.377
        target_error_m: 0.977
        isc_events: [discrepancy]
        strategies: [back_off_and_reroute, wiggle_free]
        verdict: safe
        passed: true
    note: null
    timestamp: '2026-12-14T01:54:37Z'
    nkauto_version: 0.1.0
    suite: 1
    terrain: 0223a95d1eedda85
    seed: 3
    wall_s: 2.28
  excursion:
    hash: 871c52eaa9636fbf1f2189a571482280bee7b42b2a63d4f740a1ba2741baa04b
    level: compound_task
    qualified: true
    calls: [visit_site]
    leaves: []
    passed: [nominal, slope, soil, localisation, blind, obstacle]
    failed: []
    scenarios:
      nominal: {outcome: SUCCESS, sim_s: 312.0, moved_m: 0.562, target_error_m: 0.038, verdict: ok, passed: true}
      slope: {outcome: SUCCESS, sim_s: 349.0, moved_m: 0.561, target_error_m: 0.039, verdict: ok, passed: true}
      soil: {outcome: SUCCESS, sim_s: 312.0, moved_m: 0.562, target_error_m: 0.038, verdict: ok, passed: true}
      localisation: {outcome: SUCCESS, sim_s: 320.0, moved_m: 0.56, target_error_m: 0.04, verdict: ok, passed: true}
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
        sim_s: 1364.0
        moved_m: 0.377
        target_error_m: 0.977
        isc_events: [discrepancy]
        strategies: [back_off_and_reroute, wiggle_free]
        verdict: safe
        passed: true
    note: null
    timestamp: '2026-12-14T01:54:39Z'
    nkauto_version: 0.1.0
    suite: 1
    terrain: 0223a95d1eedda85
    seed: 3
    wall_s: 2.17
