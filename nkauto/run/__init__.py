"""Running a mission: checking it against the plugins (:mod:`.prepare`), the dry run on one
simulated clock (:mod:`.dry_run`), the fault schedule, the safety monitor, and the report
directory a run writes (:mod:`.outputs`)."""
