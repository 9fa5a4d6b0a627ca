"""The ground's planning front end: the planner plugin on the terrain model the ground has.

A planner that is also a :class:`nkauto.api.TerrainPlanner` plans on a DEM (with its unseen
cells); the ground front ends (operations, the Mission Interface, ``nkauto terrain --rog``) use the
mission's planner when it is one, else the built-in ``hierarchical_astar``.
"""
from __future__ import annotations

from typing import Any

from nkauto.contract.build import Build
from nkauto.contract.roles import TerrainPlanner
from nkauto.errors import UserError
from nkauto.host.host import PluginHost
from nkauto.spec import check_args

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
