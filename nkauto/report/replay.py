"""What a dry run records for its replay (``nkauto replay``): the tree's outline, the map and
the plans, stored in the telemetry's ``meta`` table.
"""
from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from nkauto.report.tree_render import node_kind, node_list, node_paths

__all__ = ["tree_outline", "map_outline", "plans_outline"]


# -- what the dry run records for a replay ---------------------------------------------------
def tree_outline(root: Any) -> list[list[Any]]:
    """``[[path, name, kind, level, nk_kind], ...]`` of every node in pre-order (``meta.tree``)."""
    paths = node_paths(root)
    return [[paths[id(n)], str(n.name), node_kind(n), getattr(n, "nk_level", None) or None,
             getattr(n, "nk_kind", None) or None] for n in node_list(root)]


def _xy(points: Any) -> list[list[float]]:
    return [[round(float(p[0]), 4), round(float(p[1]), 4)] for p in points]


def map_outline(mission: Any) -> dict[str, Any]:
    """The map a replay draws under the track (``meta.map``): terrain extent (cell centres),
    lander, tether anchor, sites, rocks, soil patches and the rover's footprint and start."""
    w = mission.world
    terrain = w.terrain
    ny, nx = np.shape(terrain.heights)[:2]
    res = float(terrain.resolution_m)
    x0, y0 = (float(v) for v in (terrain.origin_m or (0.0, 0.0)))
    rover = w.rover
    out: dict[str, Any] = {
        "extent": [x0, x0 + (nx - 1) * res, y0, y0 + (ny - 1) * res],
        "lander": [*map(float, w.lander.position_m), float(w.lander.radius_m)],
        "anchor": _xy([w.lander.tether_anchor_m])[0] if getattr(w.lander, "tether_anchor_m", None) else None,
        "sites": {str(name): _xy([s.position_m])[0] for name, s in mission.sites.items()},
        "rocks": [_xy(r.polygon_m) for r in getattr(w, "rocks", ())],
        "soils": [[str(getattr(p, "name", "")), _xy(p.polygon_m)] for p in getattr(w, "soils", ())],
        "rover": {"length_m": float(getattr(rover, "length_m", 0.3)), "width_m": float(getattr(rover, "width_m", 0.2)),
                  "start": _xy([rover.start_position_m])[0] if getattr(rover, "start_position_m", None) else None},
    }
    return out


def plans_outline(plans: Iterable[Any]) -> list[list[list[float]]]:
    """Each plan's waypoints as ``[[x, y], ...]`` (``meta.plans``, written when the run ends)."""
    return [_xy([p[:2] for p in getattr(plan, "waypoints", ())]) for plan in plans]
