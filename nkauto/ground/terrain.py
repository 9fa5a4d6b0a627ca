"""The ground's terrain front end: a terrain model from the plugin registry, and what the ground
knows of the terrain besides the images.

The terrain models themselves (stereo matching, the DEM builders) are plugins
(:class:`nkauto.api.TerrainModel`, built-in plugin ``nkauto_terrain``).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from nkauto.contract.build import Build
from nkauto.errors import UserError
from nkauto.host.host import PluginHost
from nkauto.mission.model import WorldModel
from nkauto.terrain.dem import DEM

#: what the ground uses when a mission or a command names no terrain model
DEFAULT_TERRAIN_MODEL = "seed_ncc_dp"


def terrain_model(host: PluginHost, method: str, options: dict[str, Any] | None = None) -> Any:
    """The terrain model ``method`` of the registry, built with ``options`` (its option overrides);
    a UserError naming the known ones when there is none of that name."""
    reg = host.registry("terrain model")
    if method not in reg:
        known = ", ".join(reg.names()) or "none installed"
        raise UserError(f"unknown terrain model {method!r} (known: {known})")
    return reg.make(method, Build(method, dict(options or {})))


def complete_dem(dem: DEM, world: WorldModel) -> DEM:
    """What the ground knows besides the images: the lander (keep-out), the Imaging Head on it,
    the tether anchor and budget. Changes ``dem`` in place and returns it."""
    lx, ly = world.lander.position_m
    ny, nx = dem.shape
    jj, ii = np.ogrid[0:ny, 0:nx]
    dem.keepout = np.hypot(dem.origin[0] + ii * dem.resolution - lx,
                           dem.origin[1] + jj * dem.resolution - ly) <= world.lander.radius_m
    if dem.imaging_head is None:
        dem.imaging_head = (float(lx), float(ly), float(world.imaging_head_height_m))
    ax, ay = world.lander.tether_anchor_m
    dem.tether_anchor = (float(ax), float(ay))
    dem.tether_budget_m = float(world.tether_budget_m)
    return dem
