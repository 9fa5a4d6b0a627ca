"""``nkauto terrain``: stereo panorama -> DEM.yaml, mesh, ROG map.

The method is a "terrain model" from the plugin host's registry (built-in plugin
``nkauto_terrain``: ``seed_ncc_dp``, ``sgbm``); bad input raises :class:`~nkauto.errors.UserError`
(one line, exit status 2). Every output is written atomically.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

from nkauto.contract.roles import Commands
from nkauto.errors import UserError
from nkauto.files import StagingDir
from nkauto.ground.terrain import DEFAULT_TERRAIN_MODEL as DEFAULT_METHOD


def _progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def parse_options(items: list[str] | None) -> dict[str, Any]:
    """``KEY=VALUE`` pairs (VALUE a number, or numbers separated by commas)."""
    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise UserError(f"--option: expected KEY=VALUE, got {item!r}")
        key, value = item.split("=", 1)
        try:
            nums = [float(v) for v in value.split(",")]
        except ValueError:
            raise UserError(f"--option {key}: expected a number or numbers separated by commas, "
                            f"got {value!r}") from None
        if not all(math.isfinite(v) for v in nums):
            raise UserError(f"--option {key}: numbers must be finite, got {value!r}")
        nums = [int(v) if v == int(v) and "." not in value else v for v in nums]
        out[key.strip()] = nums[0] if len(nums) == 1 else nums
    return out


def parse_extent(text: str | None):
    if not text:
        return None
    try:
        v = [float(p) for p in text.split(",")]
    except ValueError:
        v = []
    if len(v) != 4 or not all(math.isfinite(x) for x in v) or v[2] <= v[0] or v[3] <= v[1]:
        raise UserError(f"--extent: expected X0,Y0,X1,Y1 in metres with X1 > X0 and Y1 > Y0, got {text!r}")
    return tuple(v)


def head_calibration(pano, calibration: str | None):
    """(rig, ptu, note): ``--calibration FILE``, else PANO/calibration.yaml, else the nominal head."""
    from nkauto.camera.panorama import load_calibration

    if calibration:
        if not Path(calibration).is_file():
            raise UserError(f"{calibration}: no such calibration file")
        rig, ptu = load_calibration(calibration)
        return rig, ptu, f"calibration {calibration}"
    own = Path(pano.path or ".") / "calibration.yaml"
    if own.is_file():
        rig, ptu = load_calibration(own)
        return rig, ptu, f"calibration {own}"
    return pano.rig, pano.ptu, (f"no calibration.yaml in {pano.path}: using the NOMINAL rig and PTU "
                                "(run `nkauto calibrate` first for an accurate DEM)")


def save_dem_atomic(dem: Any, path: Path) -> Path:
    """``save_dem`` staged beside ``path``, then each file moved into place (the .npy layers
    first, the YAML that names them last)."""
    from nkauto.terrain.dem import save_dem

    path = Path(path)
    with StagingDir(path.parent, within=path.parent, prefix=path.name) as stage:
        save_dem(dem, stage.path(path.name))
    return path


def export_rog_atomic(dem: Any, png: Path) -> dict[str, int]:
    """The zone map (ROG: PNG, and YAML + .npy beside it) of ``dem`` by the terrain planner with
    nominal rover limits, written atomically."""
    from nkauto.ground.planning import terrain_planner
    from nkauto.host import create_host

    png = Path(png)
    if png.suffix.lower() != ".png":
        raise UserError(f"{png}: the ROG map must be a .png file")
    legs = terrain_planner(create_host()).on_terrain(dem, None, validate=False)
    with StagingDir(png.parent, within=png.parent, prefix=png.name) as stage:
        legs.export_zones(str(stage.path(png.name)), str(stage.path(png.stem + ".yaml")))
    return legs.zone_counts()


def cmd_terrain(args: Any) -> int:
    import numpy as np

    from nkauto.camera.panorama import load_panorama
    from nkauto.ground.terrain import terrain_model
    from nkauto.host import create_host
    from nkauto.terrain.mesh import write_mesh

    if not (math.isfinite(args.resolution) and args.resolution > 0):
        raise UserError(f"--resolution must be a positive number of metres, got {args.resolution}")
    out = Path(args.output)
    if out.suffix.lower() not in (".yaml", ".yml"):
        raise UserError(f"{out}: the DEM must be written to a .yaml file (DEM.yaml)")
    if args.mesh and Path(args.mesh).suffix.lower() not in (".ply", ".obj"):
        raise UserError(f"{args.mesh}: the mesh must be a .ply or an .obj file")
    if args.rog and Path(args.rog).suffix.lower() != ".png":
        raise UserError(f"{args.rog}: the ROG map must be a .png file")
    extent = parse_extent(args.extent)
    model = terrain_model(create_host(), args.method, parse_options(args.option))
    pano = load_panorama(args.panorama)
    rig, ptu, note = head_calibration(pano, args.calibration)
    H, W = pano.views[0].left.shape
    if tuple(rig.image_size) != (W, H):
        raise UserError(f"{note.split(' ', 1)[-1]}: the calibrated rig is {rig.image_size[0]}x{rig.image_size[1]} px, "
                        f"the panorama's images {W}x{H}")
    progress = None if args.quiet else _progress
    if progress:
        progress(note)
    res = model.build(pano, rig, ptu, args.resolution, progress=progress, extent=extent)
    dem = res.dem
    if not np.isfinite(dem.heights).any():
        raise UserError(f"{args.panorama}: no terrain could be reconstructed (no cell seen)")
    save_dem_atomic(dem, out)
    seen = np.isfinite(dem.heights)
    x0, x1, y0, y1 = dem.extent
    print(f"{out}: {dem.shape[1]} x {dem.shape[0]} cells at {dem.resolution:g} m over x {x0:.2f}..{x1:.2f}, "
          f"y {y0:.2f}..{y1:.2f} m; seen {seen.mean() * 100:.1f} % (unseen = NaN); heights "
          f"{np.nanmin(dem.heights):.3f}..{np.nanmax(dem.heights):.3f} m; method {res.method}, "
          f"{res.timings['total_s']:.1f} s (match {res.timings['match_s']:.1f} s, DEM {res.timings['dem_s']:.1f} s)")
    if args.mesh:
        nv, nf = write_mesh(args.mesh, dem.heights, dem.origin, dem.resolution, res.texture)
        print(f"{args.mesh}: {nv} vertices, {nf} triangles")
    if args.rog:
        counts = export_rog_atomic(dem, Path(args.rog))
        print(f"{args.rog}: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    return 0


def add_commands(commands: Commands) -> None:
    p = commands.add("terrain", "build the DEM (DEM.yaml), mesh and ROG map from a stereo panorama", cmd_terrain)
    p.add_argument("panorama", metavar="PANORAMA_DIR", help="panorama folder (panorama.yaml, images)")
    p.add_argument("--resolution", type=float, default=0.02, help="DEM cell size in metres (default 0.02)")
    p.add_argument("-o", "--output", required=True, metavar="DEM.yaml", help="DEM file (heights .npy beside it)")
    p.add_argument("--method", default=DEFAULT_METHOD,
                   help=f"terrain model from the plugins (default {DEFAULT_METHOD}; see `nkauto plugins`)")
    p.add_argument("--calibration", metavar="FILE",
                   help="calibrated head (default: PANORAMA_DIR/calibration.yaml, else the nominal head)")
    p.add_argument("--extent", metavar="X0,Y0,X1,Y1", help="DEM area in metres (default: what the views see)")
    p.add_argument("--mesh", metavar="FILE.ply|FILE.obj", help="also write the textured triangulated mesh")
    p.add_argument("--rog", metavar="FILE.png", help="also write the red-orange-green map (YAML + .npy beside it)")
    p.add_argument("--option", action="append", metavar="KEY=VALUE",
                   help="terrain model option, e.g. window=15,3 or jump_px=2 (see docs/terrain.md)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
