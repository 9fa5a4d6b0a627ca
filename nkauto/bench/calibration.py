"""``nkauto bench calibration``: terrain-only calibration of the Imaging Head against ground truth.

One disturbed head ("after landing", ``--seed``) images two terrains: textured hummocks and a
nearly planar plain. Feature positions get N(0, ``--noise``) pixels on top of the image noise.

1. Relative calibration on the textured terrain: per segment the anchor (OpenCV
   ``findEssentialMat`` 5-point RANSAC + ``recoverPose`` on that one pair) and this module's
   pipeline on that one pair alone; then all segments combined (pooled F RANSAC, E, LM), with
   the spread over ``--draws`` noise draws.
2. The planar terrain: one pair alone against the combined segments, and the ratio of the
   combined error to the textured case.
3. Pan and tilt axes per iteration (errors against the true axes in the Imaging Head frame), and
   the pointing error of every camera in the world with the nominal and the calibrated head.
"""
from __future__ import annotations

import math
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from nkauto.camera.panorama import camera_pose_world, save_panorama
from nkauto.ground.calibration.head import axes_of, calibrate_ptu
from nkauto.ground.calibration.relative import (
    all_stereo_matches,
    angle_deg,
    calibrate_relative,
    direction_error_deg,
    essential_anchor,
    ideal_pixels,
    null_space_spread,
    relative_pose,
    with_noise,
)
from nkauto.sim.panorama import (
    acquire_panorama,
    panorama_terrain,
    perturbed_rig_and_ptu,
)


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _med(xs):
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    return statistics.median(xs) if xs else float("nan")


def _errors(R, t, Rt, tt):
    return angle_deg(R, Rt), direction_error_deg(t, tt)


def _per_segment(pano, matches, Rt, tt, rng):
    rows = []
    for m in matches:
        a = essential_anchor(pano.rig, m)
        ea = _errors(*a, Rt, tt) if a is not None else (float("nan"), float("nan"))
        try:
            one = calibrate_relative(pano.rig, [m], rng)
            eo = _errors(one.R, one.t, Rt, tt)
            ef = angle_deg(one.R_linear, Rt)
        except Exception:  # noqa: BLE001 - a degenerate pair may fail outright; that is the finding
            eo, ef = (float("nan"), float("nan")), float("nan")
        spread = null_space_spread(ideal_pixels(pano.rig.left, m.uv_left), ideal_pixels(pano.rig.right, m.uv_right))
        rows.append((m.ring, m.segment, len(m), *ea, *eo, spread, ef))
    return rows


def _pool(rig, matches):
    return (np.vstack([ideal_pixels(rig.left, m.uv_left) for m in matches]),
            np.vstack([ideal_pixels(rig.right, m.uv_right) for m in matches]))


def _print_segments(rows, title):
    print(title)
    print(f"{'ring':>4} {'seg':>3} {'matches':>7} {'s7/s9':>6} | {'findEssentialMat: rot':>21} {'t dir':>7} | "
          f"{'one pair, F only: rot':>21} | {'+ LM: rot':>10} {'t dir':>7}  (deg)")
    for r in rows:
        print(f"{r[0]:>4} {r[1]:>3} {r[2]:>7} {r[7]:>6.2f} | {r[3]:>21.4f} {r[4]:>7.3f} | {r[8]:>21.4f} | "
              f"{r[5]:>10.4f} {r[6]:>7.3f}")
    print(f"{'median':>23} | {_med([r[3] for r in rows]):>21.4f} {_med([r[4] for r in rows]):>7.3f} | "
          f"{_med([r[8] for r in rows]):>21.4f} | {_med([r[5] for r in rows]):>10.4f} "
          f"{_med([r[6] for r in rows]):>7.3f}")
    bad = [sum(1 for r in rows if not (r[k] < 1.0)) for k in (3, 8, 5)]
    print(f"{'pairs off by > 1 deg':>23} | {bad[0]:>21d} {'':>7} | {bad[1]:>21d} | {bad[2]:>10d}")


def run(args: Any) -> int:
    seed, noise = int(args.seed), float(args.noise)
    timings: dict[str, float] = {}
    rig_true, ptu_true, rig_nom = perturbed_rig_and_ptu(seed)
    Rt, tt = relative_pose(rig_true)
    Rn, tn = relative_pose(rig_nom)
    print(f"nkauto bench calibration  seed {seed}  feature noise {noise} px  camera {rig_nom.image_size[0]}x"
          f"{rig_nom.image_size[1]} f {rig_nom.f_px:.0f} px  2 rings x {args.segments} segments")
    print(f"disturbed head: nominal relative rotation error {angle_deg(Rn, Rt):.4f} deg, translation direction "
          f"{direction_error_deg(tn, tt):.4f} deg")
    panos = {}
    for kind in ("relief", "planar"):
        t0 = time.perf_counter()
        _say(f"rendering the {kind} panorama ...")
        h, res, o = panorama_terrain(kind, seed)
        panos[kind] = acquire_panorama(h, res, o, segments=args.segments, rig_true=rig_true, ptu_true=ptu_true,
                                       rig_nominal=rig_nom, seed=seed)
        timings[f"render {kind} panorama ({2 * len(panos[kind].views)} images)"] = time.perf_counter() - t0
    if args.save:
        save_panorama(panos["relief"], args.save)
        _say(f"wrote {args.save}")

    # -- 1. relative calibration, textured -------------------------------------------------------
    t0 = time.perf_counter()
    raw = {k: all_stereo_matches(p, progress=_say) for k, p in panos.items()}
    timings["stereo matching (both panoramas)"] = time.perf_counter() - t0
    rng = np.random.default_rng(seed)
    noisy = {k: with_noise(m, noise, rng) for k, m in raw.items()}
    rows = _per_segment(panos["relief"], noisy["relief"], Rt, tt, rng)
    print()
    _print_segments(rows, "1. relative calibration, textured terrain: one pair at a time")
    t0 = time.perf_counter()
    comb = calibrate_relative(rig_nom, noisy["relief"], rng)
    timings["combined relative calibration (RANSAC + LM)"] = time.perf_counter() - t0
    e_lin = _errors(comb.R_linear, comb.t_linear, Rt, tt)
    e_lm = _errors(comb.R, comb.t, Rt, tt)
    print(f"combined segments: {len(noisy['relief'])} pairs, {comb.n_inliers}/{comb.n_matches} inliers, "
          f"RANSAC {comb.ransac_iterations} hypotheses, epipolar rms {comb.rms_px:.3f} px, "
          f"s7/s9 {null_space_spread(*_pool(rig_nom, noisy['relief'])):.1f}")
    print(f"  pooled F -> E -> R, t:      rotation {e_lin[0]:.4f} deg, translation direction {e_lin[1]:.4f} deg")
    print(f"  + LM over all segments:     rotation {e_lm[0]:.4f} deg, translation direction {e_lm[1]:.4f} deg")
    draws = {"relief": [e_lm], "planar": []}
    for kind in ("relief", "planar"):
        for d in range(max(1, args.draws) - (kind == "relief")):
            r2 = np.random.default_rng(seed * 1000 + d + 1)
            c = calibrate_relative(rig_nom, with_noise(raw[kind], noise, r2), r2)
            draws[kind].append(_errors(c.R, c.t, Rt, tt))
    med = {k: (_med([d[0] for d in v]), _med([d[1] for d in v])) for k, v in draws.items()}
    rot = [d[0] for d in draws["relief"]]
    print(f"combined segments over {len(rot)} noise draws: rotation min {min(rot):.4f}, "
          f"max {max(rot):.4f} deg; medians:")
    print(f"relative rotation error: {med['relief'][0]:.4f} deg")
    print(f"translation direction error: {med['relief'][1]:.4f} deg")
    print(f"goal <= 0.02 deg: {'met' if med['relief'][0] <= 0.02 else 'NOT met'}; one-pair findEssentialMat median / "
          f"combined: {_med([r[3] for r in rows]) / max(med['relief'][0], 1e-9):.0f}x")

    # -- 2. planar terrain -------------------------------------------------------------------------
    print()
    prow = _per_segment(panos["planar"], noisy["planar"], Rt, tt, rng)
    _print_segments(prow, "2. nearly planar terrain (1 mm roughness, 1 % slope): one pair at a time")
    ep = med["planar"]
    print(f"combined segments, planar (median of {len(draws['planar'])} draws): rotation {ep[0]:.4f} deg, translation "
          f"direction {ep[1]:.4f} deg; s7/s9 {null_space_spread(*_pool(rig_nom, noisy['planar'])):.1f}")
    print(f"planar / textured (combined): rotation {ep[0] / max(med['relief'][0], 1e-9):.2f}x (goal <= 2x)")

    # -- 3. pan and tilt axes ------------------------------------------------------------------------
    print()
    pano = panos["relief"]
    truth_axes = axes_of(rig_true, ptu_true)
    nominal_axes = (np.array([1.0, 0.0, 0.0]), np.array([0.0, -1.0, 0.0]))
    t0 = time.perf_counter()
    pr = calibrate_ptu(pano, comb.rig(rig_nom), noisy["relief"], comb.inliers, rng, noise, args.iterations, _say,
                       truth_axes)
    timings["pan-tilt calibration (view pairs + iterations)"] = time.perf_counter() - t0
    print(f"3. pan and tilt axes ({sum(p.kind == 'tilt' for p in pr.pairs)} tilt pairs, "
          f"{sum(p.kind == 'pan' for p in pr.pairs)} pan pairs; errors in the Imaging Head frame, deg)")
    print(f"{'iteration':>9} {'tilt axis':>10} {'pan axis':>10} {'change':>10}")
    print(f"{'nominal':>9} {direction_error_deg(nominal_axes[0], truth_axes[0]):>10.4f} "
          f"{direction_error_deg(nominal_axes[1], truth_axes[1]):>10.4f} {'':>10}")
    for step in pr.history:
        ch = f"{step['change_deg']:.5f}" if "change_deg" in step else "-"
        print(f"{step['iteration']:>9} {step['tilt_error_deg']:>10.4f} {step['pan_error_deg']:>10.4f} {ch:>10}")
    third = pr.history[min(2, len(pr.history) - 1)]
    print(f"after iteration {third['iteration']}: tilt {third['tilt_error_deg']:.4f} deg, pan "
          f"{third['pan_error_deg']:.4f} deg (goal <= 0.05)")
    point = []
    for model, (rig, ptu) in (("nominal", (rig_nom, pano.ptu)), ("calibrated", (pr.rig, pr.ptu))):
        errs, pos = [], []
        for v in pano.views:
            for w in ("left", "right"):
                R1, C1 = camera_pose_world(rig, ptu, pano.head_position_m, v.pan_rad, v.tilt_rad, w)
                R2, C2 = camera_pose_world(rig_true, ptu_true, pano.head_position_m, v.pan_rad, v.tilt_rad, w)
                errs.append(angle_deg(R1, R2))
                pos.append(np.linalg.norm(C1 - C2) * 1e3)
        point.append((model, _med(errs), max(errs), _med(pos)))
    print(f"camera orientation in the world over all {2 * len(pano.views)} images:")
    for model, med, mx, pos in point:
        print(f"  {model:>10}: median {med:.4f} deg, max {mx:.4f} deg; centre error median {pos:.1f} mm")

    print()
    print("timings")
    for k, secs in timings.items():
        print(f"  {k:<52} {secs:7.2f} s")
    try:
        _plot(pr.history, Path(args.out))
    except Exception as exc:  # noqa: BLE001 - the plot is optional
        _say(f"no plot ({exc})")
    return 0


def _plot(history, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    it = [h["iteration"] for h in history]
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.semilogy(it, [max(h["tilt_error_deg"], 1e-5) for h in history], "o-", label="tilt axis")
    ax.semilogy(it, [max(h["pan_error_deg"], 1e-5) for h in history], "s-", label="pan axis")
    ax.axhline(0.05, color="grey", ls="--", lw=0.8, label="goal 0.05 deg")
    ax.set_xlabel("iteration")
    ax.set_ylabel("axis error (deg)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "axes.png", dpi=110)
    plt.close(fig)
    _say(f"wrote {out / 'axes.png'}")
