"""Travel cost map (TCM) and the Red-Orange-Green (ROG) map, from a :class:`~.dem.DEM`.

Per cell (all vectorised numpy / scipy.ndimage):

- **slope** of the terrain smoothed over the rover's footprint (the plane it rests on);
- **step**: the largest height jump to a neighbouring cell, less what the slope explains;
- **relief**: the height above the local ground (the median over twice the rover's length): red
  above the cab's clearance (the cab would sit on it), so that a rock the DEM smoothed into a
  mound still counts as an obstacle;
- **range** from the Imaging Head, the expected **localisation error** there (the localiser's
  own model when the DEM carries it, ``DEM.loc_err_m``: red where it expects no fix; else
  ``loc_err_k * range**2``, the stereo error law) and **occlusion**: cells whose terrain lies
  below the line of sight from the head (shadowed by rocks or ridges), by a polar viewshed;
- **unseen** cells (NaN in the DEM);
- **soil** properties from the thematic layer (traction, slip, sinkage).

Criteria (dimensionless terms per metre travelled, each with a weight, see :data:`WEIGHT_NAMES`):
``tip`` (slope and steps against the rover's limits), ``entangle`` (nearness of tall obstacles a
tether can wrap around; the laid tether is added per query), ``tether`` (1 per metre of tether
paid out), ``time`` (1/(1 - slip) per metre), ``slide`` (slope against traction), ``stuck``
(slip x sinkage of loose soil) and ``uncertainty`` (range and occlusion). ``cost`` is
``floor + sum(w * term)``, infinite where the rover's centre may not be.

ROG classes (:data:`GREEN`, :data:`ORANGE`, :data:`RED`, :data:`UNSEEN`) are for the rover's centre:
red within ``half width + safety margin + localisation error`` of a forbidden cell (slope over
the limit, a step taller than the tracks climb, keep-out) or of unseen ground; orange where a slope,
step, loose soil, occlusion or an obstacle within half a rover length makes it risky.
"""
from __future__ import annotations

import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from nkauto.api import DEM, UserError, fill_unseen, hidden_from_head, load_npy, read_checked, spec

GREEN, ORANGE, RED, UNSEEN = 0, 1, 2, 3
ROG_NAMES = {GREEN: "green", ORANGE: "orange", RED: "red", UNSEEN: "unseen"}
WEIGHT_NAMES = ("tip", "entangle", "tether", "time", "slide", "stuck", "uncertainty")
DEFAULT_WEIGHTS = {"tip": 1.0, "entangle": 0.5, "tether": 0.5, "time": 0.5, "slide": 1.0, "stuck": 3.0,
                   "uncertainty": 0.5}


def parse_weights(text: str | dict | None) -> dict[str, float]:
    """``"tip=2,time=0.5"`` (or a mapping) over the defaults; unknown names raise UserError."""
    w = dict(DEFAULT_WEIGHTS)
    if not text:
        return w
    items: Iterable[Sequence[Any]] = text.items() if isinstance(text, dict) else (
        (p.split("=", 1) if "=" in p else (p, None)) for p in str(text).split(",") if p.strip())
    for name, value in items:
        name = str(name).strip()
        if name not in w:
            raise UserError(f"unknown weight {name!r} (known: {', '.join(WEIGHT_NAMES)})")
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise UserError(f"weight {name}: expected NAME=NUMBER, got {value!r}") from None
        if not (math.isfinite(v) and v >= 0):
            raise UserError(f"weight {name} must be a number >= 0, got {value!r}")
        w[name] = v
    return w


@dataclass
class TCMConfig:
    """The rover's limits and dimensions and the cost weights (SI units)."""

    length_m: float = 0.25
    width_m: float = 0.16
    clearance_m: float = 0.03
    obstacle_height_m: float = 0.08
    max_slope_deg: float = 25.0
    risky_slope_deg: float = 15.0
    safety_margin_m: float = 0.02
    loc_err_k: float = 4.5e-4  # localisation error (m) = k * range^2 (seed Table: 25 mm at 7.5 m)
    loc_err_max_m: float = 0.3
    occlusion_tol_m: float = 0.01  # terrain this far below the line of sight counts as shadowed
    stuck_red: float = 4.0  # a stuck term this high (very loose soil) is forbidden
    weights: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_WEIGHTS))

    @classmethod
    def from_rover(cls, rover: Any, **overrides: Any) -> TCMConfig:
        """Limits from a :class:`~nkauto.mission.model.RoverModel` (tip limit taken as slope limit
        with a 10 degree margin)."""
        kw = dict(length_m=rover.length_m, width_m=rover.width_m, clearance_m=rover.clearance_m,
                  obstacle_height_m=rover.obstacle_height_m, max_slope_deg=math.degrees(rover.max_drive_slope_rad))
        kw.update({k: v for k, v in overrides.items() if k in {f.name for f in fields(cls)}})
        return cls(**kw)


@dataclass
class TCM:
    dem: DEM
    config: TCMConfig
    slope_deg: np.ndarray
    step_m: np.ndarray
    range_m: np.ndarray
    loc_err_m: np.ndarray
    occluded: np.ndarray
    unseen: np.ndarray
    obstacle_dist_m: np.ndarray
    terms: dict[str, np.ndarray]
    cost: np.ndarray  # float64 per metre, inf = forbidden for the rover centre
    rog: np.ndarray  # uint8 classes
    raw_red: np.ndarray  # forbidden cells before inflation
    cost_floor: float
    build_s: float = 0.0

    @property
    def resolution(self) -> float:
        return self.dem.resolution

    def zone_at(self, x: float, y: float) -> int:
        j, i = self.dem.cell(x, y)
        if not (0 <= j < self.rog.shape[0] and 0 <= i < self.rog.shape[1]):
            return UNSEEN
        return int(self.rog[j, i])

    def counts(self) -> dict[str, int]:
        return {ROG_NAMES[k]: int(np.count_nonzero(self.rog == k)) for k in ROG_NAMES}


def viewshed(h: np.ndarray, res: float, origin: tuple[float, float], head: tuple[float, float, float],
             tol_m: float = 0.01) -> np.ndarray:
    """Boolean map of cells shadowed from the Imaging Head (x, y, height above the ground there):
    terrain more than ``tol_m`` below the highest line of sight towards it
    (:func:`nkauto.api.hidden_from_head`, a polar sweep)."""
    return hidden_from_head(h, res, origin, head, target_height_m=tol_m)


def build_tcm(dem: DEM, config: TCMConfig | None = None, head: tuple[float, float, float] | None = None) -> TCM:
    """Compute every layer, the weighted cost and the ROG classes of ``dem``."""
    from scipy import ndimage

    t0 = time.perf_counter()
    cfg = config or TCMConfig()
    w = {k: float(cfg.weights.get(k, 0.0)) for k in WEIGHT_NAMES}
    res = dem.resolution
    ny, nx = dem.shape
    unseen = np.isnan(dem.heights)
    h = fill_unseen(np.asarray(dem.heights, dtype=np.float64))

    # slope of the plane under the footprint
    k_fp = max(3, int(round(cfg.length_m / res)) | 1)
    hs = ndimage.uniform_filter(h, size=k_fp, mode="nearest")
    gy, gx = np.gradient(hs, res)
    tan_slope = np.hypot(gx, gy)
    slope_deg = np.degrees(np.arctan(tan_slope))
    # steps: the largest height jump to a 4-neighbour, less what a slope (capped at the limit) explains
    d_x = np.abs(np.diff(h, axis=1))
    d_y = np.abs(np.diff(h, axis=0))
    jump = np.zeros_like(h)
    jump[:, :-1] = d_x
    jump[:, 1:] = np.maximum(jump[:, 1:], d_x)
    jump[:-1, :] = np.maximum(jump[:-1, :], d_y)
    jump[1:, :] = np.maximum(jump[1:, :], d_y)
    step = np.maximum(0.0, jump - np.minimum(tan_slope, math.tan(math.radians(cfg.max_slope_deg))) * res)
    # relief: height above the local ground (the median over twice the rover's length). Under the
    # rover's centre a bump higher than the cab's clearance puts the cab on it (red); and a rock
    # that stereo smeared into a smooth mound (a 20 cm rock at 10 m comes out as a 10 cm bump
    # 30 cm across, no step in it) still stands out of the ground round it
    k_rel = max(3, int(round(2.0 * cfg.length_m / res)) | 1)
    relief = h - ndimage.median_filter(h, size=k_rel, mode="nearest")

    # Imaging Head: range, localisation error, occlusion
    head = head or dem.imaging_head
    jj, ii = np.ogrid[0:ny, 0:nx]
    if head is not None:
        rng = np.hypot(dem.origin[0] + ii * res - head[0], dem.origin[1] + jj * res - head[1])
        f = max(1, int(0.05 // res))  # the sweep runs on cells of <= 5 cm, max-pooled (rocks kept)
        if f > 1:
            from nkauto_planning.astar import block_view

            hc = block_view(h, f, -np.inf).max(axis=(1, 3))
            sh = viewshed(hc, res * f, dem.origin, head, cfg.occlusion_tol_m)
            occluded = np.repeat(np.repeat(sh, f, axis=0), f, axis=1)[:ny, :nx] & ~unseen
        else:
            occluded = viewshed(h, res, dem.origin, head, cfg.occlusion_tol_m) & ~unseen
    else:
        rng = np.zeros((ny, nx))
        occluded = np.zeros((ny, nx), dtype=bool)
    if getattr(dem, "loc_err_m", None) is not None:   # the localiser's own model of its fixes
        expected = np.asarray(dem.loc_err_m, dtype=np.float64)
        no_fix = ~np.isfinite(expected)
        loc_err = np.minimum(np.where(no_fix, cfg.loc_err_max_m, expected), cfg.loc_err_max_m)
        # the uncertainty criterion scaled so that the range law's error (k r^2) gives 0.5 (r / 10 m)^2
        uncertainty = 0.5 * loc_err / (cfg.loc_err_k * 100.0)
    else:
        no_fix = np.zeros((ny, nx), dtype=bool)
        loc_err = np.minimum(cfg.loc_err_k * rng**2, cfg.loc_err_max_m)
        uncertainty = 0.5 * (rng / 10.0) ** 2

    # soil
    if dem.soil is not None:
        table = dem.soil_classes
        traction = np.array([c["traction"] for c in table])[dem.soil]
        slip = np.array([c["slip"] for c in table])[dem.soil]
        sink = np.array([c["sinkage_rate"] for c in table])[dem.soil]
        deep = np.array([c["max_sinkage_m"] > cfg.clearance_m for c in table])[dem.soil]
    else:
        c = dem.soil_classes[0]
        traction = np.full((ny, nx), c["traction"])
        slip = np.full((ny, nx), c["slip"])
        sink = np.full((ny, nx), c["sinkage_rate"])
        deep = np.zeros((ny, nx), dtype=bool)
    stuck = np.minimum(slip * sink / 0.05, 6.0) + deep

    # forbidden cells and their inflation for the rover's centre
    raw_red = ((slope_deg > cfg.max_slope_deg) | (step > cfg.obstacle_height_m) | (relief > cfg.clearance_m)
               | (stuck >= cfg.stuck_red))
    if dem.keepout is not None:
        raw_red |= dem.keepout
    blocked = raw_red | unseen | no_fix   # where no fix is expected the rover cannot be guided
    if blocked.any():
        dist = ndimage.distance_transform_edt(~blocked) * res
    else:
        dist = np.full((ny, nx), np.inf)
    half_w = 0.5 * cfg.width_m
    red = dist < half_w + cfg.safety_margin_m + loc_err
    near = dist < 0.5 * cfg.length_m + cfg.safety_margin_m + loc_err
    obst = raw_red  # tall things a tether can wrap around (and the slope walls)
    if not (unseen.any() or no_fix.any()):
        odist = dist
    else:
        odist = ndimage.distance_transform_edt(~obst) * res if obst.any() else np.full((ny, nx), np.inf)

    terms = {
        "tip": (slope_deg / cfg.max_slope_deg) ** 2 + (step / cfg.obstacle_height_m) ** 2,
        "entangle": np.exp(-odist / 0.3),
        "tether": np.ones((ny, nx)),
        "time": 1.0 / (1.0 - np.clip(slip, 0.0, 0.9)),
        "slide": np.clip(tan_slope / np.maximum(traction, 0.05), 0.0, 3.0),
        "stuck": stuck,
        "uncertainty": uncertainty + 2.0 * occluded,
    }
    floor = 0.05 if w["tether"] + w["time"] <= 0 else 0.0
    cost = np.full((ny, nx), floor)
    for name, arr in terms.items():
        if w[name]:
            cost += w[name] * arr
    cost[red] = np.inf
    rog = np.zeros((ny, nx), dtype=np.uint8)
    orange = (near | (slope_deg > cfg.risky_slope_deg) | (step > cfg.clearance_m) | (relief > 0.5 * cfg.clearance_m)
              | (stuck >= 0.5) | occluded)
    rog[orange] = ORANGE
    rog[red] = RED
    rog[unseen] = UNSEEN
    return TCM(dem, cfg, slope_deg, step, rng, loc_err, occluded, unseen, dist, terms, cost, rog, raw_red,
               cost_floor=float(floor), build_s=time.perf_counter() - t0)


def add_tether_band(tcm: TCM, polyline: np.ndarray, weight: float | None = None, width_m: float = 0.15) -> np.ndarray:
    """A copy of ``tcm.cost`` with the entanglement cost of crossing a laid tether (``polyline``,
    (N, 2) world metres) added in a band of ``width_m`` around it."""
    from scipy import ndimage

    w = tcm.config.weights.get("entangle", 0.0) if weight is None else weight
    cost = tcm.cost.copy()
    pts = np.asarray(polyline, dtype=float)
    if w <= 0 or len(pts) < 2:
        return cost
    dem = tcm.dem
    res = dem.resolution
    ny, nx = cost.shape
    mask = np.zeros((ny, nx), dtype=bool)
    for a, b in zip(pts[:-1], pts[1:]):
        n = max(2, int(math.ceil(np.hypot(*(b - a)) / (0.5 * res))) + 1)
        s = np.linspace(0.0, 1.0, n)[:, None]
        p = a + s * (b - a)
        j = np.rint((p[:, 1] - dem.origin[1]) / res).astype(int)
        i = np.rint((p[:, 0] - dem.origin[0]) / res).astype(int)
        ok = (j >= 0) & (j < ny) & (i >= 0) & (i < nx)
        mask[j[ok], i[ok]] = True
    r = max(1, int(round(width_m / res)))
    band = ndimage.binary_dilation(mask, iterations=r)
    cost[band] += 4.0 * w
    return cost


def export_rog(tcm: TCM, png_path, yaml_path=None) -> None:
    """Write the ROG map as a PNG (green/orange/red/grey) and, optionally, a YAML file naming
    an .npy of the classes with the DEM's resolution and origin (a scientist's site picker and
    :func:`zone_of_sites` read it)."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    png_path = Path(png_path)
    png_path.parent.mkdir(parents=True, exist_ok=True)
    plt.imsave(png_path, rog_rgb(tcm.rog), origin="lower")
    if yaml_path is not None:
        import yaml

        yaml_path = Path(yaml_path)
        npy = yaml_path.with_suffix(".npy")
        np.save(npy, tcm.rog)
        yaml_path.write_text(yaml.safe_dump({
            "rog": npy.name, "resolution": float(tcm.dem.resolution),
            "origin": [float(v) for v in tcm.dem.origin],
            "classes": {int(k): v for k, v in ROG_NAMES.items()}, "counts": tcm.counts()}, sort_keys=False))


ROG_FILE_SPEC = spec.Obj({"rog": spec.Str(doc="the .npy of zone classes beside the file"),
                          "resolution": spec.Num(unit="m", gt=0), "origin": spec.Vec2(unit="m"),
                          "classes": spec.Raw(default=None), "counts": spec.Raw(default=None)},
                         required=("rog", "resolution", "origin"), doc="a ROG map written by export_rog")


def load_rog(yaml_path: Any) -> tuple[np.ndarray, float, tuple[float, float]]:
    """Read a ROG YAML written by :func:`export_rog`: (classes, resolution, origin)."""
    from pathlib import Path

    yaml_path = Path(yaml_path)
    doc = read_checked(yaml_path, ROG_FILE_SPEC, "ROG file")
    rog = load_npy(yaml_path.parent / doc["rog"], "ROG classes", ndim=2)
    return rog, float(doc["resolution"]), tuple(doc["origin"])


def zone_of_sites(rog: np.ndarray, resolution: float, origin, sites: dict[str, tuple[float, float]]) -> dict[str, str]:
    """ROG zone name of each named site (x, y)."""
    out = {}
    for name, (x, y) in sites.items():
        j = int(round((y - origin[1]) / resolution))
        i = int(round((x - origin[0]) / resolution))
        inside = 0 <= j < rog.shape[0] and 0 <= i < rog.shape[1]
        out[name] = ROG_NAMES[int(rog[j, i])] if inside else "unseen"
    return out


def rog_rgb(rog: np.ndarray) -> np.ndarray:
    colours = np.array([[0.30, 0.75, 0.30], [1.0, 0.62, 0.10], [0.85, 0.10, 0.10], [0.55, 0.55, 0.55]])
    return colours[rog]


def nearest_green(tcm: TCM, x: float, y: float, max_m: float = 3.0) -> tuple[float, float] | None:
    """The centre of the green cell nearest to (x, y) within ``max_m``, or None."""
    dem = tcm.dem
    j, i = dem.cell(x, y)
    r = int(math.ceil(max_m / dem.resolution))
    ny, nx = tcm.rog.shape
    j0, j1, i0, i1 = max(0, j - r), min(ny, j + r + 1), max(0, i - r), min(nx, i + r + 1)
    if j0 >= j1 or i0 >= i1:
        return None
    blk = tcm.rog[j0:j1, i0:i1] == GREEN
    if not blk.any():
        return None
    jj, ii = np.nonzero(blk)
    d = (jj + j0 - j) ** 2 + (ii + i0 - i) ** 2
    k = int(np.argmin(d))
    x, y = dem.xy(jj[k] + j0, ii[k] + i0)
    return float(x), float(y)
