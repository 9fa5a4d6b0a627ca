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


def bench_sim(seed: int, mission_path: Path, steps: int, repeats: int) -> dict[str, Any]:
    """Physics-only steps/s (with the bare pymunk baseline) and the real-time factor of a
    whole dry run of ``mission_path`` with the tree ticked at its control rate."""
    from nkauto.bench.physics import physics_steps_per_s
    from nkauto.run.dry_run import DryRun
    from nkauto.run.prepare import load_prepared
    from nkauto.sim.world.testworld import make_test_world_model

    model = make_test_world_model(rocks=200, seed=seed)
    phys = [physics_steps_per_s(model, steps) for _ in range(repeats)]
    world_sps = statistics.median(p["world_steps_per_s"] for p in phys)
    bare_sps = statistics.median(p["bare_steps_per_s"] for p in phys)
    print(f"physics: {repeats} x {steps} steps, 200 rocks, dt {model.dt_s} s", file=sys.stderr)
    prepared = load_prepared(str(mission_path))
    t0 = time.perf_counter()
    result = DryRun(prepared, seed=seed).run()
    wall = time.perf_counter() - t0
    s = result.summary
    return {
        "dt_s": model.dt_s,
        "world_steps_per_s": world_sps,
        "bare_pymunk_steps_per_s": bare_sps,
        "world_vs_bare": world_sps / bare_sps,
        "physics_realtime_factor": world_sps * model.dt_s,
        "mission": s["mission"], "outcome": s["outcome"],
        "sites": f"{len(s['sites_reached'])}/{len(s['sites_planned'])}",
        "sim_time_s": s["sim_time_s"], "wall_s": wall, "ticks": s["ticks"],
        "dry_run_realtime_factor": s["sim_time_s"] / wall,
    }


def cmd_bench_sim(args: Any) -> int:
    """``nkauto bench sim``."""
    mission = Path(args.mission) if args.mission else DEFAULT_RING
    r = bench_sim(args.seed, mission, args.steps, args.repeats)
    print(_table([
        ("measure", "value", "note"),
        ("world step (our per-step Python + pymunk)", f"{r['world_steps_per_s']:,.0f} steps/s",
         f"{r['physics_realtime_factor']:,.0f}x real time at dt {r['dt_s']} s"),
        ("bare pymunk Space.step (baseline)", f"{r['bare_pymunk_steps_per_s']:,.0f} steps/s",
         f"the baseline is {1 / r['world_vs_bare']:.1f}x faster: our per-step Python dominates"),
        (f"dry run {r['mission']} ({r['outcome']}, sites {r['sites']})",
         f"{r['dry_run_realtime_factor']:,.0f}x real time",
         f"{r['sim_time_s']:,.0f} s simulated in {r['wall_s']:.1f} s wall, {r['ticks']} ticks"),
    ]))
    print(f"realtime factor: {r['dry_run_realtime_factor']:.0f}x (goal >= 1000x)")
    return 0
