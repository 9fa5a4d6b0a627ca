"""``nkauto bench terrain``: the seed's dense stereo and regular DEM against OpenCV's.

A panorama (``--rings`` x ``--segments`` views) of a relief terrain with rock-like domes is
rendered (exact ray casting) through a disturbed head; every figure uses the head's TRUE rig and
PTU (``pano.truth``), so that it measures the stereo and DEM methods, not the calibration.

1. **Disparity**: on the same rectified pairs and per-row disparity band, the seed matcher
   (NCC + DP, both directions, checks, sub-pixel), cv2.StereoBM and cv2.StereoSGBM against the
   true disparity (each rectified left pixel's ray cast onto the true heightmap and projected into
   the right image): RMSE and bad-pixel rate (|d - d_true| > 1 px) over the pixels each matcher
   keeps, density = the share of truly visible pixels it keeps, time.
2. **DEM**: the seed model (``seed_ncc_dp``) and the baseline (``sgbm``: SGBM points gridded), and
   the seed's vertical-line DEM on SGBM's disparities, on one grid: height RMSE against the true
   heightmap over the cells each one fills, coverage = the share of the cells that the views see
   in stereo (true surface inside both rectified images of some view) that it fills, the time of
   the whole build (rectification, matching, DEM), ratios to the baseline.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from nkauto.api.camera import Camera
from nkauto.api.sim import cast_terrain

if TYPE_CHECKING:
    from nkauto_terrain.rectify import RectifiedPair


def bench_terrain(seed: int = 0, size_m: float = 14.0, resolution_m: float = 0.02, rocks: int = 40):
    """Relief (:func:`panorama_terrain`) plus ``rocks`` smooth domes 0.1-0.3 m tall: (h, res, origin)."""
    from nkauto.api.sim import panorama_terrain

    h, res, org = panorama_terrain("relief", seed=seed, size_m=size_m, resolution_m=resolution_m)
    rng = np.random.default_rng(seed + 31)
    n = h.shape[0]
    xs = org[0] + res * np.arange(n)
    X, Y = np.meshgrid(xs, xs)
    for _ in range(rocks):
        r = rng.uniform(1.8, 6.5)
        a = rng.uniform(-0.9, 0.9)
        cx, cy = r * math.cos(a), r * math.sin(a)
        rad = rng.uniform(0.12, 0.35)
        hh = rng.uniform(0.1, 0.3)
        q = 1.0 - ((X - cx) ** 2 + (Y - cy) ** 2) / rad ** 2
        h = h + (hh * np.sqrt(np.clip(q, 0.0, None))).astype(np.float32)
    return h.astype(np.float32), res, org


def true_disparity(pair, heights: np.ndarray, resolution_m: float, origin_m) -> np.ndarray:
    """Disparity of every rectified left pixel from the true heightmap (NaN: sky / off the map)."""
    H, W = pair.shape
    K = np.array([[pair.f, 0.0, pair.cx], [0.0, pair.f, pair.cy], [0.0, 0.0, 1.0]])
    cam = Camera(K, np.zeros(5), np.eye(3), np.zeros(3), (W, H))
    scene = SimpleNamespace(heights=np.asarray(heights, np.float32), res=float(resolution_m),
                            origin=(float(origin_m[0]), float(origin_m[1])))
    X, hit = cast_terrain(scene, cam, pair.R_world_rect, pair.C_left, steps=64)
    ny, nx = heights.shape
    inside = ((X[..., 0] >= origin_m[0]) & (X[..., 0] <= origin_m[0] + (nx - 1) * resolution_m) &
              (X[..., 1] >= origin_m[1]) & (X[..., 1] <= origin_m[1] + (ny - 1) * resolution_m))
    _, _, d, _ = pair.project(X.astype(np.float64))
    return np.where(hit & inside, d, np.nan)


def truth_on_grid(truth: dict, shape, origin, resolution_m: float) -> np.ndarray:
    ny, nx = shape
    gx, gy = np.meshgrid(origin[0] + resolution_m * np.arange(nx), origin[1] + resolution_m * np.arange(ny))
    o, r = truth["origin_m"], truth["resolution_m"]
    return cv2.remap(np.asarray(truth["heights"], np.float32), ((gx - o[0]) / r).astype(np.float32),
                     ((gy - o[1]) / r).astype(np.float32), cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                     borderValue=float("nan"))


def stereo_region(pairs, T: np.ndarray, origin, resolution_m: float) -> np.ndarray:
    """Cells whose true surface point lies inside both rectified images of some view."""
    ny, nx = T.shape
    gx, gy = np.meshgrid(origin[0] + resolution_m * np.arange(nx), origin[1] + resolution_m * np.arange(ny))
    P = np.stack([gx, gy, np.nan_to_num(T)], axis=-1)
    region = np.zeros(T.shape, bool)
    for pair in pairs:
        H, W = pair.shape
        u, v, d, z = pair.project(P)
        ok = (z > 0) & (u >= 0) & (u <= W - 1) & (v >= 0) & (v <= H - 1) & (u - d >= 0) & (u - d <= W - 1)
        ui = np.clip(np.rint(np.nan_to_num(u)), 0, W - 1).astype(int)
        vi = np.clip(np.rint(np.nan_to_num(v)), 0, H - 1).astype(int)
        ur = np.clip(np.rint(np.nan_to_num(u - d)), 0, W - 1).astype(int)
        ok &= pair.valid_left[vi, ui] & pair.valid_right[vi, ur]
        region |= ok
    return region & np.isfinite(T)


@dataclass
class _Tally:
    """One matcher's disparity errors over the views: the pixels it kept of the truly visible
    ones, its CPU time and (the seed matcher) the NCC of each kept match."""

    err: list[np.ndarray] = field(default_factory=list)
    ncc: list[np.ndarray] = field(default_factory=list)
    kept: int = 0
    vis: int = 0
    t: float = 0.0


def _say(msg: str) -> None:
    import sys

    print(msg, file=sys.stderr, flush=True)


def _error_plot(path: Path, maps: list[tuple[str, np.ndarray]], T: np.ndarray, extent) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(maps) + 1, figsize=(4.2 * (len(maps) + 1), 4.2), constrained_layout=True)
    ext = tuple(extent)  # x0, x1, y0, y1
    im = axes[0].imshow(T, origin="lower", extent=ext, cmap="terrain")
    axes[0].set_title("true heights (m)")
    fig.colorbar(im, ax=axes[0], shrink=0.8)
    for ax, (name, H) in zip(axes[1:], maps):
        err = (H - T) * 1000.0
        im = ax.imshow(err, origin="lower", extent=ext, cmap="coolwarm", vmin=-20, vmax=20)
        ax.set_facecolor("0.85")
        ax.set_title(f"{name}: DEM - truth (mm), grey unseen")
        fig.colorbar(im, ax=ax, shrink=0.8)
    for ax in axes:
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args: Any) -> int:
    from nkauto.api.sim import acquire_panorama
    from nkauto_terrain.models import (
        DEMOptions,
        SeedTerrainModel,
        SgbmGridTerrainModel,
        StereoView,
        TerrainOptions,
        rectified_pairs,
        vertical_line_dem,
    )
    from nkauto_terrain.stereo_match import match, opencv_bm, opencv_sgbm

    t_all = time.perf_counter()
    h, res_t, org = bench_terrain(args.seed)
    _say(f"rendering a {args.rings} x {args.segments} panorama (seed {args.seed}) ...")
    pano = acquire_panorama(h, res_t, org, rings=args.rings, segments=args.segments, seed=args.seed,
                            pan_start_deg=-15.0 * (args.segments - 1) / 2.0)
    truth = pano.truth
    assert truth is not None  # a rendered panorama carries its truth
    rig, ptu = truth["rig"], truth["ptu"]
    opts = TerrainOptions()
    pairs = rectified_pairs(pano, rig, ptu, opts)
    print(f"terrain bench: {len(pano.views)} views of {rig.image_size[0]} x {rig.image_size[1]} px, matched at "
          f"{pairs[0][1].shape[1]} x {pairs[0][1].shape[0]} px; the TRUE rig and PTU of the panorama are used "
          f"(the figures measure stereo and DEM, not calibration); seed {args.seed}")

    # -- 1. disparity ------------------------------------------------------------------------------
    stats = {name: _Tally() for name in ("seed NCC+DP", "StereoBM", "StereoSGBM")}
    lo_xy, hi_xy = np.full(2, np.inf), np.full(2, -np.inf)
    for k, (_v, pair, band) in enumerate(pairs):
        dt = true_disparity(pair, truth["heights"], truth["resolution_m"], truth["origin_m"])
        vis = np.isfinite(dt) & pair.valid_left
        vv, uu = np.nonzero(vis)
        P = pair.reproject(uu, vv, dt[vv, uu])
        lo_xy, hi_xy = np.minimum(lo_xy, P[:, :2].min(axis=0)), np.maximum(hi_xy, P[:, :2].max(axis=0))
        lo, hi = int(band[0].min()), int(band[1].max())
        conf: dict[str, np.ndarray] = {}

        def seed_match(pair: RectifiedPair = pair, band: tuple[np.ndarray, np.ndarray] = band,
                       conf: dict[str, np.ndarray] = conf) -> np.ndarray:
            r = match(pair.left, pair.right, band[0], band[1], opts.match, pair.valid_left, pair.valid_right)
            assert r.ncc_left is not None  # match() always gives it
            conf["ncc"] = r.ncc_left
            return r.left

        def bm(pair: RectifiedPair = pair, lo: int = lo, hi: int = hi) -> np.ndarray:
            return opencv_bm(pair.left, pair.right, lo, hi)

        def sgbm(pair: RectifiedPair = pair, lo: int = lo, hi: int = hi) -> np.ndarray:
            return opencv_sgbm(pair.left, pair.right, lo, hi)

        runs = (("seed NCC+DP", seed_match), ("StereoBM", bm), ("StereoSGBM", sgbm))
        for name, fn in runs:
            t0 = time.process_time()
            d = fn()
            stats[name].t += time.process_time() - t0
            ok = vis & np.isfinite(d)
            stats[name].err.append(d[ok] - dt[ok])
            stats[name].kept += int(ok.sum())
            stats[name].vis += int(vis.sum())
            if name == "seed NCC+DP":
                stats[name].ncc.append(conf["ncc"][ok])
        _say(f"disparities: view {k + 1}/{len(pairs)}")
    print("\nDisparity against ground truth (same rectified pairs and band; bad = |d - d_true| > 1 px)")
    print(f"{'matcher':<14} {'RMSE px':>8} {'bad %':>7} {'density %':>10} {'CPU s':>8} {'ms/view':>8}")
    disp_rows = {}
    for name, s in stats.items():
        e = np.concatenate(s.err) if s.err else np.zeros(0)
        rmse = float(np.sqrt(np.mean(e ** 2))) if len(e) else float("nan")
        bad = float(np.mean(np.abs(e) > 1.0) * 100) if len(e) else float("nan")
        dens = 100.0 * s.kept / max(s.vis, 1)
        disp_rows[name] = (rmse, bad, dens, s.t)
        print(f"{name:<14} {rmse:>8.3f} {bad:>7.2f} {dens:>10.1f} {s.t:>8.2f} {1e3 * s.t / len(pairs):>8.0f}")
    # the seed matcher cut to StereoBM's density by its own confidence (the NCC of its matches)
    s, b = stats["seed NCC+DP"], stats["StereoBM"]
    e_all, c_all = np.concatenate(s.err), np.concatenate(s.ncc)
    n_keep = min(len(e_all), int(round(b.kept * s.vis / max(b.vis, 1))))
    e_cut = e_all[np.argsort(-c_all)[:n_keep]]
    cut = (float(np.sqrt(np.mean(e_cut ** 2))), float(np.mean(np.abs(e_cut) > 1.0) * 100),
           100.0 * n_keep / max(s.vis, 1))
    print(f"{'  at BM density':<14} {cut[0]:>8.3f} {cut[1]:>7.2f} {cut[2]:>10.1f}        -        -   "
          "(its most confident matches)")
    r_seed, r_bm = disp_rows["seed NCC+DP"], disp_rows["StereoBM"]
    met_full = r_seed[0] <= r_bm[0] and r_seed[2] >= r_bm[2]
    met_cut = cut[0] <= r_bm[0]
    print(f"goal RMSE <= StereoBM's at no lower density: full {r_seed[0]:.3f} px at {r_seed[2]:.1f} % -> "
          f"{'met' if met_full else 'NOT met'}; at BM's density {cut[0]:.3f} px -> {'met' if met_cut else 'NOT met'} "
          f"(StereoBM {r_bm[0]:.3f} px at {r_bm[2]:.1f} %)")

    # -- 2. DEM ------------------------------------------------------------------------------------
    # one grid for all: the bounding box of the ground the views truly see in stereo
    r = args.resolution
    ext = (math.floor(lo_xy[0] / r) * r, math.floor(lo_xy[1] / r) * r, math.ceil(hi_xy[0] / r) * r,
           math.ceil(hi_xy[1] / r) * r)
    _say("DEM: building the baseline (sgbm) ...")
    c0 = time.process_time()
    base = SgbmGridTerrainModel(opts).build(pano, rig, ptu, r, extent=ext, texture=False)
    c1 = time.process_time()
    _say("DEM: building the seed model (seed_ncc_dp) ...")
    seed_m = SeedTerrainModel(opts).build(pano, rig, ptu, r, progress=_say, extent=ext, texture=False)
    c2 = time.process_time()
    t0 = time.perf_counter()
    hybrid_views = [StereoView(v.pair, v.disp_left, v.disp_right, v.name) for v in base.views]
    Hh, _, _ = vertical_line_dem(hybrid_views, DEMOptions(resolution_m=r, extent=ext))
    c3 = time.process_time()
    t_hyb = time.perf_counter() - t0 + base.timings["rectify_s"] + base.timings["match_s"]
    cpu = {"base": c1 - c0, "seed": c2 - c1, "hyb": c3 - c2 + (c1 - c0) * (base.timings["rectify_s"] + base.timings[
        "match_s"]) / max(base.timings["total_s"], 1e-9)}
    shape = seed_m.dem.shape
    T = truth_on_grid(truth, shape, seed_m.dem.origin, args.resolution)
    region = stereo_region([v.pair for v in seed_m.views], T, seed_m.dem.origin, args.resolution)
    rows = [("sgbm (baseline: SGBM points gridded)", base.dem.heights, base.timings["total_s"], cpu["base"]),
            ("seed_ncc_dp (NCC+DP, vertical lines)", seed_m.dem.heights, seed_m.timings["total_s"], cpu["seed"]),
            ("SGBM disparities + vertical lines", Hh, t_hyb, cpu["hyb"])]
    print(f"\nDEM against the true heightmap ({shape[1]} x {shape[0]} cells at {args.resolution:g} m, "
          f"{int(region.sum())} cells seen in stereo by the views)")
    print(f"{'method':<38} {'RMSE mm':>8} {'p95 mm':>7} {'coverage %':>11} {'wall s':>7} {'CPU s':>6} "
          f"{'RMSE/base':>10} {'CPU/base':>9}")
    baseline: tuple[float, float] | None = None  # the first row's RMSE and CPU time
    figures = {}
    for name, H, wall, t in rows:
        m = region & np.isfinite(H)
        e = (H[m] - T[m]) * 1000.0
        rmse = float(np.sqrt(np.mean(e ** 2))) if len(e) else float("nan")
        p95 = float(np.percentile(np.abs(e), 95)) if len(e) else float("nan")
        cov = 100.0 * m.sum() / max(region.sum(), 1)
        if baseline is None:
            baseline = (rmse, t)
        b_rmse, b_t = baseline
        figures[name] = (rmse, cov, t)
        print(f"{name:<38} {rmse:>8.2f} {p95:>7.2f} {cov:>11.1f} {wall:>7.2f} {t:>6.2f} {rmse / b_rmse:>10.2f} "
              f"{t / b_t:>9.2f}")
    st = seed_m.timings
    print("(times: the whole build, rectification + matching + DEM; CPU = process time, steadier than wall time on "
          "a shared machine)")
    print(f"seed_ncc_dp wall time: rectify {st['rectify_s']:.2f} s, match {st['match_s']:.2f} s, "
          f"DEM {st['dem_s']:.2f} s; baseline: rectify {base.timings['rectify_s']:.2f} s, "
          f"SGBM {base.timings['match_s']:.2f} s, gridding {base.timings['dem_s']:.2f} s")
    s_rmse, _, s_t = figures[rows[1][0]]
    print(f"goal RMSE <= the baseline's: {s_rmse:.2f} vs {b_rmse:.2f} mm -> "
          f"{'met' if s_rmse <= b_rmse else 'NOT met'}; "
          f"goal time <= 3x: {s_t / b_t:.1f}x (CPU) -> {'met' if s_t <= 3 * b_t else 'NOT met'}")
    out = Path(args.out)
    x0, x1, y0, y1 = seed_m.dem.extent
    Tm = np.where(region, T, np.nan)
    _error_plot(out / "dem_error.png", [("seed_ncc_dp", np.where(region, seed_m.dem.heights, np.nan)),
                                        ("sgbm grid", np.where(region, base.dem.heights, np.nan))],
                Tm, (x0, x1, y0, y1))
    print(f"\nplot: {out / 'dem_error.png'}; whole bench {time.perf_counter() - t_all:.0f} s")
    return 0
