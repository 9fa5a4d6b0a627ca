"""Terrain input for ground planning: a DEM grid plus optional thematic layers.

A :class:`DEM` is a height grid (metres, NaN = unseen) with ``resolution`` (m) and ``origin``
(world x, y of cell (0, 0)); ``heights[j, i]`` lies at x = ox + i*res, y = oy + j*res (the same
convention as the world's heightmap). Optional layers:

- ``soil``: an integer class per cell, indexing ``soil_classes`` (dicts with ``name``,
  ``traction``, ``slip``, ``sinkage_rate``, ``max_sinkage_m``);
- ``keepout``: cells forbidden whatever the terrain (the lander's footprint);
- ``imaging_head``: (x, y, height above the ground there) of the Imaging Head;
- ``tether_anchor`` and ``tether_budget_m``.

Two sources: a ``DEM.yaml`` file (:func:`load_dem`, documented in docs/planning.md) and a mission's
:class:`~nkauto.mission.model.WorldModel` (:func:`dem_from_world`, rocks rasterised as raised
prisms, soil patches as classes, the lander as keep-out).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nkauto import spec
from nkauto.errors import MissionError, UserError
from nkauto.files import load_npy, named_file, read_checked, write_text_atomic
from nkauto.mission.model import SoilPatchModel, TerrainModel, WorldModel
from nkauto.yaml_source import mark_of

SOIL_KEYS = ("traction", "slip", "sinkage_rate", "max_sinkage_m")
DEFAULT_SOIL = {"name": "default", "traction": 0.7, "slip": 0.03, "sinkage_rate": 0.0, "max_sinkage_m": 0.0}


@dataclass
class DEM:
    heights: np.ndarray  # (ny, nx) float, NaN = unseen
    resolution: float
    origin: tuple[float, float]
    soil: np.ndarray | None = None  # (ny, nx) int class index into soil_classes
    soil_classes: list[dict[str, Any]] = field(default_factory=lambda: [dict(DEFAULT_SOIL)])
    keepout: np.ndarray | None = None  # (ny, nx) bool
    imaging_head: tuple[float, float, float] | None = None  # x, y, height above ground
    tether_anchor: tuple[float, float] | None = None
    tether_budget_m: float | None = None
    #: (ny, nx) float: the localiser's expected 95 % fix error at each cell (inf: no fix expected
    #: there), from its localisation model; None: the cost map's own range law
    loc_err_m: np.ndarray | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return self.heights.shape

    @property
    def extent(self) -> tuple[float, float, float, float]:
        ny, nx = self.heights.shape
        ox, oy = self.origin
        return ox, ox + (nx - 1) * self.resolution, oy, oy + (ny - 1) * self.resolution

    def cell(self, x: float, y: float) -> tuple[int, int]:
        """(j, i) of the cell nearest to (x, y) (may lie outside the grid)."""
        return (int(round((y - self.origin[1]) / self.resolution)),
                int(round((x - self.origin[0]) / self.resolution)))

    def inside(self, x: float, y: float) -> bool:
        j, i = self.cell(x, y)
        return 0 <= j < self.heights.shape[0] and 0 <= i < self.heights.shape[1]

    def xy(self, j, i):
        return self.origin[0] + np.asarray(i) * self.resolution, self.origin[1] + np.asarray(j) * self.resolution


def _check_dem(dem: DEM, where: str) -> DEM:
    h = dem.heights
    if h.ndim != 2 or h.shape[0] < 4 or h.shape[1] < 4:
        raise UserError(f"{where}: heights must be a 2-D grid of at least 4x4 cells, got shape {h.shape}")
    if not np.issubdtype(h.dtype, np.floating):
        raise UserError(f"{where}: heights must be floating point, got {h.dtype}")
    if np.isinf(h).any():
        raise UserError(f"{where}: heights contain infinite values (use NaN for unseen cells)")
    if np.isnan(h).all():
        raise UserError(f"{where}: every cell is unseen (NaN)")
    if not (isinstance(dem.resolution, (int, float)) and math.isfinite(dem.resolution) and dem.resolution > 0):
        raise UserError(f"{where}: resolution must be a positive number of metres, got {dem.resolution!r}")
    if dem.soil is not None:
        if dem.soil.shape != h.shape:
            raise UserError(f"{where}: soil layer shape {dem.soil.shape} differs from heights {h.shape}")
        if not np.issubdtype(dem.soil.dtype, np.integer):
            raise UserError(f"{where}: soil layer must hold integer class indices, got {dem.soil.dtype}")
        if dem.soil.min() < 0 or dem.soil.max() >= len(dem.soil_classes):
            raise UserError(f"{where}: soil class index {int(dem.soil.max())} has no entry in soil_classes "
                            f"({len(dem.soil_classes)} given)")
    return dem


SOIL_CLASS_SPEC = spec.Obj({
    "name": spec.Str(default=None),
    "traction": spec.Num(min=0, default=DEFAULT_SOIL["traction"], doc="share of the track force the soil takes"),
    "slip": spec.Num(min=0, max=1, default=DEFAULT_SOIL["slip"]),
    "sinkage_rate": spec.Num(min=0, default=DEFAULT_SOIL["sinkage_rate"]),
    "max_sinkage_m": spec.Num(unit="m", min=0, default=DEFAULT_SOIL["max_sinkage_m"]),
}, doc="one soil class of the soil layer")
DEM_SPEC = spec.Obj({
    "heights": spec.Str(doc="a .npy heightmap beside the file (metres, NaN = unseen)"),
    "resolution": spec.Num(unit="m", min=0.001, max=100.0, doc="cell size"),
    "origin": spec.Vec2(unit="m", min=-1e5, max=1e5, doc="world x, y of cell (0, 0)"),
    "soil": spec.Str(default=None, doc="a .npy of integer soil classes, shaped like heights"),
    "soil_classes": spec.ListOf(SOIL_CLASS_SPEC, min_len=1, default=None, doc="the classes soil indexes"),
    "keepout": spec.Str(default=None, doc="a .npy of cells forbidden whatever the terrain (non-zero)"),
    "imaging_head": spec.Matrix((3,), max_abs=1e5, default=None,
                                doc="x, y of the Imaging Head and its height above the ground"),
    "tether": spec.Obj({"anchor": spec.Vec2(unit="m", min=-1e5, max=1e5),
                        "budget_m": spec.Num(unit="m", gt=0, max=1e5)},
                       required=("anchor", "budget_m"), default=None),
    "description": spec.Str(default=None),
}, required=("heights", "resolution", "origin"), doc="DEM.yaml (docs/planning.md)")


def _layer(d: Any, key: str, base: Path) -> np.ndarray:
    """The 2-D ``.npy`` layer that ``d[key]`` names, relative to ``base``; a missing one is located
    at its entry in DEM.yaml (a damaged one names the .npy file)."""
    return load_npy(named_file(d, key, base, f"{key} file", "the DEM file", "a .npy"), key, ndim=2)


def load_dem(path: str | Path) -> DEM:
    """Read ``DEM.yaml`` (see docs/planning.md); every problem is one line naming the file (with
    line:col for the YAML)."""
    path = Path(path)
    d = read_checked(path, DEM_SPEC, "DEM file")
    base = path.parent
    heights = _layer(d, "heights", base)
    with np.errstate(all="ignore"):   # non-finite heights are reported by _check_dem, not warned of
        dem = DEM(np.asarray(heights, dtype=np.float64) if heights.dtype.kind in "fiu" else heights,
                  d["resolution"], tuple(d["origin"]))
    if d["soil"] is not None:
        if d["soil_classes"] is None:
            raise MissionError("a soil layer needs soil_classes, a list of soil property mappings", mark_of(d, "soil"))
        dem.soil = _layer(d, "soil", base)
        dem.soil_classes = [{**DEFAULT_SOIL, **{key: v for key, v in c.items() if v is not None},
                             "name": c["name"] or f"class{k}"} for k, c in enumerate(d["soil_classes"])]
    if d["keepout"] is not None:
        dem.keepout = _layer(d, "keepout", base).astype(bool)
        if dem.keepout.shape != dem.heights.shape:
            raise UserError(f"{path}: keepout shape {dem.keepout.shape} differs from heights {dem.heights.shape}")
    if d["imaging_head"] is not None:
        hx, hy, hh = (float(v) for v in d["imaging_head"])
        dem.imaging_head = (hx, hy, hh)
    if d["tether"] is not None:
        ax, ay = d["tether"]["anchor"]
        dem.tether_anchor = (float(ax), float(ay))
        dem.tether_budget_m = float(d["tether"]["budget_m"])
    return _check_dem(dem, str(path))


def save_dem(dem: DEM, path: str | Path) -> Path:
    """Write ``path`` (DEM.yaml) and its .npy layers beside it (each file atomically, the YAML
    that names the layers last)."""
    import yaml

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    stem = path.stem
    np.save(path.with_name(f"{stem}_heights.npy"), dem.heights)
    doc: dict[str, Any] = {"heights": f"{stem}_heights.npy", "resolution": float(dem.resolution),
                           "origin": [float(v) for v in dem.origin]}
    if dem.soil is not None:
        np.save(path.with_name(f"{stem}_soil.npy"), dem.soil.astype(np.int16))
        doc["soil"] = f"{stem}_soil.npy"
        doc["soil_classes"] = [dict(c) for c in dem.soil_classes]
    if dem.keepout is not None:
        np.save(path.with_name(f"{stem}_keepout.npy"), dem.keepout.astype(np.uint8))
        doc["keepout"] = f"{stem}_keepout.npy"
    if dem.imaging_head is not None:
        doc["imaging_head"] = [float(v) for v in dem.imaging_head]
    if dem.tether_anchor is not None and dem.tether_budget_m is not None:
        doc["tether"] = {"anchor": [float(v) for v in dem.tether_anchor], "budget_m": float(dem.tether_budget_m)}
    write_text_atomic(path, yaml.safe_dump(doc, sort_keys=False))
    return path


# -- rasterisation --------------------------------------------------------------------------------
def _poly_mask(poly: np.ndarray, dem: DEM) -> tuple[slice, slice, np.ndarray] | None:
    """Cells of ``dem`` whose centre lies inside polygon ``poly`` (even-odd), on its bounding box."""
    from matplotlib.path import Path as MPath

    res = dem.resolution
    ox, oy = dem.origin
    ny, nx = dem.heights.shape
    x0, y0 = poly.min(axis=0)
    x1, y1 = poly.max(axis=0)
    i0 = max(0, int(math.floor((x0 - ox) / res)))
    i1 = min(nx - 1, int(math.ceil((x1 - ox) / res)))
    j0 = max(0, int(math.floor((y0 - oy) / res)))
    j1 = min(ny - 1, int(math.ceil((y1 - oy) / res)))
    if i1 < i0 or j1 < j0:
        return None
    ii, jj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1))
    pts = np.column_stack([ox + ii.ravel() * res, oy + jj.ravel() * res])
    inside = MPath(poly).contains_points(pts).reshape(ii.shape)
    return slice(j0, j1 + 1), slice(i0, i1 + 1), inside


def soil_dict(s: SoilPatchModel) -> dict[str, Any]:
    return {"name": s.name, "traction": float(s.traction), "slip": float(s.slip),
            "sinkage_rate": float(s.sinkage_rate), "max_sinkage_m": float(s.max_sinkage_m)}


def dem_from_world(world: WorldModel, resolution: float | None = None) -> DEM:
    """The ground's view of a mission world: terrain resampled to ``resolution`` (default: the
    terrain's, but at most 5 cm), rocks raised as prisms of their height, soil patches as classes,
    the lander as keep-out, the Imaging Head on the lander and the tether anchor and budget."""
    from scipy import ndimage

    t = world.terrain
    src = np.asarray(t.heights, dtype=np.float64)
    res = float(resolution or min(t.resolution_m, 0.05))
    ny0, nx0 = src.shape
    nx = int(math.floor((nx0 - 1) * t.resolution_m / res + 1e-9)) + 1
    ny = int(math.floor((ny0 - 1) * t.resolution_m / res + 1e-9)) + 1
    if abs(res - t.resolution_m) < 1e-12:
        heights = src.copy()
    else:
        fj = np.arange(ny) * (res / t.resolution_m)
        fi = np.arange(nx) * (res / t.resolution_m)
        heights = ndimage.map_coordinates(src, np.meshgrid(fj, fi, indexing="ij"), order=1, mode="nearest")
    dem = DEM(heights, res, (float(t.origin_m[0]), float(t.origin_m[1])))
    for rock in world.rocks:
        hit = _poly_mask(np.asarray(rock.polygon_m, dtype=np.float64), dem)
        if hit is None:
            continue
        sj, si, inside = hit
        if not inside.any():  # a rock smaller than a cell: mark its centre cell
            cx, cy = np.asarray(rock.polygon_m).mean(axis=0)
            j, i = dem.cell(cx, cy)
            if 0 <= j < ny and 0 <= i < nx:
                heights[j, i] += rock.height_m
            continue
        block = heights[sj, si]
        base = float(np.min(block[inside]))
        block[inside] = np.maximum(block[inside], base + rock.height_m)
    classes = [soil_dict(world.default_soil)]
    soil = np.zeros((ny, nx), dtype=np.int16)
    for s in world.soils:
        poly = np.asarray(s.polygon_m, dtype=np.float64)
        if poly.ndim != 2 or len(poly) < 3:
            continue
        classes.append(soil_dict(s))
        hit = _poly_mask(poly, dem)
        if hit is not None:
            sj, si, inside = hit
            soil[sj, si][inside] = len(classes) - 1
    dem.soil, dem.soil_classes = soil, classes
    lx, ly = world.lander.position_m
    jj, ii = np.ogrid[0:ny, 0:nx]
    dem.keepout = np.hypot(dem.origin[0] + ii * res - lx, dem.origin[1] + jj * res - ly) <= world.lander.radius_m
    dem.imaging_head = (float(lx), float(ly), float(world.imaging_head_height_m))
    ax, ay = world.lander.tether_anchor_m
    dem.tether_anchor = (float(ax), float(ay))
    dem.tether_budget_m = float(world.tether_budget_m)
    return dem


def _rectangles(mask: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Cover a boolean grid with rectangles (j0, j1, i0, i1), runs per row merged down columns."""
    rects: list[list[int]] = []
    open_runs: dict[tuple[int, int], list[int]] = {}
    for j in range(mask.shape[0]):
        row = np.concatenate([[0], mask[j].astype(np.int8), [0]])
        d = np.diff(row)
        starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
        now = {}
        for a, b in zip(starts.tolist(), ends.tolist()):
            r = open_runs.get((a, b))
            if r is not None:
                r[1] = j
            else:
                r = [j, j, a, b - 1]
                rects.append(r)
            now[(a, b)] = r
        open_runs = now
    return [(r[0], r[1], r[2], r[3]) for r in rects]


def fill_unseen(heights: np.ndarray) -> np.ndarray:
    """``heights`` with every unseen (NaN) cell given the height of its nearest seen cell (the
    array itself when none is unseen): what the cost map, the viewshed and the validation world
    need, which cannot take NaN."""
    from scipy import ndimage

    unseen = np.isnan(heights)
    if not unseen.any():
        return heights
    idx = ndimage.distance_transform_edt(unseen, return_distances=False, return_indices=True)
    return heights[tuple(idx)]


def world_model_from_dem(dem: DEM, rover=None, block_m: float = 0.1) -> WorldModel:
    """A simulation world for validating PSL segments on a DEM-only terrain: heights (unseen cells
    filled from their nearest seen neighbour) as the terrain, soil classes as rectangular patches
    (at ``block_m``), the keep-out as a lander disc, no separate rocks (they are in the heights)."""
    from nkauto.mission.model import LanderModel, RoverModel

    h = fill_unseen(dem.heights)
    terrain = TerrainModel(np.ascontiguousarray(h, dtype=np.float64), dem.resolution, dem.origin)
    c0 = dem.soil_classes[0]
    default = SoilPatchModel("default", np.zeros((0, 2)), c0["traction"], c0["slip"], c0["sinkage_rate"],
                             c0["max_sinkage_m"])
    soils = []
    if dem.soil is not None and dem.soil.max() > 0:
        f = max(1, int(round(block_m / dem.resolution)))
        ny, nx = dem.soil.shape
        for k in range(1, len(dem.soil_classes)):
            m = dem.soil == k
            if not m.any():
                continue
            pad = np.zeros((-(-ny // f) * f, -(-nx // f) * f), dtype=bool)
            pad[:ny, :nx] = m
            coarse = pad.reshape(pad.shape[0] // f, f, pad.shape[1] // f, f).mean(axis=(1, 3)) >= 0.5
            c = dem.soil_classes[k]
            for j0, j1, i0, i1 in _rectangles(coarse):
                x0 = dem.origin[0] + (i0 * f - 0.5) * dem.resolution
                x1 = dem.origin[0] + ((i1 + 1) * f - 0.5) * dem.resolution
                y0 = dem.origin[1] + (j0 * f - 0.5) * dem.resolution
                y1 = dem.origin[1] + ((j1 + 1) * f - 0.5) * dem.resolution
                poly = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
                soils.append(SoilPatchModel(c["name"], poly, c["traction"], c["slip"], c["sinkage_rate"],
                                            c["max_sinkage_m"]))
    if dem.keepout is not None and dem.keepout.any():
        jj, ii = np.nonzero(dem.keepout)
        xs, ys = dem.xy(jj, ii)
        cx, cy = float(xs.mean()), float(ys.mean())
        radius = float(np.sqrt(dem.keepout.sum() / math.pi)) * dem.resolution
    else:
        x0, x1, y0, y1 = dem.extent
        cx, cy, radius = x0 - 5.0, y0 - 5.0, 0.1  # no lander on this terrain: one far off the grid
    head = dem.imaging_head or (cx, cy, 1.5)
    anchor = dem.tether_anchor or (cx + radius, cy)
    lander = LanderModel((cx, cy), max(radius, 0.05), (float(anchor[0]), float(anchor[1])))
    rover = rover or RoverModel(start_position_m=(0.0, 0.0), start_heading_rad=0.0)
    return WorldModel(terrain=terrain, default_soil=default, soils=soils, rocks=[], lander=lander,
                      imaging_head_height_m=float(head[2]), rover=rover,
                      tether_budget_m=float(dem.tether_budget_m or 1e4))


def with_rover_start(world: WorldModel, x: float, y: float, heading: float, tether_budget_m: float) -> WorldModel:
    """A copy of ``world`` with the rover starting at (x, y, heading) and the given tether budget."""
    rover = dataclasses.replace(world.rover, start_position_m=(float(x), float(y)), start_heading_rad=float(heading))
    return dataclasses.replace(world, rover=rover, tether_budget_m=float(tether_budget_m))
