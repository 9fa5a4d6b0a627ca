nkauto: 1
routines:
  - name: reach_site
    level: task
    doc: drive to a site and face it
    params: {site: site, heading_deg: angle}
    tree:
      sequence:
        - drive_to: {target: $site}
        - turn_to: {heading_deg: $heading_deg}
isc:
  strategies:
    - {name: relocalise, events: [off_track, lost], max_attempts: 2, tree: {relocalise: {}}}
