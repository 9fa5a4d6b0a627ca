# The standard routine library: one readable file per default tree, lowest level first.
# A routine may use leaves of its own level or below and routines of lower levels only;
# `nkauto validate` enforces it. Include it from any mission with `include: [nkauto:standard]`.
nkauto: 1
routines:
  # ---------------------------------------------------------------- actuation
  - name: lower_instrument
    level: actuation
    doc: Lower the payload-cab levers to put the instrument on the ground and let it settle.
    tree:
      sequence:
        - set_cab_levers: {angle_deg: -30}
        - wait: {seconds: 20}

  - name: raise_instrument
    level: actuation
    doc: Lift the instrument back into the driving position.
    tree:
      sequence:
        - set_cab_levers: {angle_deg: 0}
        - wait: {seconds: 10}

  # ---------------------------------------------------------------- action
  - name: take_fix
    level: action
    doc: Localise the rover and keep the Imaging Head pointed at it.
    tree:
      sequence:
        - localise
        - point_ptu_at_rover

  # ---------------------------------------------------------------- piloting
  - name: follow_segment
    level: piloting
    doc: Reorient towards the segment's end first, then translate under trajectory control (seed 6.4).
    tree:
      sequence:
        - face_segment_end
        - track_segment: {stall_s: 60}

  # ---------------------------------------------------------------- task
  - name: reach_site
    level: task
    doc: Plan a path segment list to the site and drive it; the ISC pool handles what goes wrong.
    params: {site: site}
    tree:
      with_recovery:
        attempts: 5
        child:
          sequence:
            - take_fix
            - plan_path: {site: $site}
            - for_each_segment: follow_segment
            - check_at_site: {site: $site}

  - name: measure_at_site
    level: task
    doc: One instrument operation on the ground under the payload cab.
    params: {seconds: time}
    tree:
      sequence:
        - lower_instrument
        - measure: {instrument: apxs, seconds: $seconds}
        - raise_instrument

  # ---------------------------------------------------------------- activity
  - name: visit_site
    level: activity
    doc: One site visit - approach, place the instrument, measure, downlink.
    params: {site: site}
    tree:
      sequence:
        - reach_site: {site: $site}
        - measure_at_site: {seconds: 120}
        - downlink: {product: measurements}

  # ---------------------------------------------------------------- compound task
  - name: excursion
    level: compound_task
    doc: Visit several sites in the given order.
    params: {sites: sites}
    tree:
      for_each:
        items: $sites
        as: site
        child: {visit_site: {site: $site}}

# The ISC strategy pool (docs/isc.md). A strategy fits when its guard holds: the latest ISC event
# is one of `events`, an active fault hypothesis has its `category` (and one of its `hypotheses`)
# with at least `min_severity`, and it has run fewer than `max_attempts` times in this recovery.
# The pool tries fitted strategies cheapest first (`cost`, weighed against the remaining error);
# after one succeeds the failed task starts again, re-planning from where the rover is.
isc:
  strategies:
    # -- systematic device errors
    - name: compensate_tracks
      doc: adaptation - track-speed compensation of an asymmetry (least-squares track factors)
      events: [discrepancy, off_track, no_progress, failed, timeout, not_at_site]
      category: systematic
      hypotheses: [track_asymmetry]
      min_severity: 0.3
      max_attempts: 1
      cost: 2
      tree:
        sequence:
          - stop_rover
          - adapt_parameters: {compensate_tracks: true}
    - name: ask_operator
      doc: operator in the loop - a risky ambiguity (the fixes jumped like a PTU offset)
      events: [discrepancy, off_track, not_at_site]
      category: systematic
      hypotheses: [ptu_offset]
      max_attempts: 1
      cost: 200
      tree:
        sequence:
          - stop_rover
          - ask_operator: {question: "fixes jumped about the Imaging Head: PTU offset?"}
          - relocalise: {fixes: 5}
    # -- unmodelled properties
    - name: supervise_tendency
      doc: on-line supervision of the motion tendency - steer against the predicted drift (slip)
      events: [off_track, failed]
      category: unmodelled
      hypotheses: [slip]
      min_severity: 0.2
      max_attempts: 2
      cost: 1
      tree:
        sequence:
          - stop_rover
          - supervise_tendency: {horizon_s: 60}
    # -- unpredictable events
    - name: wiggle_free
      doc: overcome a local obstacle - the cab on a rock that backing off cannot free - wiggle it off, go round
      events: [discrepancy, no_progress, timeout]
      category: unpredictable
      hypotheses: [cab_on_rock]
      max_attempts: 2
      cost: 40
      tree:
        sequence:
          - stop_rover
          - avoid_here: {radius_m: 0.25, ahead_m: 0.1}
          - set_cab_levers: {angle_deg: 30}      # lift the cab off the rock ...
          - wiggle: {angle_deg: 20, cycles: 2}
          - back_off: {distance_m: 0.1}
          - set_cab_levers: {angle_deg: 0}       # ... and lower it once clear
    - name: back_off_and_reroute
      doc: overcome a local obstacle - soft soil - back out of the hole and go round it
      events: [discrepancy, no_progress, timeout]
      category: unpredictable
      hypotheses: [sinkage]
      max_attempts: 3
      cost: 35
      tree:
        sequence:
          - stop_rover
          - avoid_here: {radius_m: 0.8, ahead_m: 0.4}
          - back_off: {distance_m: 0.6, time_factor: 10}
    - name: back_off_the_slope
      doc: a tip-over risk (roll or pitch near the limit, seed 6.4) - stop before the limit, back down, go round
      events: [discrepancy]
      category: unpredictable
      hypotheses: [tip_risk]
      max_attempts: 3
      cost: 5
      tree:
        sequence:
          - stop_rover
          - avoid_here: {radius_m: 0.7, ahead_m: 0.5}
          - back_off: {distance_m: 0.4}
    # -- the measurement chain
    - name: precise_relocalise
      doc: off-line localisation with maximum precision - stand still, many images, robust mean
      events: [off_track, not_at_site, failed]
      category: measurement
      hypotheses: [fix_outliers]
      max_attempts: 2
      cost: 20
      tree:
        sequence:
          - stop_rover
          - relocalise: {fixes: 15, robust: true, gate: true}
    - name: reconfigure_for_visibility
      doc: reconfigure the rover kinematics to make the markers visible - cab levers, LEDs, PTU
      events: [lost, not_at_site, failed]
      category: measurement
      hypotheses: [marker_loss]
      max_attempts: 2
      cost: 30
      tree:
        sequence:
          - stop_rover
          - reconfigure_view: {cab_levers_deg: 20}
          - relocalise: {fixes: 5}
    - name: tolerate_dropouts
      doc: adaptation - wait (stopped) through intermittent fixes instead of failing, drive slower
      events: [lost, not_at_site, failed]
      category: measurement
      hypotheses: [illumination]
      max_attempts: 1
      cost: 3
      tree:
        sequence:
          - stop_rover
          - adapt_parameters: {max_missed_fixes: 120, speed_scale: 0.8}
    - name: restart_localiser
      doc: make safe and restart the localisation chain after its plugin failed
      events: [failed, lost]
      category: measurement
      hypotheses: [plugin_fault]
      max_attempts: 2
      cost: 50
      tree:
        sequence:
          - stop_rover
          - restart_localiser: {max_wait_s: 900}
    # -- the generic fallbacks
    - name: relocalise_and_retry
      doc: stand still, average a few fixes, try again (a short localisation dropout)
      events: [off_track, not_at_site, lost, failed, timeout]
      max_attempts: 2
      cost: 60
      tree:
        sequence:
          - stop_rover
          - relocalise: {fixes: 5}
    - name: back_into_view
      doc: out of the Imaging Head's sight (a rock or a ridge between them, the fixes stopped) - keep away from here, reverse until seen again, go round
      events: [lost]
      max_attempts: 2
      cost: 65
      tree:
        sequence:
          - stop_rover
          - avoid_here: {radius_m: 0.35, ahead_m: 0.2}
          - back_into_view: {distance_m: 0.8, min_distance_m: 0.4}
          - relocalise: {fixes: 5}
    - name: back_off_and_retry
      doc: back off a little and try again (stuck, no hypothesis yet)
      events: [no_progress]
      max_attempts: 2
      cost: 80
      tree:
        sequence:
          - stop_rover
          - back_off: {distance_m: 0.15}
