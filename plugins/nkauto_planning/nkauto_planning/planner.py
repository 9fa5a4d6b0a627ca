"""The hierarchical ground path planner: TCM -> corridor (stage 1) -> refinement (stage 2) -> PSL.

:class:`GroundPlanner` holds one terrain (a DEM, its TCM and the precomputed lattice) and answers
queries with :meth:`GroundPlanner.plan`. Build it once per terrain (a mission object, a DEM file):
the TCM build is reported separately from the per-query planning time.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from nkauto.api import DEM, WorldModel, dem_from_world
from nkauto_planning import astar, psl
from nkauto_planning.refine import (
    Lattice,
    LatticeResult,
    Operator,
    default_operators,
    lattice_astar,
    line_cost,
)
from nkauto_planning.tcm import ROG_NAMES, UNSEEN, TCMConfig, build_tcm

if TYPE_CHECKING:  # the simulator is imported only when a plan is validated
    from nkauto.api.sim import SegmentCheck


@dataclass
class PlannerOptions:
    coarse_m: float = 0.25  # stage-1 cell size: somewhat larger than the rover
    corridor_margin: int = 3  # restrain grid = coarse path dilated by this many cells
    widen_tries: int = 2  # stage 2 failed in the corridor: widen it (x2) this many times
    flat_fallback: bool = True  # then search the whole grid
    step_m: float | None = None  # translation of the operators; default 5 cells, at least 10 cm
    operators: list[Operator] | None = None
    n_headings: int = 16
    turn_m_per_rad: float = 0.1
    h_scale: float = 1.03  # heuristic inflation (weighted A*: bounded suboptimality, far fewer expansions)
    heuristic: str = "mean"  # "mean": cost-to-go over block means (tight); "bound": over lower bounds (admissible)
    bin_cells: int | None = None  # states are told apart per bin of this many cells (default: heuristic cell)
    goal_tol_m: float | None = None  # a state this close to the goal finishes; default 0.75 step
    max_segment_m: float = 2.0
    segment_cost_tol: float = 0.1
    validate: bool = True
    max_replans: int = 3
    escape_start_m: float = 0.0  # plugin use: let the rover leave a red start within this radius
    max_expansions: int = 3_000_000


@dataclass
class PlanResult:
    status: str
    start: tuple[float, float, float]
    goal: tuple[float, float, float | None]
    waypoints: list[tuple[float, float, float]] = field(default_factory=list)  # heading in rad
    segments: list[dict] = field(default_factory=list)
    cost: float = math.inf
    length_m: float = 0.0
    tether_m: float = 0.0
    plan_ms: float = 0.0
    psl_ms: float = 0.0
    validate_ms: float = 0.0
    stage1_ms: float = 0.0
    heuristic_ms: float = 0.0
    stage2_ms: float = 0.0
    expansions: int = 0
    mode: str = "hierarchical"
    path_xy: np.ndarray | None = None  # high-resolution path
    coarse_path_xy: np.ndarray | None = None
    corridor: np.ndarray | None = None  # restrain grid (coarse cells)
    replans: int = 0
    bad_input: bool = False
    validated: int = 0
    attempts: int = 0

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def to_json(self) -> dict[str, Any]:
        return {
            "status": self.status, "mode": self.mode,
            "start": [round(self.start[0], 4), round(self.start[1], 4), round(math.degrees(self.start[2]), 2)],
            "goal": [round(self.goal[0], 4), round(self.goal[1], 4),
                     None if self.goal[2] is None else round(math.degrees(self.goal[2]), 2)],
            "waypoints": [[round(x, 4), round(y, 4), round(math.degrees(h), 2)] for x, y, h in self.waypoints],
            "segments": self.segments,
            "cost": round(self.cost, 4) if math.isfinite(self.cost) else None,
            "length_m": round(self.length_m, 4), "tether_m": round(self.tether_m, 4),
            "plan_ms": round(self.plan_ms, 2), "psl_ms": round(self.psl_ms, 2),
            "validate_ms": round(self.validate_ms, 2),
            "timing_ms": {"stage1": round(self.stage1_ms, 2), "heuristic": round(self.heuristic_ms, 2),
                          "stage2": round(self.stage2_ms, 2)},
            "expansions": self.expansions, "replans": self.replans, "validated_segments": self.validated,
        }


def _divisor_near(n: int, target: int) -> int:
    best = 1
    for d in range(1, n + 1):
        if n % d == 0 and d <= max(1, target):
            best = d
    return best


class GroundPlanner:
    """Plans on one terrain. ``world`` (a mission world model) enables simulation validation."""

    def __init__(self, dem: DEM, config: TCMConfig | None = None, options: PlannerOptions | None = None,
                 world: WorldModel | None = None):

        self.dem = dem
        self.config = config or TCMConfig()
        self.options = opt = options or PlannerOptions()
        self.world = world
        t0 = time.perf_counter()
        self.tcm = build_tcm(dem, self.config)
        res = dem.resolution
        self.res = res
        self.step_m = opt.step_m or max(0.1, 5 * res)
        ops = opt.operators or default_operators(self.step_m)
        self.lattice = Lattice(dem.shape, res, ops, self.config.length_m, self.config.width_m,
                               self.config.safety_margin_m, opt.n_headings, opt.turn_m_per_rad)
        self.cf = max(1, int(round(opt.coarse_m / res)))
        self.mf = _divisor_near(self.cf, max(1, int(round(0.6 * self.step_m / res))))
        fp = max(1, int(round(self.config.length_m / res)) | 1)
        cost = self.tcm.cost
        self._fp = fp
        self.bin_f = opt.bin_cells or self.mf
        self._lb_med = self._lower_bound(cost)
        self._cost_flat = self.lattice.pad(cost)
        self._coarse = astar.coarsen(cost, self.cf)
        self.prepare_s = time.perf_counter() - t0

    @classmethod
    def from_world(cls, world: WorldModel, resolution: float | None = None, options: PlannerOptions | None = None,
                   weights: dict[str, float] | None = None, **config: Any) -> GroundPlanner:
        cfg = TCMConfig.from_rover(world.rover, **config)
        if weights:
            cfg.weights.update(weights)
        return cls(dem_from_world(world, resolution), cfg, options, world)

    def _lower_bound(self, cost: np.ndarray) -> np.ndarray:
        """Per-metre lower bound of any move through each heuristic cell: the least cost within
        a rover length of the cell (evaluation points reach that far), blocked to ``mf`` cells."""
        from scipy import ndimage

        if self.options.heuristic == "bound":
            lb = ndimage.minimum_filter(cost, size=self._fp, mode="nearest")
            return astar.block_view(lb, self.mf, np.inf).min(axis=(1, 3))
        v = astar.block_view(cost, self.mf, np.inf)
        fin = np.isfinite(v)
        n = fin.sum(axis=(1, 3))
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.where(fin, v, 0.0).sum(axis=(1, 3)) / n
        mean[n == 0] = np.inf
        return mean

    # -- helpers ----------------------------------------------------------------------------------
    def cell(self, x: float, y: float) -> tuple[int, int]:
        return self.dem.cell(x, y)

    def xy(self, j: float, i: float) -> tuple[float, float]:
        return self.dem.origin[0] + i * self.res, self.dem.origin[1] + j * self.res

    def check_point(self, x: float, y: float, what: str, cost: np.ndarray | None = None) -> str | None:
        """Why (x, y) cannot be a start or goal, or None."""
        cost = self.tcm.cost if cost is None else cost
        j, i = self.cell(x, y)
        ny, nx = self.dem.shape
        if not (0 <= j < ny and 0 <= i < nx):
            return f"{what} ({x:.2f}, {y:.2f}) lies outside the DEM"
        z = int(self.tcm.rog[j, i])
        if z == UNSEEN:
            return f"{what} ({x:.2f}, {y:.2f}) is in an unseen cell"
        if not math.isfinite(cost[j, i]):  # red cells are infinite in the TCM (a start may escape its inflation)
            return f"{what} ({x:.2f}, {y:.2f}) is in a red (forbidden) cell"
        return None

    # -- planning ---------------------------------------------------------------------------------
    def plan(self, start: tuple[float, float, float], goal: tuple[float, float, float | None] | tuple[float, float],
             mode: str = "hierarchical", validate: bool | None = None, tether_used_m: float = 0.0,
             extra_cost: np.ndarray | None = None, restrain_extra: np.ndarray | None = None,
             h_scale: float | None = None) -> PlanResult:
        """Plan from ``start`` (x, y, heading rad) to ``goal`` (x, y[, heading rad or None]).

        ``mode``: ``hierarchical`` (corridor, then refinement inside it) or ``flat`` (the same
        refinement over the whole grid). ``extra_cost`` replaces the TCM cost (e.g. with a laid
        tether band); ``restrain_extra`` (coarse bool grid) enlarges the restrain grid.
        """
        opt = self.options
        goal3: tuple[float, float, float | None] = (goal[0], goal[1], goal[2] if len(goal) == 3 else None)
        start = (float(start[0]), float(start[1]), float(start[2]))
        res = PlanResult("ok", start, goal3, mode=mode)
        cost = self.tcm.cost if extra_cost is None else extra_cost
        cost_flat = self._cost_flat if extra_cost is None else self.lattice.pad(extra_cost)
        if opt.escape_start_m > 0:
            j, i = self.cell(start[0], start[1])
            ny, nx = cost.shape
            if 0 <= j < ny and 0 <= i < nx and not math.isfinite(cost[j, i]) and self.tcm.rog[j, i] != UNSEEN:
                cost = cost.copy()
                r = int(math.ceil(opt.escape_start_m / self.res))
                wj, wi = slice(max(0, j - r), j + r + 1), slice(max(0, i - r), i + r + 1)
                blk = cost[wj, wi]
                raw = self.tcm.raw_red[wj, wi] | self.tcm.unseen[wj, wi]
                jj, ii = np.ogrid[wj, wi]
                disc = (jj - j) ** 2 + (ii - i) ** 2 <= r * r
                fix = disc & ~np.isfinite(blk) & ~raw
                blk[fix] = 20.0
                cost_flat = self.lattice.pad(cost)
        for what, (x, y) in (("start", start[:2]), ("goal", goal3[:2])):
            why = self.check_point(x, y, what, cost)
            if why:
                res.status, res.bad_input = why, True
                return res
        d = self.dem
        if d.tether_anchor is not None and d.tether_budget_m is not None:
            left = d.tether_budget_m - tether_used_m
            reach = math.hypot(goal3[0] - d.tether_anchor[0], goal3[1] - d.tether_anchor[1])
            if reach > left:
                res.status = (f"goal ({goal3[0]:.2f}, {goal3[1]:.2f}) is beyond the tether range: {reach:.2f} m "
                              f"from the anchor, {left:.2f} m of tether left")
                res.bad_input = True
                return res
        do_validate = opt.validate if validate is None else validate
        replans = 0
        last_fail: SegmentCheck | None = None
        t_all = time.perf_counter()
        while True:
            ok = self._search(res, start, goal3, cost, cost_flat, mode, restrain_extra,
                              opt.h_scale if h_scale is None else h_scale)
            res.plan_ms = (time.perf_counter() - t_all) * 1e3
            if not ok:
                if last_fail is not None:  # re-planned at least once
                    res.status = (f"no validated path: re-planned {replans}x around where the simulated rover "
                                  f"{last_fail.reason} near ({last_fail.where[0]:.2f}, {last_fail.where[1]:.2f}), "
                                  f"then {res.status}")
                return res
            t1 = time.perf_counter()
            cells = res._cells  # type: ignore[attr-defined]
            g = res._g  # type: ignore[attr-defined]
            idx = psl.approximate(cells, g, cost, self.res, opt.max_segment_m, opt.segment_cost_tol)
            pts = [self.xy(j, i) for j, i in cells]
            pts[-1] = (goal3[0], goal3[1])
            res.psl_ms = (time.perf_counter() - t1) * 1e3
            failed: SegmentCheck | None = None
            checks: list[SegmentCheck] = []
            if do_validate and self.world is not None:
                t2 = time.perf_counter()
                budget = d.tether_budget_m if d.tether_budget_m is not None else self.world.tether_budget_m

                def sim(st: tuple[float, float, float], en: tuple[float, float], used: float,
                        world: WorldModel = self.world, budget: float = budget) -> SegmentCheck:
                    from nkauto.api.sim import simulate_segment

                    return simulate_segment(world, st, en, used, budget)

                idx, checks, failed = psl.validate(pts, idx, start[2], tether_used_m, sim)
                res.validate_ms += (time.perf_counter() - t2) * 1e3
            if failed is None:
                break
            last_fail = failed
            replans += 1
            res.replans = replans
            if replans > opt.max_replans:
                res.status = (f"no validated path: segment near ({failed.where[0]:.2f}, {failed.where[1]:.2f}) "
                              f"{failed.reason}")
                return res
            # re-plan around the failure: forbid a disc where the simulated rover failed
            a, b = failed.detail["segment"]
            fx, fy = pts[b] if failed.reason.startswith("ends") else failed.where
            cost = cost.copy()
            fj, fi = self.cell(fx, fy)
            r = int(math.ceil(0.25 * 2 ** (replans - 1) / self.res))  # grows with each failure
            jj, ii = np.ogrid[0:cost.shape[0], 0:cost.shape[1]]
            disc = (jj - fj) ** 2 + (ii - fi) ** 2 <= r * r
            sj, si = self.cell(start[0], start[1])
            gj, gi = self.cell(goal3[0], goal3[1])
            keep = int(math.ceil(0.1 / self.res))  # the start and goal stay reachable
            disc[max(0, sj - keep):sj + keep + 1, max(0, si - keep):si + keep + 1] = False
            disc[max(0, gj - keep):gj + keep + 1, max(0, gi - keep):gi + keep + 1] = False
            cost[disc] = np.inf
            cost_flat = self.lattice.pad(cost)
        res.validated = len(checks)
        segs = psl.segments_from(pts, idx, start[2])
        for k, s in enumerate(segs):
            a, b = s.pop("path_index")
            lc, _ = line_cost(cost, self.res, cells[a], cells[b])
            s["cost"] = round(lc, 4) if math.isfinite(lc) else None
            s["zone"] = ROG_NAMES[psl.worst_zone(self.tcm.rog, self.res, cells[a], cells[b])]
            s["validated"] = bool(checks) and k < len(checks)
            if checks and k < len(checks):
                s["simulation"] = checks[k].as_dict()
        res.segments = segs
        wps = [start]
        for s in segs:
            wps.append((s["to"][0], s["to"][1], math.radians(s["heading_deg"])))
        if goal3[2] is not None and wps:
            x, y, _ = wps[-1]
            wps[-1] = (x, y, float(goal3[2]))
        res.waypoints = wps
        res.length_m = float(sum(s["length_m"] for s in segs))
        # the tether is laid along the path (it reels back only where the rover retraces it)
        res.tether_m = res.length_m
        return res

    def _search(self, res: PlanResult, start, goal, cost, cost_flat, mode: str, restrain_extra,
                h_scale: float) -> bool:
        opt = self.options
        lat = self.lattice
        t0 = time.perf_counter()
        sj, si = self.cell(start[0], start[1])
        gj, gi = self.cell(goal[0], goal[1])
        cf, mf = self.cf, self.mf
        H = lat.H
        sh = int(round(start[2] / (2 * math.pi / H))) % H
        tol = (opt.goal_tol_m or 0.75 * self.step_m) / self.res
        lb = self._lb_med if cost is self.tcm.cost else self._lower_bound(cost)
        res.expansions = 0
        out: LatticeResult | None
        if mode == "flat":
            t1 = time.perf_counter()
            heur = astar.cost_to_go(lb, (gj // mf, gi // mf), mf * self.res)
            res.heuristic_ms = (time.perf_counter() - t1) * 1e3
            t2 = time.perf_counter()
            out = lattice_astar(lat, cost_flat, (sj, si), sh, (gj, gi), heur, mf, tol, h_scale, opt.max_expansions,
                                self.bin_f)
            res.stage2_ms = (time.perf_counter() - t2) * 1e3
            res.expansions = out.expansions
        else:
            coarse = self._coarse if cost is self.tcm.cost else astar.coarsen(cost, cf)
            coarse = coarse.copy()
            cs, cg = (sj // cf, si // cf), (gj // cf, gi // cf)
            for c in (cs, cg):  # the start and goal blocks are passable whatever their share
                if not math.isfinite(coarse[c]):
                    coarse[c] = float(np.nanmax(np.where(np.isfinite(coarse), coarse, np.nan)))
            path, _ = astar.astar4(coarse, cs, cg, cf * self.res)
            res.stage1_ms = (time.perf_counter() - t0) * 1e3
            if not path:
                res.status = "no path: the corridor search found no way through the coarse map"
                return False
            res.coarse_path_xy = np.array([self.xy((j + 0.5) * cf - 0.5, (i + 0.5) * cf - 0.5) for j, i in path])
            smooth = astar.shortcut(path, coarse, cf * self.res)
            res.coarse_path_xy = np.array([self.xy((j + 0.5) * cf - 0.5, (i + 0.5) * cf - 0.5) for j, i in path])
            res.stage1_ms = (time.perf_counter() - t0) * 1e3
            margin = opt.corridor_margin
            out = None
            for attempt in range(opt.widen_tries + 1):
                corr = astar.corridor_mask(coarse.shape, path, margin, restrain_extra, smooth)
                rep = cf // mf
                med = np.repeat(np.repeat(corr, rep, axis=0), rep, axis=1)[:lb.shape[0], :lb.shape[1]]
                t1 = time.perf_counter()
                heur = astar.cost_to_go(lb, (gj // mf, gi // mf), mf * self.res, med)
                res.heuristic_ms += (time.perf_counter() - t1) * 1e3
                t2 = time.perf_counter()
                out = lattice_astar(lat, cost_flat, (sj, si), sh, (gj, gi), heur, mf, tol, h_scale,
                                    opt.max_expansions, self.bin_f)
                res.attempts = attempt + 1
                res.stage2_ms += (time.perf_counter() - t2) * 1e3
                res.expansions += out.expansions
                res.corridor = corr
                if out.states:
                    break
                margin = max(1, margin) * 2
            assert out is not None  # widen_tries >= 0: the corridor was searched
            if not out.states and opt.flat_fallback:
                # the coarse map let the corridor through a gap the rover cannot take: search
                # without the restrain grid rather than report no path
                t1 = time.perf_counter()
                heur = astar.cost_to_go(lb, (gj // mf, gi // mf), mf * self.res)
                res.heuristic_ms += (time.perf_counter() - t1) * 1e3
                t2 = time.perf_counter()
                out = lattice_astar(lat, cost_flat, (sj, si), sh, (gj, gi), heur, mf, tol, h_scale,
                                    opt.max_expansions, self.bin_f)
                res.stage2_ms += (time.perf_counter() - t2) * 1e3
                res.expansions += out.expansions
                res.attempts += 1
                if out.states:
                    res.corridor = None
                    res.mode = "hierarchical (flat fallback)"
        if not out.states:
            res.status = f"no path: {out.status}"
            return False
        cells = [(float(j), float(i)) for j, i, _ in out.states]
        g = list(out.g)
        # join the last lattice state to the exact goal
        gjf = (goal[1] - self.dem.origin[1]) / self.res
        gif = (goal[0] - self.dem.origin[0]) / self.res
        lc, _ = line_cost(cost, self.res, cells[-1], (gjf, gif))
        if not math.isfinite(lc):
            res.status = "no path: the last step to the goal crosses a forbidden cell"
            return False
        if (gjf, gif) != cells[-1]:
            cells.append((gjf, gif))
            g.append(g[-1] + lc)
        res.cost = g[-1]
        res._cells, res._g = cells, g  # type: ignore[attr-defined]
        res.path_xy = np.array([self.xy(j, i) for j, i in cells])
        return True
