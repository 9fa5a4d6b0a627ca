"""``nkauto sol-ops MISSION [--seed S] [--report DIR] [--quiet]``: one sol of operations."""
from __future__ import annotations

import sys
from pathlib import Path

from nkauto.contract.roles import Commands


def cmd_sol_ops(args) -> int:
    from nkauto.ops.scenario import SolOps, summary_lines
    from nkauto.run.outputs import ReportDir
    from nkauto.run.prepare import load_prepared

    prepared = load_prepared(args.mission)
    host, mission = prepared.host, prepared.mission
    progress = None if args.quiet else (lambda msg: print(msg, file=sys.stderr, flush=True))
    sol = SolOps(mission, host, seed=args.seed, progress=progress)
    out = ReportDir(args.report) if args.report else None
    try:
        result = sol.run(out)
        if out is not None:
            _replace_subdirs(out)
            out.commit()
    except BaseException:
        if out is not None:
            out.abort()
        raise
    for line in summary_lines(result.summary):
        print(line)
    if args.report:
        print(f"report: {Path(args.report) / 'summary.json'}, {Path(args.report) / 'timeline.png'}")
    return 0 if result.ok else 1


def _replace_subdirs(out) -> None:
    """ReportDir.commit moves items into place one by one, and a folder cannot replace a non-empty
    one: remove the previous report's ground/ and run/ first (the new ones are complete by now)."""
    import shutil

    for item in out.tmp.iterdir():
        old = out.target / item.name
        if item.is_dir() and old.is_dir():
            shutil.rmtree(old)


def add_commands(commands: Commands) -> None:
    """Add ``nkauto sol-ops``."""
    p = commands.add("sol-ops", "one sol end to end over the space link: panorama down, ground "
                                "planning and qualification, uplink, autonomous execution, telemetry", cmd_sol_ops)
    p.add_argument("mission", help="a mission with an operations: section (e.g. missions/sol_ops.yaml)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: the mission's)")
    p.add_argument("--report", metavar="DIR", help="write summary.json, timeline.png, ground/ and run/ here")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines on stderr")
