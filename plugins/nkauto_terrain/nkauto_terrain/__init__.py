"""nkauto built-in plugin: the ground's terrain models (stereo panorama -> DEM).

- ``seed_ncc_dp``: the seed's method (§4): NCC along scan lines with dynamic programming (ordering
  constraint), both directions, bidirectional uniqueness, occlusions, quadratic sub-pixel fit;
  then the regular-grid DEM by vertical lines and their shadows, views fused near boundaries.
- ``sgbm``: OpenCV's StereoSGBM, its disparities reprojected to 3-D points and gridded.

Everything of them lives here: rectification (:mod:`.rectify`), the matchers
(:mod:`.stereo_match`), the DEM builders (:mod:`.models`) and ``nkauto bench terrain``
(:mod:`.bench`). The factory takes the option overrides in ``Build.options`` (the
``TerrainOptions`` / ``MatchOptions`` / ``DEMOptions`` field names; an unknown name is a
UserError), and ``model.build(panorama, rig, ptu, resolution_m, progress=None, extent=None)``
returns a :class:`nkauto.api.TerrainResult`.
"""
from __future__ import annotations

import argparse

from nkauto.api import Build, Commands, Registrar, hookimpl
from nkauto_terrain.models import (
    SeedTerrainModel,
    SgbmGridTerrainModel,
    terrain_options,
)

NKAUTO_API = "1.0"


def make_seed(build: Build) -> SeedTerrainModel:
    return SeedTerrainModel(terrain_options(dict(build.options)))


def make_sgbm(build: Build) -> SgbmGridTerrainModel:
    return SgbmGridTerrainModel(terrain_options(dict(build.options)))


@hookimpl
def nkauto_register_terrain_models(registry: Registrar) -> None:
    registry.add(SeedTerrainModel.name, make_seed,
                 doc="the seed's NCC + dynamic-programming matcher and vertical-line regular DEM (unseen cells "
                     "where no shadow intersection exists)")
    registry.add(SgbmGridTerrainModel.name, make_sgbm,
                 doc="OpenCV StereoSGBM disparities reprojected to 3-D points and gridded (mean per cell)")


def _bench(args: argparse.Namespace) -> int:
    from nkauto_terrain.bench import run

    return run(args)


@hookimpl
def nkauto_add_commands(commands: Commands) -> None:
    b = commands.add_bench("terrain", "disparity and DEM accuracy: seed NCC+DP vs StereoBM/SGBM", _bench)
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--rings", type=int, default=2)
    b.add_argument("--segments", type=int, default=3)
    b.add_argument("--resolution", type=float, default=0.02, help="DEM cell size (m)")
    b.add_argument("--out", default="out/bench_terrain", help="folder for the plots")
