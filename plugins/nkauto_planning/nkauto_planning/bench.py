"""``nkauto bench planner``: hierarchical A* against the flat search and skimage's MCP_Geometric.

Per seed: a 40 m x 40 m scene at 2 cm (2001 x 2001 cells: hills, loose sand, a few hundred
rocks), a ~40 m query between green cells near opposite corners; times (median of
``--repeats``) of the hierarchical plan, the flat full-resolution search with the same operators,
evaluator and heuristic construction (unweighted: the lattice optimum), and MCP_Geometric on the
same per-metre cost grid; the
hierarchical PSL validated segment by segment in the pymunk world. Then the 20-site ring plan
(ordering under a tether budget, every leg planned and validated) as a table and a plot.
Figures are printed as tables; medians over the seeds; ratios against baselines of the same run.
"""
from __future__ import annotations

import math
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from nkauto.api import dem_from_world
from nkauto.api.sim import make_scene
from nkauto_planning.ordering import Site, order_sites
from nkauto_planning.planner import GroundPlanner, PlannerOptions
from nkauto_planning.tcm import RED, UNSEEN, TCMConfig, nearest_green

QUERY = ((-17.0, -9.0), (17.0, 9.0))


def _median(xs):
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    return statistics.median(xs) if xs else float("nan")


def _mcp(cost: np.ndarray, start, goal) -> tuple[float, float]:
    try:
        from skimage.graph import MCP_Geometric
    except ImportError:
        return float("nan"), float("nan")
    t0 = time.perf_counter()
    m = MCP_Geometric(cost, fully_connected=True)
    costs, _ = m.find_costs([start], [goal])
    m.traceback(goal)
    return (time.perf_counter() - t0) * 1e3, float(costs[goal])


def _query(planner: GroundPlanner) -> tuple[tuple[float, float], tuple[float, float]] | None:
    (sx, sy), (gx, gy) = QUERY
    for flip in (1.0, -1.0):
        s = nearest_green(planner.tcm, sx, flip * sy, 4.0)
        g = nearest_green(planner.tcm, gx, flip * gy, 4.0)
        if s and g:
            return s, g
    return None


def segments_through_forbidden(planner: GroundPlanner, waypoints) -> int:
    """Segments whose centreline (sampled at half a cell) touches a red or unseen cell."""
    bad = 0
    for a, b in zip(waypoints[:-1], waypoints[1:]):
        ja, ia = planner.cell(a[0], a[1])
        n = max(2, int(math.ceil(2 * math.hypot(b[0] - a[0], b[1] - a[1]) / planner.res)) + 1)
        t = np.linspace(0, 1, n)
        x = a[0] + t * (b[0] - a[0])
        y = a[1] + t * (b[1] - a[1])
        j = np.rint((y - planner.dem.origin[1]) / planner.res).astype(int)
        i = np.rint((x - planner.dem.origin[0]) / planner.res).astype(int)
        z = planner.tcm.rog[np.clip(j, 0, planner.dem.shape[0] - 1), np.clip(i, 0, planner.dem.shape[1] - 1)]
        if ((z == RED) | (z == UNSEEN)).any():
            bad += 1
    return bad


def ring_sites(planner: GroundPlanner, seed: int, n: int = 20, r: tuple[float, float] = (6.0, 13.0)) -> list[Site]:
    rng = np.random.default_rng(seed + 1000)
    sites = []
    for k in range(n):
        a = 2 * math.pi * (k + 0.5) / n + rng.uniform(-0.08, 0.08)
        rad = rng.uniform(*r)
        p = nearest_green(planner.tcm, rad * math.cos(a), rad * math.sin(a), 2.0)
        if p is None:
            continue
        sites.append(Site(f"S{k + 1:02d}", p[0], p[1], priority=1 + k % 3))
    return sites


def run_ring(planner: GroundPlanner, seed: int, budget_m: float, out_dir: Path, verbose: bool = True) -> dict[str, Any]:
    from nkauto_planning.plot import plot_ring

    sites = ring_sites(planner, seed)
    start = nearest_green(planner.tcm, 0.9, 0.0, 1.0) or (0.9, 0.0)
    pors = [(8.0, 0.0), (0.0, 8.0), (-8.0, 0.0), (0.0, -8.0)]
    plans: dict[tuple, Any] = {}
    heading = {"h": 0.0}

    def leg(a, b) -> float:
        key = (round(a[0], 4), round(a[1], 4), round(b[0], 4), round(b[1], 4))
        if key not in plans:
            plans[key] = planner.plan((a[0], a[1], heading["h"]), (b[0], b[1]), validate=True,
                                      tether_used_m=0.0)
        r = plans[key]
        if r.ok and r.waypoints:
            heading["h"] = r.waypoints[-1][2]
        return r.tether_m if r.ok else math.inf

    t0 = time.perf_counter()
    order = order_sites(sites, start, (0.0, 0.0), budget_m, leg_tether=leg, pors=pors)
    wall = time.perf_counter() - t0
    for name, why in list(order.reasons.items()):
        if why == "no path to it":
            s = next(x for x in sites if x.name == name)
            fails = [r.status for k, r in plans.items() if k[2:] == (round(s.x, 4), round(s.y, 4)) and not r.ok]
            if fails:
                order.reasons[name] = f"no path to it: {fails[-1]}"

    legs_xy = []
    validated = total = 0
    pos = start
    by_name = {s.name: s for s in sites}
    for name in order.order:
        s = by_name[name]
        key = (round(pos[0], 4), round(pos[1], 4), round(s.x, 4), round(s.y, 4))
        r = plans.get(key)
        if r is not None and r.ok:
            legs_xy.append(np.array([w[:2] for w in r.waypoints]))
            validated += r.validated
            total += len(r.segments)
        pos = (s.x, s.y)
    png = plot_ring(planner.tcm, sites, order, legs_xy, out_dir / f"ring_seed{seed}.png")
    if verbose:
        print(f"\n20-site ring plan (seed {seed}): budget {budget_m:.0f} m, PORs counter-clockwise; "
              f"{validated}/{total} leg segments validated in simulation; {wall:.1f} s")
        print(order.table())
        print(f"plot: {png}")
    return {"order": order, "validated": validated, "segments": total, "png": str(png), "sites": sites}


def run(args: Any) -> int:
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    try:
        import skimage  # noqa: F401
        have_mcp = not args.no_mcp
    except ImportError:
        have_mcp = False
        if not args.no_mcp:
            print("skimage not installed: the MCP_Geometric anchor is skipped (pip install 'nkauto[bench]')")
    rows = []
    first_planner = None
    print(f"planner benchmark: {args.size_m:g} m x {args.size_m:g} m DEM at {args.resolution * 100:g} cm, "
          f"{args.rocks} rocks, seeds {args.seed}..{args.seed + args.seeds - 1}, median of {args.repeats} repeats")
    hdr = (f"{'seed':>4} {'cells':>9} {'TCM s':>6} {'len m':>6} {'hier ms':>8} {'s1/h/s2 ms':>14} {'exp':>6} "
           f"{'flat ms':>8} {'t ratio':>7} {'c ratio':>7} {'MCP ms':>7} {'segs':>4} {'red':>3} {'valid':>5}")
    print(hdr)
    for seed in range(args.seed, args.seed + args.seeds):
        keep = [QUERY[0], QUERY[1], (QUERY[0][0], -QUERY[0][1]), (QUERY[1][0], -QUERY[1][1])]
        world = make_scene(seed, args.size_m, args.resolution, args.rocks, keep_clear=keep)
        dem = dem_from_world(world, args.resolution)
        planner = GroundPlanner(dem, TCMConfig.from_rover(world.rover), PlannerOptions(), world)
        q = _query(planner)
        if q is None:
            print(f"{seed:>4} no green start/goal near the corners: skipped")
            continue
        (sx, sy), (gx, gy) = q
        start, goal = (sx, sy, 0.0), (gx, gy, None)
        planner.plan(start, goal, validate=False)  # warm-up (imports, caches); not timed
        hier = [planner.plan(start, goal, validate=False) for _ in range(args.repeats)]
        h = hier[-1]
        t_h = _median([r.plan_ms for r in hier])
        row: dict[str, Any] = {"seed": seed, "cells": dem.shape[0] * dem.shape[1], "tcm_s": planner.prepare_s,
                               "hier_ms": t_h, "hier_cost": h.cost, "status": h.status,
                               "straight_m": math.hypot(gx - sx, gy - sy), "len": h.length_m,
                               "s1": h.stage1_ms, "heur": h.heuristic_ms, "s2": h.stage2_ms, "exp": h.expansions}
        if not args.no_flat:
            # the flat optimum: the same lattice over the whole grid, unweighted heuristic
            flat = [planner.plan(start, goal, mode="flat", validate=False, h_scale=1.0)
                    for _ in range(max(1, args.repeats // 2))]
            row["flat_ms"] = _median([r.plan_ms for r in flat])
            row["flat_cost"] = flat[-1].cost
        if have_mcp:
            j0, i0 = planner.cell(sx, sy)
            j1, i1 = planner.cell(gx, gy)
            row["mcp_ms"], row["mcp_cost"] = _mcp(planner.tcm.cost, (j0, i0), (j1, i1))
        v = planner.plan(start, goal, validate=True)
        row["segs"] = len(v.segments)
        row["validated"] = v.validated
        row["validate_ms"] = v.validate_ms
        row["replans"] = v.replans
        row["red"] = segments_through_forbidden(planner, v.waypoints) if v.ok else -1
        row["v_status"] = v.status
        rows.append(row)
        if first_planner is None:
            first_planner = (planner, seed)
            if getattr(args, "save_dem", False):
                from nkauto.api import save_dem

                print(f"     DEM written to {save_dem(dem, out_dir / 'DEM.yaml')}; query --start={sx:g},{sy:g},0 "
                      f"--goal={gx:g},{gy:g}")
            from nkauto_planning.plot import plot_plan

            plot_plan(planner.tcm, v, out_dir / f"plan_seed{seed}.png", planner)
        fr = row.get("flat_ms", float("nan"))
        print(f"{seed:>4} {row['cells']:>9} {row['tcm_s']:>6.2f} {row['straight_m']:>6.1f} {t_h:>8.1f} "
              f"{h.stage1_ms:>4.0f}/{h.heuristic_ms:>3.0f}/{h.stage2_ms:>4.0f} {h.expansions:>6} {fr:>8.1f} "
              f"{fr / t_h:>7.2f} {h.cost / row.get('flat_cost', float('nan')):>7.3f} "
              f"{row.get('mcp_ms', float('nan')):>7.0f} {row['segs']:>4} {row['red']:>3} "
              f"{row['validated']:>2}/{row['segs']:<2}" + ("" if v.ok else f"  {v.status}"))
    if not rows:
        print("no seed gave a query")
        return 1
    med = {k: _median([r.get(k) for r in rows]) for k in ("hier_ms", "flat_ms", "mcp_ms", "tcm_s", "validate_ms")}
    ratios_t = [r["flat_ms"] / r["hier_ms"] for r in rows if "flat_ms" in r]
    ratios_c = [r["hier_cost"] / r["flat_cost"] for r in rows if "flat_cost" in r]
    print("\nsummary (medians over seeds)")
    print(f"  hierarchical planning time   {med['hier_ms']:8.1f} ms   (goal <= 250 ms; TCM build excluded: "
          f"{med['tcm_s']:.2f} s per DEM)")
    if ratios_t:
        print(f"  flat full-resolution search  {med['flat_ms']:8.1f} ms   "
              f"time ratio flat/hier {_median(ratios_t):.2f}x; "
              f"cost ratio hier/flat median {_median(ratios_c):.3f}, max {max(ratios_c):.3f} (goal <= 1.05)")
    if have_mcp:
        print(f"  skimage MCP_Geometric        {med['mcp_ms']:8.1f} ms   (same cost grid, 8-connected, C-backed)")
    print(f"  PSL segments through red/unseen cells: {sum(max(0, r['red']) for r in rows)}; "
          f"validated in simulation: {sum(r['validated'] for r in rows)}/{sum(r['segs'] for r in rows)} "
          f"(validation {med['validate_ms']:.0f} ms per plan, {sum(r['replans'] for r in rows)} re-plans)")
    if not args.no_ring and first_planner is not None:
        planner, seed = first_planner
        run_ring(planner, seed, budget_m=args.ring_budget, out_dir=out_dir)
    return 0
