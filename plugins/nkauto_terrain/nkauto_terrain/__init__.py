"""nkauto built-in plugin: the ground's terrain models (stereo panorama -> DEM).

- ``seed_ncc_dp``: the seed's method (§4): NCC along scan lines with dynamic programming (ordering
  constraint), both directions, bidirectional uniqueness, occlusions, quadratic sub-pixel fit;
  then the regular-grid DEM by vertical lines and their shadows, views fused near boundaries.
- ``sgbm``: OpenCV's StereoSGBM, its disparities reprojected to 3-D points and gridded.

Factory contract (docs/terrain.md): ``factory(options: dict) -> model`` where ``options`` holds the
``TerrainOptions`` fields to override and ``model.build(panorama, rig, ptu, resolution_m,
progress=None, extent=None) -> TerrainResult``.
"""
from __future__ import annotations

from nkauto.api import SeedTerrainModel, SgbmGridTerrainModel, hookimpl, terrain_options


@hookimpl
def nkauto_register_terrain_models(registry):
    def seed(options=None):
        return SeedTerrainModel(terrain_options(options))

    def sgbm(options=None):
        return SgbmGridTerrainModel(terrain_options(options))

    registry.add(SeedTerrainModel.name, seed,
                 doc="the seed's NCC + dynamic-programming matcher and vertical-line regular DEM (unseen cells "
                     "where no shadow intersection exists)")
    registry.add(SgbmGridTerrainModel.name, sgbm,
                 doc="OpenCV StereoSGBM disparities reprojected to 3-D points and gridded (mean per cell)")
