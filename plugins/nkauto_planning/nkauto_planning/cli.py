"""``nkauto plan`` and ``nkauto bench planner``.

Added through the ``nkauto_add_commands`` hook of the planning plugin; bad input raises
:class:`~nkauto.errors.UserError` (one line on stderr, exit status 2).
"""
from __future__ import annotations

import json
import math
import sys
from typing import Any

from nkauto.api import Commands, UserError

#: the widest restrain-grid margin --corridor-margin takes (coarse cells; the default is 3)
MAX_CORRIDOR_MARGIN = 10_000
#: the farthest a --start or --goal may lie from the origin (a DEM's origin is at most 1e5 m out)
MAX_COORDINATE_M = 1e6


def parse_pose(text: str, what: str, heading_optional: bool = False) -> tuple[float, float, float | None]:
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) == 2 and heading_optional:
        parts.append("")
    if len(parts) != 3:
        raise UserError(f"--{what}: expected X,Y,HEADING_DEG, got {text!r}")
    try:
        x, y = float(parts[0]), float(parts[1])
        h = None if parts[2] == "" else math.radians(float(parts[2]))
    except ValueError:
        raise UserError(f"--{what}: expected X,Y,HEADING_DEG (numbers), got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y) and (h is None or math.isfinite(h))):
        raise UserError(f"--{what}: numbers must be finite, got {text!r}")
    if abs(x) > MAX_COORDINATE_M or abs(y) > MAX_COORDINATE_M:   # 1e308 overflowed the cell index
        raise UserError(f"--{what}: X and Y must be within {MAX_COORDINATE_M:g} m of the origin, got {text[:60]!r}")
    return x, y, h


def _dem_of(path: str) -> tuple[Any, Any]:
    """(DEM, None) from ``--dem`` naming a DEM.yaml, or (None, the prepared mission) for a
    mission file (whose ground's DEM the mission's planning loads)."""
    from nkauto.api import is_mission_file, load_dem, load_prepared

    try:
        return load_dem(path), None
    except UserError:
        if not is_mission_file(path):
            raise
    return None, load_prepared(path)   # not a DEM: a mission (its own errors, located)


def _given_weights(text: str | None) -> dict[str, float]:
    """Only the weights ``--weights`` names (parse_weights fills in the defaults)."""
    if not text:
        return {}
    named = {part.split("=", 1)[0].strip() for part in str(text).split(",") if part.strip()}
    from nkauto_planning.tcm import parse_weights

    return {k: v for k, v in parse_weights(text).items() if k in named}


def _missions_planner(prepared: Any, args: Any) -> tuple[Any, str]:
    """(GroundPlanner or None, what it plans on) as the mission's dry run plans on the ground
    (:meth:`~nkauto.api.GroundModelPlanner.on_ground_dem`: its ground DEM, the localisation
    term of its localiser's model, segments validated on a world made from the DEM with the
    mission's rover), with its ``hierarchical_astar`` options; ``--weights`` and
    ``--corridor-margin`` override them. None for a mission that chose another planner."""
    import numpy as np

    from nkauto.api import Build, GroundModelPlanner
    from nkauto_planning import NAME, HierarchicalAStarPlanner
    from nkauto_planning.tour import DemLegPlanner

    mission = prepared.mission
    chosen = mission.plugins.get("planner")
    if chosen != NAME:
        print(f"note: {mission.name} plans with planner '{chosen}'; nkauto plan plans with {NAME} "
              "at its default options", file=sys.stderr)
        return None, ""
    options = dict(prepared.options[NAME])
    options["weights"] = {**dict(options["weights"]), **_given_weights(args.weights)}
    if args.corridor_margin is not None:
        options["corridor_margin"] = args.corridor_margin
    model = None
    name = mission.plugins.get("localiser")
    if name:
        entry = prepared.host.registry("localiser")
        localiser = entry.make(name, Build(name, prepared.options[name], mission, np.random.default_rng(mission.seed)))
        make_model = getattr(localiser, "localisation_model", None)
        model = make_model() if callable(make_model) else None
    part = GroundModelPlanner.on_ground_dem(HierarchicalAStarPlanner(options), mission, model,
                                            validate=not args.no_validate)
    legs = part.legs
    assert isinstance(legs, DemLegPlanner)   # what HierarchicalAStarPlanner.on_terrain makes
    return legs.gp, f"{part.source}, {NAME} options from {mission.name}"


def _pose_or_site(text: str | None, what: str, mission: Any,
                  heading_optional: bool) -> tuple[float, float, float | None]:
    """--start/--goal: X,Y[,HEADING_DEG], or with a mission a site name (its position), and for
    --start by default the mission's rover start."""
    if text is None:
        if mission is None:
            raise UserError(f"--{what} is needed (X,Y,HEADING_DEG) unless --dem is a mission file")
        r = mission.world.rover
        return r.start_position_m[0], r.start_position_m[1], r.start_heading_rad
    if mission is not None and text in mission.sites:
        x, y = mission.sites[text].position_m
        return x, y, (None if heading_optional else 0.0)
    if mission is not None and "," not in text:
        from nkauto.api import did_you_mean

        hint = did_you_mean(text, mission.sites)
        raise UserError(f"--{what}: '{text}' is no site of {mission.name} (sites: {', '.join(mission.sites)}), "
                        "nor X,Y[,HEADING_DEG]" + (f"; {hint}" if hint else ""))
    return parse_pose(text, what, heading_optional=heading_optional)


def cmd_plan(args: Any) -> int:
    from nkauto.api import world_model_from_dem
    from nkauto_planning.planner import GroundPlanner, PlannerOptions
    from nkauto_planning.tcm import TCMConfig, export_rog, parse_weights

    dem, prepared = _dem_of(args.dem)
    mission = prepared.mission if prepared is not None else None
    x, y, heading = _pose_or_site(args.start, "start", mission, heading_optional=False)
    if heading is None:  # "X,Y," leaves it empty
        raise UserError(f"--start: expected X,Y,HEADING_DEG, got {args.start!r}")
    start = (x, y, heading)
    if args.goal is None:
        raise UserError("--goal is needed: X,Y[,HEADING_DEG], or a site name with a mission file")
    goal = _pose_or_site(args.goal, "goal", mission, heading_optional=True)
    margin = args.corridor_margin
    if margin is not None and not 0 <= margin <= MAX_CORRIDOR_MARGIN:   # a 400-digit one overflowed scipy's C long
        raise UserError(f"--corridor-margin must be from 0 to {MAX_CORRIDOR_MARGIN} coarse cells, "
                        f"got {str(margin)[:40]}")
    weights = parse_weights(args.weights)
    planner, source = (None, args.dem) if prepared is None else _missions_planner(prepared, args)
    if planner is None:
        if prepared is not None:   # another planner's mission: its ground's DEM, this planner's defaults
            from nkauto.api import ground_model

            dem, source = ground_model(prepared.mission)
        cfg = TCMConfig(weights=weights)
        opts = PlannerOptions(validate=not args.no_validate, corridor_margin=3 if margin is None else margin)
        world = None if args.no_validate else world_model_from_dem(dem)
        planner = GroundPlanner(dem, cfg, opts, world)
    if mission is not None:   # as the dry run: a start the DEM does not accept moves to the nearest one that it does
        from nkauto_planning.tour import DemLegPlanner

        moved = DemLegPlanner(planner).departure_point(start[0], start[1])
        if moved != (start[0], start[1]):
            print(f"start ({start[0]:.2f}, {start[1]:.2f}) is not a start the DEM accepts: planning from the "
                  f"nearest one, ({moved[0]:.2f}, {moved[1]:.2f})", file=sys.stderr)
            start = (moved[0], moved[1], start[2])
    if args.rog:
        export_rog(planner.tcm, args.rog, args.rog.rsplit(".", 1)[0] + ".yaml")
    res = planner.plan(start, goal, mode="flat" if args.flat else "hierarchical", tether_used_m=args.tether_used)
    if args.plot and (res.ok or res.path_xy is not None):
        from nkauto_planning.plot import plot_plan

        plot_plan(planner.tcm, res, args.plot, planner)
    if not res.ok:
        raise UserError(f"{args.dem}: {res.status}")
    print(f"planned on {source}", file=sys.stderr)
    out = res.to_json()
    out["tcm_build_ms"] = round(planner.tcm.build_s * 1e3, 1)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"status {res.status}  cost {res.cost:.3f}  length {res.length_m:.2f} m  tether {res.tether_m:.2f} m  "
              f"plan {res.plan_ms:.1f} ms (TCM build {planner.tcm.build_s * 1e3:.0f} ms, PSL {res.psl_ms:.1f} ms, "
              f"validation {res.validate_ms:.0f} ms)")
        print(f"{'#':>3} {'from':>18} {'to':>18} {'heading':>8} {'rotate':>8} {'length':>7} {'zone':>7} {'sim':>5}")
        for k, s in enumerate(res.segments, 1):
            sim = "ok" if s.get("validated") else "-"
            print(f"{k:>3} {s['from'][0]:>8.3f},{s['from'][1]:>8.3f} {s['to'][0]:>8.3f},{s['to'][1]:>8.3f} "
                  f"{s['heading_deg']:>8.1f} {s['action']['rotate_deg']:>8.1f} {s['length_m']:>7.3f} "
                  f"{s['zone']:>7} {sim:>5}")
    return 0


def cmd_bench_planner(args: Any) -> int:
    from nkauto_planning.bench import run

    return run(args)


def _png_path(text: str) -> str:
    """A ``.png`` file name (argparse ``type=``: anything else is its one-line error)."""
    import argparse

    if not text.lower().endswith(".png"):
        raise argparse.ArgumentTypeError(f"expected a FILE.png, got {text!r}")
    return text


def add_commands(commands: Commands) -> None:
    p = commands.add("plan", "plan a path segment list on a DEM (hierarchical A*)", cmd_plan)
    p.add_argument("--dem", required=True,
                   help="DEM.yaml (see docs/planning.md), or a mission file: its ground.dem, else its terrain")
    p.add_argument("--start", metavar="X,Y,HEADING_DEG",
                   help="required with a DEM.yaml; with a mission: default the rover's start, or a site name")
    p.add_argument("--goal", metavar="X,Y[,HEADING_DEG]", help="a position, or with a mission a site name")
    p.add_argument("--weights", metavar="NAME=W,...",
                   help="criteria weights: tip, entangle, tether, time, slide, stuck, uncertainty")
    p.add_argument("--json", action="store_true", help="print the PSL as JSON")
    p.add_argument("--plot", metavar="FILE.png", type=_png_path,
                   help="draw the TCM/ROG, corridor, refined path and segments")
    p.add_argument("--rog", metavar="FILE.png", type=_png_path,
                   help="also export the ROG map (PNG, and YAML + .npy beside it)")
    p.add_argument("--flat", action="store_true", help="flat full-resolution search instead of hierarchical")
    p.add_argument("--no-validate", action="store_true", help="skip the simulation of each segment")
    p.add_argument("--corridor-margin", type=int,
                   help="restrain grid margin in coarse cells (default: the mission's option, else 3)")
    p.add_argument("--tether-used", type=float, default=0.0, help="tether already paid out (m)")

    b = commands.add_bench("planner", "hierarchical vs flat A* vs skimage MCP on a 2000x2000 DEM", cmd_bench_planner)
    b.add_argument("--seed", type=int, default=0, help="first seed")
    b.add_argument("--seeds", type=int, default=5, help="number of seeds (median over them)")
    b.add_argument("--size-m", type=float, default=40.0)
    b.add_argument("--resolution", type=float, default=0.02)
    b.add_argument("--rocks", type=int, default=300)
    b.add_argument("--repeats", type=int, default=3, help="timed repeats per query (median)")
    b.add_argument("--no-flat", action="store_true")
    b.add_argument("--no-mcp", action="store_true")
    b.add_argument("--no-ring", action="store_true")
    b.add_argument("--ring-budget", type=float, default=90.0, help="tether budget of the 20-site ring plan (m)")
    b.add_argument("--out", default="out/bench_planner", help="folder for the plots")
    b.add_argument("--save-dem", action="store_true", help="also write the first seed's DEM.yaml (+ .npy) to --out")
