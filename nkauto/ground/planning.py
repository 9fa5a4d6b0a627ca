"""The ground's planning front end: the planner plugin on the terrain model the ground has.

A planner that is also a :class:`nkauto.api.TerrainPlanner` plans on a DEM (with its unseen
cells); the ground front ends (operations, the Mission Interface, ``nkauto terrain --rog``) use the
mission's planner when it is one, else the built-in ``hierarchical_astar``. A dry run whose
mission names the ground's DEM (``ground.dem``) plans through :class:`GroundModelPlanner`.
"""
from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np

from nkauto.contract.build import Build
from nkauto.contract.roles import XY, LegPlanner, LocalisationModel, Pose2D, TerrainPlanner
from nkauto.errors import UserError
from nkauto.host.host import PluginHost
from nkauto.spec import check_args
from nkauto.types import PathPlan

#: what a dry run's plans are made on when its mission names no ground DEM
TRUE_WORLD_PLANS = "the simulated world's own terrain (the mission names no ground.dem)"

#: how far from the rover a plan may start when the rover stands in ground the DEM has not seen
RECOVERY_DEPARTURE_M = 1.0

#: the terrain planner used when the mission's planner cannot plan on a terrain model
DEFAULT_TERRAIN_PLANNER = "hierarchical_astar"


def terrain_planner(host: PluginHost, mission: Any = None, options: dict[str, dict[str, Any]] | None = None
                    ) -> TerrainPlanner:
    """The mission's planner when it plans on terrain models (with its checked ``options``, as
    :class:`~nkauto.run.prepare.Prepared` holds them), else :data:`DEFAULT_TERRAIN_PLANNER` with its
    defaults."""
    reg = host.registry("planner")
    name: str | None = (getattr(mission, "plugins", None) or {}).get("planner")
    if name is not None and name in reg:
        opts = (options or {}).get(name)
        if opts is None:
            raw = (getattr(mission, "plugin_options", None) or {}).get(name)
            opts = check_args(f"options of planner '{name}'", reg.get(name).params, raw, getattr(raw, "mark", None),
                              lambda pspec, v, m: pspec.check(v, m))
        part = reg.make(name, Build(name, opts, mission))
        if isinstance(part, TerrainPlanner):
            return part
    if DEFAULT_TERRAIN_PLANNER not in reg:
        raise UserError(f"no planner that plans on a terrain model is installed (the built-in "
                        f"'{DEFAULT_TERRAIN_PLANNER}' of nkauto-planning is missing)")
    entry = reg.get(DEFAULT_TERRAIN_PLANNER)
    opts = check_args(f"options of planner '{DEFAULT_TERRAIN_PLANNER}'", entry.params, None, None,
                      lambda pspec, v, m: pspec.check(v, m))
    part = reg.make(DEFAULT_TERRAIN_PLANNER, Build(DEFAULT_TERRAIN_PLANNER, opts, mission))
    if not isinstance(part, TerrainPlanner):
        raise UserError(f"planner '{DEFAULT_TERRAIN_PLANNER}' cannot plan on a terrain model")
    return part


def ground_model(mission: Any) -> tuple[Any, str]:
    """(DEM, what it is) the ground plans on: the mission's ``ground.dem`` (the terrain model built
    from the panorama, unseen cells NaN) completed with what the ground knows besides the images
    (:func:`nkauto.ground.terrain.complete_dem`), else the simulated world's own terrain."""
    from nkauto.ground.terrain import complete_dem
    from nkauto.terrain.dem import dem_from_world, load_dem

    path = getattr(mission, "ground_dem", None)
    if path is None:
        return dem_from_world(mission.world), TRUE_WORLD_PLANS
    dem = complete_dem(load_dem(path), mission.world)
    seen = float(np.isfinite(dem.heights).mean())
    return dem, f"the ground's DEM {path.name} ({100 * seen:.0f} % of its cells seen)"


def with_localisation(dem: Any, model: LocalisationModel) -> Any:
    """Give ``dem`` the localiser's expected fix error at every cell (``DEM.loc_err_m``: inf where
    it expects no fix), from each cell's horizontal range to the Imaging Head; the cost map then
    widens its margins by it and makes the no-fix zone red. Returns ``dem``."""
    if dem.imaging_head is None:
        return dem
    ny, nx = dem.shape
    xs, ys = dem.xy(np.arange(ny)[:, None], np.arange(nx)[None, :])
    rng = np.hypot(xs - dem.imaging_head[0], ys - dem.imaging_head[1])
    dem.loc_err_m = np.asarray(model.expected_error_m(rng), dtype=np.float64)
    return dem


class GroundModelPlanner:
    """The planner of a dry run whose mission names the ground's terrain model (``ground.dem``).

    Every plan, the first of each leg and every re-plan a recovery asks for, is made by the
    mission's terrain planner on that DEM and validated by simulation on a world made from it;
    the simulated world is never looked at. A start the DEM does not accept (unseen ground beside
    the lander, a red band) is planned from the nearest accepted point and flown from the rover's
    own position, as the ground's uplinked tour is.

    The tether paid out when a plan is asked for is :attr:`tether_used_m`, that of the legs
    finished before (each along its first plan, from the anchor), plus how far along the present
    leg's first plan the rover has come. A re-plan on the way does not count the leg twice."""

    def __init__(self, legs: LegPlanner, mission: Any, source: str):
        w = mission.world
        self.legs = legs
        self.source = source
        ax, ay = w.lander.tether_anchor_m
        sx, sy = w.rover.start_position_m
        self.tether_used_m = math.hypot(sx - ax, sy - ay)   # of the legs finished (and to the start)
        self._goal: tuple[float, float] | None = None   # the present leg's goal
        self._path: list[tuple[float, float]] = []      # the present leg's first plan
        self.plans = 0

    def _along(self, x: float, y: float) -> float:
        """Tether laid on the present leg with the rover at (x, y): the length of its first plan up
        to the point nearest (x, y), plus the distance from there."""
        best, laid, run = math.inf, 0.0, 0.0
        for (ax, ay), (bx, by) in zip(self._path, self._path[1:]):
            dx, dy = bx - ax, by - ay
            seg = math.hypot(dx, dy)
            t = 0.0 if seg < 1e-9 else min(1.0, max(0.0, ((x - ax) * dx + (y - ay) * dy) / seg ** 2))
            off = math.hypot(ax + t * dx - x, ay + t * dy - y)
            if off < best:
                best, laid = off, run + t * seg + off
            run += seg
        return laid

    @classmethod
    def on_ground_dem(cls, planner: TerrainPlanner, mission: Any,
                      localisation: LocalisationModel | None = None, validate: bool = True) -> GroundModelPlanner:
        """The mission's terrain ``planner`` on its ground DEM (``ground.dem``); with the localiser's
        ``localisation`` model the cost map's localisation term is that model's
        (:func:`with_localisation`); ``validate``: segments validated by simulation on the DEM."""
        from nkauto.terrain.dem import world_model_from_dem

        dem, source = ground_model(mission)
        if localisation is not None:
            with_localisation(dem, localisation)
            source += ", localisation term from the localiser's model"
        world = world_model_from_dem(dem, mission.world.rover)
        return cls(planner.on_terrain(dem, world, validate=validate, escape_start_m=0.15), mission, source)

    def unseen_sites(self, mission: Any) -> list[str]:
        """The mission's sites that lie in ground the DEM has not seen (or outside it)."""
        return [name for name, s in mission.sites.items() if self.legs.zone(*s.position_m) == "unseen"]

    def departures(self, x: float, y: float) -> Iterator[XY]:
        """Where a plan from (x, y) may start, tried in turn until one gives a path: (x, y) itself or
        the nearest point the DEM accepts within 0.5 m; then up to three seen points within
        ``RECOVERY_DEPARTURE_M`` in other directions, nearest first. A recovery that backed the
        rover off its path may leave it in unseen ground, or in a pocket between rock shadows
        where it cannot turn: the rover came from seen ground a moment ago."""
        first = self.legs.departure_point(x, y)
        yield first
        more: list[tuple[float, XY]] = []
        for r in np.arange(0.2, RECOVERY_DEPARTURE_M + 1e-9, 0.2):
            for a in np.arange(0.0, 2.0 * math.pi, math.pi / 4):
                px, py = x + r * math.cos(a), y + r * math.sin(a)
                if self.legs.zone(px, py) in ("green", "orange") and self.legs.departure_point(px, py, 0.0) == (px, py):
                    more.append((float(r), (float(px), float(py))))
        picked: list[XY] = [first]
        for _, p in sorted(more, key=lambda m: m[0]):
            if all(math.hypot(p[0] - q[0], p[1] - q[1]) > 0.3 for q in picked):
                picked.append(p)
                yield p
            if len(picked) >= 4:
                break

    def plan(self, start: Pose2D, goal_xy: XY, mission: Any) -> PathPlan:
        self.plans += 1
        here = (float(start[0]), float(start[1]), float(start[2]))
        goal = (round(float(goal_xy[0]), 6), round(float(goal_xy[1]), 6))
        if goal != self._goal:   # a new leg: the previous one ended here
            self.tether_used_m += self._along(here[0], here[1])
            self._goal, self._path = goal, []
        used = self.tether_used_m + self._along(here[0], here[1])
        k = 0
        for k, (sx, sy) in enumerate(self.departures(here[0], here[1])):  # noqa: B007 - k is used below
            plan = self.legs.plan_leg((sx, sy, here[2]), goal_xy, tether_used_m=used)
            plan.info["ground_model"] = self.source
            if plan.status == "ok" and plan.waypoints:
                break
        if plan.status != "ok" or not plan.waypoints:
            return plan
        # the nearest accepted point (k = 0) is a short hop: flown straight from the rover's own
        # position; another departure is driven to first, back onto the ground the DEM has seen
        wps = [here] + list(plan.waypoints[1:] if k == 0 else plan.waypoints)
        if not self._path:
            self._path = [(w[0], w[1]) for w in wps]
        return PathPlan(wps, cost=plan.cost, status=plan.status, planner=plan.planner, info=plan.info)
