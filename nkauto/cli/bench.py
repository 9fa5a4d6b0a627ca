"""``nkauto bench sim``, ``report``, ``arrivals`` and ``fuzz``: the core's own benchmark commands (the others
are added by their command groups and by plugins)."""
from __future__ import annotations

from typing import Any

from nkauto.contract.roles import Commands


def add_commands(commands: Commands) -> None:
    from nkauto.bench.sim import cmd_bench_sim

    b = commands.add_bench("sim", "physics steps/s and the real-time factor of a ring_survey dry run", cmd_bench_sim)
    b.add_argument("--seed", type=int, default=0,
                   help="the test world's rocks and the dry runs' seed (default 0)")
    b.add_argument("--mission", default=None, help="mission for the dry-run part (default: ring_survey; the "
                   "goals printed are the ring's)")
    b.add_argument("--steps", type=int, default=20000, help="physics steps per measurement (default 20000)")
    b.add_argument("--repeats", type=int, default=3, help="measurements, the median reported (default 3)")

    from nkauto.bench.report import cmd_bench_report

    b = commands.add_bench("report", "telemetry rows/s against bare sqlite3, and the trajectory plot's time",
                           cmd_bench_report)
    b.add_argument("--rows", type=int, default=20_000)
    b.add_argument("--repeats", type=int, default=3)

    from nkauto.bench.arrivals import add_arguments, cmd_bench_arrivals

    add_arguments(commands.add_bench("arrivals", "true final error of every site arrival on the shipped missions",
                                     cmd_bench_arrivals))

    from nkauto.bench import fuzz

    def cmd_bench_fuzz(args: Any) -> int:
        from nkauto.cli import main

        return fuzz.cmd_bench_fuzz(args, main)

    fuzz.add_arguments(commands.add_bench(
        "fuzz", "mutated missions and side files through the real commands: exit 0 or 2, never a traceback or "
        "a hang", cmd_bench_fuzz))
