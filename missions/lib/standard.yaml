# The standard routine library: one readable file per default tree, lowest level first.
# A routine may use leaves of its own level or below and routines of lower levels only;
# `nkauto validate` enforces it. Include it from a mission with `include: [lib/standard.yaml]`.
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
        attempts: 3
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

# The minimal ISC strategy pool: the first strategy whose guard fits the latest event runs;
# after it succeeds, the failed task starts again (re-planning from where the rover is).
isc:
  strategies:
    - name: relocalise_and_retry
      events: [off_track, not_at_site, lost, failed, timeout]
      max_attempts: 2
      tree:
        sequence:
          - stop_rover
          - relocalise: {fixes: 5}
    - name: back_off_and_retry
      events: [no_progress]
      max_attempts: 2
      tree:
        sequence:
          - stop_rover
          - back_off: {distance_m: 0.15}
