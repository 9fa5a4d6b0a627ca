"""``nkauto qualify MISSION [--terrain FILE] [--force] [--seed N]`` (registered by nkauto.cli)."""
from __future__ import annotations

import sys
import time

from nkauto.contract.roles import Commands


def cmd_qualify(args) -> int:
    from nkauto.errors import UserError
    from nkauto.qualify.records import save_records
    from nkauto.qualify.run import qualify_mission, report_table
    from nkauto.run.prepare import load_prepared

    if args.jobs < 1:
        raise UserError(f"--jobs must be at least 1, got {args.jobs}")
    prepared = load_prepared(args.mission)
    host, mission = prepared.host, prepared.mission
    progress = None if args.quiet else (lambda msg: print(msg, file=sys.stderr, flush=True))
    t0 = time.perf_counter()
    rows, doc = qualify_mission(mission, host, terrain_path=args.terrain, seed=args.seed, force=args.force,
                                jobs=args.jobs, progress=progress)
    wall = time.perf_counter() - t0
    out = save_records(mission.path, doc)   # beside the real file, where validate reads them (not a symlink's)
    print(f"{args.mission}: qualification of {len(rows)} routines, bottom up "
          f"(seed {mission.seed if args.seed is None else args.seed}, terrain {doc['terrain']['source']}, "
          f"slope {doc['worst_case']['slope_deg']} deg, loosest soil {doc['worst_case']['soil']['name']} "
          f"traction {doc['worst_case']['soil']['traction']:g}, far range {doc['worst_case']['far_range_m']} m)")
    print(report_table(rows))
    ok = sum(r.qualified for r in rows)
    print(f"{ok}/{len(rows)} routines qualified in {wall:.1f} s wall; records: {out}")
    planned = {step.routine for step in mission.plan}
    return 0 if all(r.qualified for r in rows if r.routine in planned) else 1


def add_commands(commands: Commands) -> None:
    """Add ``nkauto qualify``."""
    p = commands.add("qualify", "qualify a mission's routines bottom up in worst-case scenarios", cmd_qualify)
    p.add_argument("mission")
    p.add_argument("--terrain", metavar="FILE", help="test terrain: a DEM.yaml or a .npy heightmap (5 cm cells, "
                   "centred on the lander); default: a generated one")
    p.add_argument("--seed", type=int, help="random seed (default: the mission's)")
    p.add_argument("--force", action="store_true", help="re-run routines whose record still stands")
    p.add_argument("-j", "--jobs", type=int, default=1, help="run a routine's scenarios in this many processes")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
