# broken on purpose: for_each over a number
nkauto: 1
name: semantic_base
world:
  terrain:
    generate: {size_m: [10, 10], resolution_m: 0.1}
  lander: {position_m: [0, 0], radius_m: 0.5, tether_anchor_m: [0.5, 0]}
  imaging_head: {height_m: 1.5}
  rover: {start: {position_m: [0.9, 0], heading_deg: 0}}
  tether: {budget_m: 30}
control: {time_limit_s: 3000}
plugins: {rover: pymunk_world, localiser: truth_noise, planner: straight_line}
sites:
  A: {position_m: [2.0, 0.5]}
  B: {position_m: [2.5, -0.5]}
routines:
  - name: follow_segment
    level: piloting
    tree:
      sequence:
        - face_segment_end
        - track_segment: {stall_s: 60}
  - name: reach_site
    level: task
    params: {site: site}
    tree:
      with_recovery:
        attempts: 2
        child:
          sequence:
            - localise
            - plan_path: {site: $site}
            - for_each_segment: follow_segment
            - check_at_site: {site: $site}
  - name: visit_site
    level: activity
    params: {site: site}
    tree:
      sequence:
        - reach_site: {site: $site}
        - rotate_to: {heading_deg: 90}
        - wait: {seconds: 5}
  - name: excursion
    level: compound_task
    params: {sites: sites}
    tree:
      for_each: {items: -1, as: site, child: {visit_site: {site: $site}}}
isc:
  strategies:
    - name: relocalise_and_retry
      events: [off_track, lost, failed]
      max_attempts: 2
      tree: {sequence: [stop_rover, {relocalise: {fixes: 3}}]}
plan:
  - excursion: {sites: [A, B]}
