nkauto: 1
routines:
  - name: reach_site
    level: task
    params: {site: site}
    tree: {drive_to: {target: $site}}
