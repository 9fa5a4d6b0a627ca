nkauto: 1
include: [cycle_b.yaml]
