"""``nkauto bench sim``: the world step against bare pymunk, and a whole dry run's real-time factor.

This machine is shared and noisy: every figure is a median over repeats and is reported
with a baseline measured in the same run.
"""
from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path
from typing import Any

DEFAULT_RING = Path(__file__).resolve().parents[2] / "missions" / "ring_survey.yaml"


def _table(rows: list[tuple[str, ...]]) -> str:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _dry_run(mission_path: Path, seed: int, on_double: bool) -> dict[str, Any]:
    """One dry run of ``mission_path`` (as written, or on the ``truth_noise`` test double)."""
    from nkauto.bench.arrivals import load_mission
    from nkauto.run.dry_run import DryRun

    prepared = load_mission(str(mission_path), on_double)
    t0 = time.perf_counter()
    s = DryRun(prepared, seed=seed).run().summary
    wall = time.perf_counter() - t0
    return {"mission": s["mission"], "outcome": s["outcome"], "localiser": s["plugins"].get("localiser"),
            "sites": f"{len(s['sites_reached'])}/{len(s['sites_planned'])}", "sim_time_s": s["sim_time_s"],
            "wall_s": wall, "ticks": s["ticks"], "realtime_factor": s["sim_time_s"] / wall,
            "goal": DOUBLE_GOAL if on_double else REAL_GOAL, "test_double": on_double}


#: the real-time factors asked of the ring dry run: on image-based localisation, on the test double
REAL_GOAL, DOUBLE_GOAL = 300.0, 3000.0


def bench_sim(seed: int, mission_path: Path, steps: int, repeats: int) -> dict[str, Any]:
    """Physics-only steps/s (with the bare pymunk baseline) and the real-time factor of a
    whole dry run of ``mission_path`` with the tree ticked at its control rate, as written and
    on the ``truth_noise`` test double."""
    from nkauto.bench.physics import physics_steps_per_s
    from nkauto.sim.world import traction
    from nkauto.sim.world.testworld import make_test_world_model

    model = make_test_world_model(rocks=200, seed=seed)
    phys = [physics_steps_per_s(model, steps) for _ in range(repeats)]
    world_sps = statistics.median(p["world_steps_per_s"] for p in phys)
    bare_sps = statistics.median(p["bare_steps_per_s"] for p in phys)
    compiled = all(p["compiled"] for p in phys)
    print(f"physics: {repeats} x {steps} steps, 200 rocks, dt {model.dt_s} s, velocity update "
          f"{'compiled (numba)' if compiled else 'interpreted: ' + (traction.why_not_compiled() or 'numba off')}",
          file=sys.stderr)
    runs = [_dry_run(mission_path, seed, on_double) for on_double in (False, True)]
    return {
        "dt_s": model.dt_s,
        "world_steps_per_s": world_sps,
        "bare_pymunk_steps_per_s": bare_sps,
        "world_vs_bare": world_sps / bare_sps,
        "physics_realtime_factor": world_sps * model.dt_s,
        "compiled": compiled,
        "dry_runs": runs,
    }


def cmd_bench_sim(args: Any) -> int:
    """``nkauto bench sim``."""
    mission = Path(args.mission) if args.mission else DEFAULT_RING
    r = bench_sim(args.seed, mission, args.steps, args.repeats)
    rows: list[tuple[str, ...]] = [
        ("measure", "value", "note"),
        ("world step (velocity update + pymunk)", f"{r['world_steps_per_s']:,.0f} steps/s",
         f"{r['physics_realtime_factor']:,.0f}x real time at dt {r['dt_s']} s; update "
         f"{'compiled' if r['compiled'] else 'interpreted'}"),
        ("bare pymunk Space.step (baseline)", f"{r['bare_pymunk_steps_per_s']:,.0f} steps/s",
         f"the world step takes {1 / r['world_vs_bare']:.1f}x the baseline's time (goal <= 3x)"),
    ]
    for d in r["dry_runs"]:
        how = "on the truth_noise TEST DOUBLE" if d["test_double"] else f"on {d['localiser']}"
        rows.append((f"dry run {d['mission']} {how} ({d['outcome']}, sites {d['sites']})",
                     f"{d['realtime_factor']:,.0f}x real time",
                     f"ring goal >= {d['goal']:,.0f}x; {d['sim_time_s']:,.0f} s simulated in {d['wall_s']:.1f} s wall, "
                     f"{d['ticks']} ticks"))
    print(_table(rows))
    return 0
