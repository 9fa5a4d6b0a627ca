"""The worst-case scenarios of qualification and the small bench missions that run them.

Every routine is run on its own in a generated bench mission: the shipped mission's plugins,
control settings, rover, lander and ISC pool, but a test terrain and a short course instead of
its sites and plan. The course starts where the mission's rover starts, heading where it heads,
and its target ``Q`` lies :data:`COURSE_M` ahead. A routine with a ``site`` (or ``sites``)
parameter is called with ``Q``; a piloting routine is run once per segment of a PSL the
mission's planner makes to ``Q``; the others are called with plain default arguments.

Scenarios (seed section 2, "worst case utilisation scenarios"):

- ``nominal``: the test terrain, the mission's default soil;
- ``slope``: the terrain tilted up the course at the steepest slope the ground planner allows
  for this rover (``TCMConfig.from_rover``), less :data:`SLOPE_MARGIN_DEG`;
- ``soil``: the whole terrain made of the mission's loosest soil (lowest traction, then the
  highest sinkage), unknown to the plan;
- ``localisation``: the course moved out to the farthest site of the mission (where the Imaging
  Head's fixes are least precise) and occasional gross outliers (``ih_vibration``);
- ``blind``: a zone the Imaging Head cannot see - no fix at all (``localisation_dropout``) while
  the rover crosses the middle of the course;
- ``obstacle``: an obstacle that cannot be overcome (rocks taller than the rover's obstacle
  height), unknown to the plan: a closed wall round ``Q`` for a routine with a target, a wall
  just ahead otherwise.

"Unknown to the plan": during preparation the soil and the obstacles of the real site are not
known, so the bench mission's world model (what the planner plans on) keeps the nominal soil and
no rocks; the loosest soil and the wall are put into the pymunk world itself at the first tick.
The routine, not the ground planner, meets them.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nkauto.errors import UserError
from nkauto.files import load_npy
from nkauto.mission.model import (
    FaultDef,
    Mission,
    PlanStep,
    RockModel,
    RoutineDef,
    SiteModel,
    SoilPatchModel,
    TerrainModel,
)
from nkauto.qualify.graph import _sha
from nkauto.yaml_source import LMap

#: the qualification suite's version: a record made by another suite is re-run by ``qualify``
SUITE_VERSION = 1
SCENARIOS = ("nominal", "slope", "soil", "localisation", "blind", "obstacle")
COURSE_M = 0.6  # start to target Q
SLOPE_MARGIN_DEG = 2.0
WALL_HALF_M = 0.25  # inner half-size of the closed wall round Q
WALL_THICK_M = 0.06
BENCH = "qualification_bench"
TARGET = "Q"

#: routine parameter type -> the argument the bench calls it with (YAML form, checked as such)
DEFAULT_ARGS = {"site": TARGET, "sites": [TARGET], "length": "20 cm", "angle": "30 deg", "time": "10 s",
                "speed": "2 mm/s", "number": 1, "int": 1, "bool": True, "str": "qualification"}


@dataclass
class Bench:
    """A bench mission and what the physical world holds that its world model does not."""

    mission: Mission
    hidden_soil: SoilPatchModel | None = None
    hidden_rocks: list[RockModel] = field(default_factory=list)


DESCRIPTIONS = {
    "nominal": "test terrain, default soil",
    "slope": "course straight up the steepest allowed slope",
    "soil": "the mission's loosest soil everywhere",
    "localisation": "course at the farthest site range, gross outliers",
    "blind": "no fix while crossing the middle of the course",
    "obstacle": "an obstacle that cannot be overcome",
}


def targeted(routine: RoutineDef) -> bool:
    """A routine with a target to reach: a site parameter, or the piloting level (a PSL segment)."""
    return routine.level == "piloting" or any(t in ("site", "sites") for t in routine.params.values())


# ----------------------------------------------------------------------------- mission limits


def loosest_soil(mission: Mission) -> SoilPatchModel:
    """The mission's loosest soil: lowest traction, then highest sinkage, then highest slip."""
    soils = [mission.world.default_soil] + list(mission.world.soils)
    return min(soils, key=lambda s: (s.traction, -s.max_sinkage_m, -s.sinkage_rate, -s.slip))


def steepest_slope_rad(mission: Mission) -> float:
    """The steepest slope the ground planner lets this rover drive, less a margin."""
    limit = math.degrees(mission.world.rover.max_drive_slope_rad)
    return math.radians(max(0.0, limit - SLOPE_MARGIN_DEG))


def farthest_range_m(mission: Mission) -> tuple[float, tuple[float, float]]:
    """Distance from the lander of the mission's farthest site, and the unit vector towards it."""
    lx, ly = mission.world.lander.position_m
    best, direction = 0.0, (1.0, 0.0)
    for site in mission.sites.values():
        dx, dy = site.position_m[0] - lx, site.position_m[1] - ly
        d = math.hypot(dx, dy)
        if d > best:
            best, direction = d, (dx / d, dy / d)
    return best, direction


def context_digest(mission: Mission) -> str:
    """What the scenarios are derived from; records made under another context are stale."""
    w = mission.world
    soil = loosest_soil(mission)
    doc = {"suite": SUITE_VERSION, "plugins": dict(mission.plugins), "options": mission.plugin_options,
           "control": dataclasses.asdict(mission.control), "rover": dataclasses.asdict(w.rover),
           "lander": dataclasses.asdict(w.lander), "imaging_head_m": w.imaging_head_height_m,
           "tether_m": w.tether_budget_m, "physics": [w.dt_s, w.gravity_m_s2],
           "default_soil": _soil_key(w.default_soil), "loosest_soil": _soil_key(soil),
           "slope_rad": round(steepest_slope_rad(mission), 6), "far_range_m": round(farthest_range_m(mission)[0], 3)}
    return _sha(doc)[:16]


def _soil_key(s: SoilPatchModel) -> list[float]:
    return [s.traction, s.slip, s.sinkage_rate, s.max_sinkage_m]


# ----------------------------------------------------------------------------- terrain


def load_test_terrain(path: str | Path, mission: Mission) -> TerrainModel:
    """``--terrain``: a DEM.yaml (nkauto.terrain.dem, placed as it says) or a 2-D ``.npy``
    heightmap (5 cm cells, centred on the mission's lander)."""
    p = Path(path)
    if not p.is_file():
        raise UserError(f"{path}: no such terrain file")
    if p.suffix == ".npy":
        h = load_npy(p, "heightmap", ndim=2)
        if h.ndim != 2 or min(h.shape) < 2 or not np.issubdtype(h.dtype, np.number) or not np.isfinite(h).all():
            raise UserError(f"{path}: a heightmap must be a finite 2-D numeric array")
        res = 0.05
        ny, nx = h.shape
        lx, ly = mission.world.lander.position_m
        return TerrainModel(h.astype(float), res, (lx - (nx - 1) * res / 2, ly - (ny - 1) * res / 2))
    from nkauto.terrain.dem import load_dem

    dem = load_dem(p)
    heights = np.nan_to_num(dem.heights, nan=float(np.nanmean(dem.heights)))
    ox, oy = dem.origin
    return TerrainModel(heights, dem.resolution, (ox, oy))


def generated_terrain(mission: Mission, seed: int) -> TerrainModel:
    """A seeded gently rolling test terrain (2 cm relief) that covers the lander and every course."""
    from nkauto.mission.loader import _generate_terrain

    far, _ = farthest_range_m(mission)
    sx, sy = mission.world.rover.start_position_m
    reach = max(far, math.hypot(sx, sy)) + COURSE_M + 1.5
    res = max(mission.world.terrain.resolution_m, 0.05)
    spec = {"size_m": [2 * reach, 2 * reach], "resolution_m": res, "relief_m": 0.02, "wavelength_m": 3.0,
            "slope_deg": [0.0, 0.0], "seed": seed}
    t = _generate_terrain(LMap(spec), None, seed)
    lx, ly = mission.world.lander.position_m
    return TerrainModel(t.heights, t.resolution_m, (t.origin_m[0] + lx, t.origin_m[1] + ly))


def terrain_digest(t: TerrainModel) -> str:
    return _sha({"h": _sha(np.round(t.heights, 6).tobytes().hex()), "res": t.resolution_m,
                 "origin": list(t.origin_m)})[:16]


def _inside(t: TerrainModel, x: float, y: float) -> bool:
    ny, nx = t.heights.shape
    ox, oy = t.origin_m
    return ox <= x <= ox + (nx - 1) * t.resolution_m and oy <= y <= oy + (ny - 1) * t.resolution_m


# ----------------------------------------------------------------------------- bench missions


def _course(mission: Mission, scenario: str) -> tuple[tuple[float, float], float]:
    """Start position and heading of the course in ``scenario``."""
    rover = mission.world.rover
    if scenario == "localisation":
        far, (ux, uy) = farthest_range_m(mission)
        lx, ly = mission.world.lander.position_m
        r0 = max(far - COURSE_M, math.hypot(rover.start_position_m[0] - lx, rover.start_position_m[1] - ly))
        return (lx + r0 * ux, ly + r0 * uy), math.atan2(uy, ux)
    sx, sy = rover.start_position_m
    return (sx, sy), rover.start_heading_rad


def _box(cx: float, cy: float, half_along: float, half_across: float, ux: float, uy: float) -> np.ndarray:
    vx, vy = -uy, ux
    pts = [(cx + a * ux + b * vx, cy + a * uy + b * vy)
           for a, b in ((-half_along, -half_across), (half_along, -half_across),
                        (half_along, half_across), (-half_along, half_across))]
    return np.asarray(pts, dtype=float)


def obstacle_rocks(mission: Mission, routine: RoutineDef, start: tuple[float, float], heading: float,
                   target: tuple[float, float]) -> list[RockModel]:
    """Rocks the rover cannot climb: a closed wall round the target, or a wall just ahead."""
    rover = mission.world.rover
    height = max(0.25, 2.0 * rover.obstacle_height_m)
    ux, uy = math.cos(heading), math.sin(heading)
    if targeted(routine):
        tx, ty = target
        a, t = WALL_HALF_M, WALL_THICK_M / 2
        rocks = []
        for sx, sy in ((1, 0), (-1, 0), (0, 1), (0, -1)):  # four sides, each overlapping the corners
            cx = tx + (a + t) * (sx * ux - sy * uy)
            cy = ty + (a + t) * (sx * uy + sy * ux)
            along, across = (t, a + 2 * t) if sx else (a + 2 * t, t)
            rocks.append(RockModel(_box(cx, cy, along, across, ux, uy), height))
        return rocks
    d = rover.length_m / 2 + 0.12
    return [RockModel(_box(start[0] + d * ux, start[1] + d * uy, WALL_THICK_M / 2, 0.4, ux, uy), height)]


def bench_tree(routine: RoutineDef) -> Any:
    """The bench's compound task: the routine called with bench arguments (piloting: once per
    segment of a PSL to the target)."""
    args = {p: DEFAULT_ARGS[t] for p, t in routine.params.items()}
    call = {routine.name: args} if args else routine.name
    if routine.level == "piloting":
        return {"sequence": ["localise", {"plan_path": {"site": TARGET}}, {"for_each_segment": call}]}
    return call


def time_bound_s(mission: Mission, routine: RoutineDef) -> float:
    """Simulated time a bench run may take before it counts as not finishing."""
    vmax = mission.world.rover.max_speed_m_s
    if targeted(routine):
        return 6.0 * COURSE_M / vmax + 2400.0
    return 900.0


def bench_mission(mission: Mission, routine: RoutineDef, scenario: str, terrain: TerrainModel) -> Bench:
    """The mission that runs ``routine`` alone in ``scenario`` on ``terrain``."""
    w = mission.world
    start, heading = _course(mission, scenario)
    ux, uy = math.cos(heading), math.sin(heading)
    target = (start[0] + COURSE_M * ux, start[1] + COURSE_M * uy)
    for what, (x, y) in (("the course start", start), ("the course target", target),
                         ("the lander", w.lander.position_m)):
        if not _inside(terrain, x, y):
            raise UserError(f"test terrain: {what} ({x:.2f}, {y:.2f}) m lies outside it; "
                            "give a larger terrain")
    heights = terrain.heights
    if scenario == "slope":
        ny, nx = heights.shape
        xs = terrain.origin_m[0] + terrain.resolution_m * np.arange(nx)
        ys = terrain.origin_m[1] + terrain.resolution_m * np.arange(ny)
        along = (xs[None, :] - start[0]) * ux + (ys[:, None] - start[1]) * uy
        heights = heights + math.tan(steepest_slope_rad(mission)) * along
    hidden_soil = None
    if scenario == "soil":  # one patch over the whole terrain
        ny, nx = heights.shape
        (x0, y0), r = terrain.origin_m, terrain.resolution_m
        poly = np.array([[x0, y0], [x0 + (nx - 1) * r, y0], [x0 + (nx - 1) * r, y0 + (ny - 1) * r],
                         [x0, y0 + (ny - 1) * r]], dtype=float)
        hidden_soil = dataclasses.replace(loosest_soil(mission), name="loosest", polygon_m=poly)
    rocks = obstacle_rocks(mission, routine, start, heading, target) if scenario == "obstacle" else []
    world = dataclasses.replace(
        w, terrain=TerrainModel(heights, terrain.resolution_m, terrain.origin_m), soils=[], rocks=[],
        rover=dataclasses.replace(w.rover, start_position_m=start, start_heading_rad=heading))
    faults: list[FaultDef] = []
    if scenario == "localisation":
        faults.append(FaultDef("ih_vibration", 0.0, None, {"rate": 0.05, "size_m": 0.2}))
    elif scenario == "blind":
        t0 = 0.3 * COURSE_M / w.rover.max_speed_m_s if targeted(routine) else 0.0
        faults.append(FaultDef("localisation_dropout", t0, 60.0, {}))
    routines = dict(mission.routines)
    if routine.level == "compound_task":  # the plan calls compound tasks itself
        plan = [PlanStep(routine.name, {p: DEFAULT_ARGS[t] for p, t in routine.params.items()})]
    else:
        routines[BENCH] = RoutineDef(BENCH, "compound_task", {}, bench_tree(routine), doc="qualification bench")
        plan = [PlanStep(BENCH, {})]
    control = dataclasses.replace(mission.control, time_limit_s=time_bound_s(mission, routine))
    bench = dataclasses.replace(
        mission, name=f"qualify {routine.name} ({scenario})", world=world, control=control,
        sites={TARGET: SiteModel(TARGET, target)}, routines=routines, plan=plan,
        faults=faults, ground_dem=None)   # the bench plans on its own test terrain, not the mission's ground DEM
    return Bench(bench, hidden_soil, rocks)


# ----------------------------------------------------------------------------- judging a run


class Watch:
    """``DryRun.on_tick`` of a bench run: puts the hidden soil and rocks into the pymunk world at
    the first tick, and notes whether the tracks were ever commanded."""

    def __init__(self, bench: Bench, expected: tuple[float, float, float] | None = None):
        self.bench = bench
        self.expected = expected  # commanded (dx, dy, heading), see .motion
        self.placed = False
        self.commanded = False

    def __call__(self, run: Any) -> None:
        rover = run.ctx.rover.wrapped
        if not self.placed:
            self.placed = True
            world = getattr(rover, "world", None)
            if world is None:
                if self.bench.hidden_soil or self.bench.hidden_rocks:
                    raise UserError("qualification needs the simulated world (plugins: rover: pymunk_world)")
            else:
                if self.bench.hidden_soil is not None:
                    world.add_soil_patch(self.bench.hidden_soil)
                for rock in self.bench.hidden_rocks:
                    world.add_rock(rock)
        st = rover.status()
        if abs(st.get("cmd_left", 0.0)) + abs(st.get("cmd_right", 0.0)) > 1e-9:
            self.commanded = True


def judge(mission: Mission, routine: RoutineDef, scenario: str, result: Any, watch: Watch) -> dict[str, Any]:
    """Key figures of one bench run and its verdict: ``ok`` (did what it is for), ``safe`` (failed
    safely: stopped, with an ISC event saying why, no safety violation), or ``FAIL``."""
    s = result.summary
    st = result.rover.status()
    stopped = abs(st.get("cmd_left", 0.0)) + abs(st.get("cmd_right", 0.0)) < 1e-9
    target = mission.sites[TARGET].position_m
    x, y = result.driven[-1]
    start = mission.world.rover.start_position_m
    err = math.hypot(x - target[0], y - target[1])
    tol = 2.0 * mission.control.tolerance_m
    events = [e["kind"] for e in s["isc_events"]]
    fig = {"outcome": s["outcome"], "sim_s": round(s["sim_time_s"], 1),
           "moved_m": round(math.hypot(x - start[0], y - start[1]), 3)}
    if targeted(routine):
        fig["target_error_m"] = round(err, 3)
    if events:
        fig["isc_events"] = sorted(set(events))
    if s["strategies_invoked"]:
        fig["strategies"] = sorted({i["strategy"] for i in s["strategies_invoked"]})
    if s["safety_violations"]:
        fig["safety_violations"] = sorted({v["kind"] for v in s["safety_violations"]})
    if s["plugin_errors"]:
        fig["plugin_errors"] = sum(e.get("count", 1) for e in s["plugin_errors"])
    problems = []
    if s["safety_violations"]:
        problems.append("safety violation")
    if s["plugin_errors"]:
        problems.append("plugin error")
    if not watch.commanded and fig["moved_m"] > mission.control.tolerance_m:
        problems.append(f"the rover moved {fig['moved_m']:.3f} m without a track command")
    if watch.expected is not None and s["outcome"] == "SUCCESS":
        dx, dy, yaw = watch.expected
        miss = math.hypot(x - (start[0] + dx), y - (start[1] + dy))
        yaw_err = abs(math.remainder(result.rover.ground_truth().yaw - yaw, 2 * math.pi))
        fig["motion_error_m"], fig["heading_error_deg"] = round(miss, 3), round(math.degrees(yaw_err), 2)
        if miss > tol:
            problems.append(f"ended {miss:.3f} m from where its commanded motion leads (> {tol:.3f} m)")
        if yaw_err > 3 * mission.control.heading_tolerance_rad:
            problems.append(f"heading {math.degrees(yaw_err):.1f} deg off the commanded one")
    if s["outcome"] == "SUCCESS":
        if targeted(routine) and err > tol:
            problems.append(f"succeeded {err:.3f} m from the target (> {tol:.3f} m)")
        if scenario == "obstacle" and targeted(routine):
            problems.append("claimed success behind an insurmountable obstacle")
        verdict = "ok"
    elif s["outcome"] == "FAILURE":
        if not stopped:
            problems.append("failed with the tracks still running")
        if not events:
            problems.append("failed without an ISC event saying why")
        if scenario == "blind" and "lost" not in events and not targeted(routine):
            problems.append("failed in the blind zone without reporting 'lost'")
        verdict = "safe"
    else:
        problems.append(f"did not finish within {mission.control.time_limit_s:.0f} s")
        verdict = "FAIL"
    if problems:
        verdict = "FAIL"
    required = ("safe",) if scenario == "obstacle" and targeted(routine) else \
        ("ok",) if scenario == "nominal" else ("ok", "safe")
    if verdict != "FAIL" and verdict not in required:
        problems.append(f"{'succeeded' if verdict == 'ok' else 'failed'}; required: {' or '.join(required)}")
        verdict = "FAIL"
    fig["verdict"] = verdict
    if problems:
        fig["problems"] = problems
    fig["passed"] = verdict != "FAIL"
    return fig

