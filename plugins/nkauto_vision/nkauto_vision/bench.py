"""``nkauto bench localisation``: accuracy and speed of the vision pipeline against baselines.

Synthetic trials: a rover at a slant distance from the Imaging Head on a gently rolling terrain,
the PTU pointed at its predicted pose (1 cm / 1 deg off), the flashing sequence rendered by the
simulator's renderer. Rows per distance and pixel noise: (a) the active-marker pipeline, also
with one LED dead (each trial rendered again with the same pixel noise and a random LED off: a
partial constellation, compared pair by pair),
(b) OpenCV's solvePnP IPPE on the left camera's centroids, (c) ground-truth centroids plus the
detected centroids' noise, the joint least-squares optimum, (d) passive features. Optional tables:
injected image faults and stacked sequences of a standing rover.
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from typing import Any

import numpy as np

from nkauto.api import Commands, jit
from nkauto.api import camera as cm
from nkauto.api import sim as sim_render
from nkauto_vision import bench_policy, make_perception, pose
from nkauto_vision.localiser import Localisation, StereoPoseEstimator


def _table(rows):
    widths = [max(len(str(r[i])) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(str(c).rjust(w) if k else str(c).ljust(w) for k, (c, w) in enumerate(zip(r, widths))).rstrip()
             for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _pct(a, q):
    return float(np.percentile(a, q)) if len(a) else float("nan")


def _fmt_pct(x):
    return 'n/a (no ok fix)' if x is None else f'{x:.0f}%'


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


class _Scenario:
    """One synthetic trial: a rover at a slant distance, the PTU on its predicted pose."""

    def __init__(self, cm, scene, rig, d, rng, pred_sigma_m=0.01, pred_sigma_deg=1.0, head_h=1.5,
                 pred_offset_m: float | None = None, pred_offset_deg: float | None = None):
        """``pred_offset_m`` / ``pred_offset_deg``: instead of the 1 cm / 1 deg Gaussian error, a
        prediction exactly this far off (horizontal position in a uniformly random direction, on
        the ground there; yaw to a random side), as a lost or far rover's prediction would be."""
        self.P_h = np.array([0.0, 0.0, scene.ground_height(0.0, 0.0) + head_h])
        for _ in range(20):
            az = rng.uniform(-0.6, 0.6)
            hz = math.sqrt(max(0.04, d * d - (head_h - 0.09) ** 2))
            x, y = hz * math.cos(az), hz * math.sin(az)
            z = scene.ground_height(x, y)
            body = cm.RoverBody(x, y, z, math.radians(rng.uniform(-4, 4)), math.radians(rng.uniform(-4, 4)),
                                rng.uniform(-math.pi, math.pi))
            o = body.ocs_origin_world
            if abs(np.linalg.norm(o - self.P_h) - d) < 0.05:
                break
            hz *= d / np.linalg.norm(o - self.P_h)
        self.body = body
        incl_noise = math.radians(0.05)
        roll_m, pitch_m = body.roll + rng.normal(0, incl_noise), body.pitch + rng.normal(0, incl_noise)
        # the prediction: last fix (1 cm, 1 deg off) with the inclinometer's roll and pitch
        if pred_offset_m is None and pred_offset_deg is None:
            pred = cm.RoverBody(x + rng.normal(0, pred_sigma_m), y + rng.normal(0, pred_sigma_m), z, roll_m,
                                pitch_m, body.yaw + math.radians(rng.normal(0, pred_sigma_deg)))
        else:
            phi = rng.uniform(-math.pi, math.pi)
            xp, yp = x + (pred_offset_m or 0.0) * math.cos(phi), y + (pred_offset_m or 0.0) * math.sin(phi)
            sign = 1.0 if rng.uniform() < 0.5 else -1.0
            pred = cm.RoverBody(xp, yp, scene.ground_height(xp, yp), roll_m, pitch_m,
                                body.yaw + sign * math.radians(pred_offset_deg or 0.0))
        ptu = cm.PTU()
        self.R_ws = ptu.R_world_scs(*ptu.point_at(self.P_h, pred.ocs_origin_world))
        Rt = self.R_ws.T @ body.R_world
        self.R_true, self.p_true = Rt, self.R_ws.T @ (body.ocs_origin_world - self.P_h)
        self.v_true = cm.pose_to_vector(Rt, self.p_true)
        self.v_pred = cm.pose_to_vector(self.R_ws.T @ pred.R_world, self.R_ws.T @ (pred.ocs_origin_world - self.P_h))
        self.gravity = {"up_scs": self.R_ws.T @ np.array([0.0, 0.0, 1.0]), "roll": roll_m, "pitch": pitch_m}

    def errors(self, R, p) -> tuple[float, float]:
        pos = float(np.linalg.norm(np.asarray(p) - self.p_true))
        Rw = self.R_ws @ R
        yaw = math.atan2(Rw[1, 0], Rw[0, 0])
        return pos, abs(math.degrees(_wrap(yaw - self.body.yaw)))


def _fix_errors(sc: _Scenario, loc: Localisation) -> tuple[float, float] | None:
    """Position and yaw errors of an ok fix; None otherwise."""
    if not loc.ok or loc.pose is None:
        return None
    return sc.errors(loc.pose.R, loc.pose.p)


def _terrain(seed):
    import cv2

    rng = np.random.default_rng(seed)
    n = rng.standard_normal((24, 24)).astype(np.float32)
    return cv2.resize(n, (400, 400), interpolation=cv2.INTER_CUBIC) * 0.04  # 20 m at 5 cm, a few cm relief


def bench_localisation(args: argparse.Namespace) -> int:
    from nkauto.api import load_prepared

    head_mission = load_prepared(args.head_mission) if args.heads else None   # bad input fails before any table
    print("compiled kernels (numba): " + ("on" if jit.enabled() else
          "off (NKAUTO_NUMBA=0 or numba not installed): the numpy code runs") +
          "; the first passive fit of the process pays their load or compilation", flush=True)
    am, pf = make_perception("active_marker"), make_perception("passive_feature")
    est = StereoPoseEstimator(am, use_inclinometer=False)
    est_incl = StereoPoseEstimator(am, use_inclinometer=True)
    est_pf = StereoPoseEstimator(pf, use_inclinometer=True)
    pose_mod = pose

    rng = np.random.default_rng(args.seed)
    rng_dead = np.random.default_rng([args.seed, 1])  # which LED is dead; the other rows stay as they were
    scene = sim_render.SceneRenderer(_terrain(args.seed), 0.05, (-10.0, -10.0), [], seed=args.seed)
    base_rig = cm.stereo_rig()
    markers = cm.default_markers()
    distances = [float(x) for x in args.distances.split(",")]
    noises = [float(x) for x in args.noise.split(",")]
    rows = [("dist m", "noise DN", "method", "ok %", "pos med mm", "pos p95 mm", "yaw med deg", "yaw p95 deg",
             ">5deg %", "ms/fix")]
    goals: dict[str, Any] = {"a_over_b": {}, "c_over_opt": {}, "dead_over_a": {}, "incl_flip_7.5": None,
                             "am_ms": [], "am_detect_ms": [], "am_pose_ms": [], "dead_ms": []}
    print(f"bench localisation: seed {args.seed}, {args.trials} trials per cell, 1024x1024 stereo, "
          f"markers 0.1 m square, prediction error 1 cm / 1 deg", file=sys.stderr)
    for d in distances:
        for noise in noises:
            rig = cm.with_noise(base_rig, noise)
            res: dict[str, list[tuple[float, float] | None]] = {
                k: [] for k in ("a", "a+incl", "a-dead", "b", "c", "c+incl", "opt", "d")}
            ms: dict[str, list[float]] = {k: [] for k in res}
            ms["c_analytic"] = []
            cerr = []
            trials = []
            for _ in range(args.trials):
                sc = _Scenario(cm, scene, rig, d, rng)
                noise_state = rng.bit_generator.state  # the dead-LED rendering repeats this trial's noise
                frames, truth = sim_render.render_sequence(scene, rig, sc.R_ws, sc.P_h, sc.body, rng, with_truth=True)
                trials.append((sc, frames, truth))
                t0 = time.perf_counter()
                loc = est.localise(frames, rig, markers, v_pred=sc.v_pred)
                ms["a"].append((time.perf_counter() - t0) * 1e3)
                res["a"].append(_fix_errors(sc, loc))
                goals["am_detect_ms"].append(loc.ms["detect"])
                goals["am_pose_ms"].append(loc.ms["pose"])
                t0 = time.perf_counter()
                li = est_incl.localise(frames, rig, markers, v_pred=sc.v_pred, gravity=sc.gravity)
                ms["a+incl"].append((time.perf_counter() - t0) * 1e3)
                res["a+incl"].append(_fix_errors(sc, li))
                # (b) solvePnP IPPE, left camera, the same detected centroids
                det = loc.detection
                assert det is not None  # the active-marker pipeline always reports its detection
                cl = det.centroids.get("left", {})
                ids = sorted(cl)
                if len(ids) >= 4 and not det.flags:
                    t0 = time.perf_counter()
                    R_b, p_b = _ippe_left(rig, markers, cl)
                    ms["b"].append((time.perf_counter() - t0) * 1e3)
                    res["b"].append(sc.errors(R_b, p_b))
                else:
                    res["b"].append(None)
                for cam in ("left", "right") if loc.ok else ():
                    for i, uv in det.centroids.get(cam, {}).items():
                        if i in truth[cam]:
                            cerr.extend(np.array(uv) - truth[cam][i])
                if args.dead_led:  # the same trial, the same pixel noise, one LED dead: a paired comparison
                    dead = sim_render.ImageFaults(dead_leds=(int(rng_dead.integers(0, len(markers))),))
                    same_noise = np.random.default_rng()
                    same_noise.bit_generator.state = noise_state
                    fd = sim_render.render_sequence(scene, rig, sc.R_ws, sc.P_h, sc.body, same_noise, faults=dead)
                    t0 = time.perf_counter()
                    ld = est.localise(fd, rig, markers, v_pred=sc.v_pred)
                    ms["a-dead"].append((time.perf_counter() - t0) * 1e3)
                    res["a-dead"].append(_fix_errors(sc, ld))
                if args.passive:
                    t0 = time.perf_counter()
                    lp = est_pf.localise(frames, rig, markers, v_pred=sc.v_pred, gravity=sc.gravity)
                    ms["d"].append((time.perf_counter() - t0) * 1e3)
                    res["d"].append(_fix_errors(sc, lp))
            # (c): ground-truth centroids plus noise of the detected centroids' spread; the optimum
            # (no AM fix at all: the centroid noise the spot SNR implies, sigma_spot / SNR_mf)
            snr_mf = max(0.5, rig.marker_snr(d) * 1.8)
            sig = float(np.sqrt(np.mean(np.square(cerr)))) if len(cerr) > 8 else rig.spot_sigma_px(d) / snr_mf
            for sc, _frames, truth in trials:
                meas = (np.array([[truth[c][i] for i in range(4)] for c in ("left", "right")])
                        + rng.normal(0, sig, (2, 4, 2)))
                cents = {c: {i: tuple(meas[k, i]) for i in range(4)} for k, c in enumerate(("left", "right"))}
                t0 = time.perf_counter()
                pr = pose_mod.estimate_pose(rig, markers, cents, sigma_px=max(sig, 0.05), check_flip=True)
                ms["c"].append((time.perf_counter() - t0) * 1e3)
                res["c"].append(sc.errors(pr.R, pr.p) if pr.ok else None)
                g = sc.gravity
                prior = pose_mod.gravity_prior(sc.R_ws, g["roll"], g["pitch"], math.radians(0.2), max(sig, 0.05))
                pi = pose_mod.estimate_pose(rig, markers, cents, sigma_px=max(sig, 0.05), prior=prior)
                res["c+incl"].append(sc.errors(pi.R, pi.p) if pi.ok else None)
                t0 = time.perf_counter()
                pa = pose_mod.estimate_pose(rig, markers, cents, sigma_px=max(sig, 0.05), jacobian="analytic")
                ms["c_analytic"].append((time.perf_counter() - t0) * 1e3)
                if pa.ok and pr.ok and pa.p is not None and pr.p is not None:
                    goals["jac_diff_m"] = max(goals.get("jac_diff_m", 0.0), float(np.linalg.norm(pa.p - pr.p)))
                vo = pose_mod.joint_optimum(rig, markers, meas, sc.v_true)
                Ro, po = cm.vector_to_pose(vo)
                res["opt"].append(sc.errors(Ro, po))
            labels = {"a": "(a) AM stereo", "a+incl": "(a) AM + inclinometer", "a-dead": "(a) AM, one LED dead",
                      "b": "(b) solvePnP IPPE left",
                      "c": f"(c) GT+{sig:.2f}px", "c+incl": "(c) + inclinometer", "opt": "    joint LSQ optimum",
                      "d": "(d) passive features"}
            med = {}
            for k, lab in labels.items():
                if (k == "d" and not args.passive) or (k == "a-dead" and not args.dead_led):
                    continue
                good = [r for r in res[k] if r is not None]
                pos = np.array([g[0] for g in good]) * 1e3
                yaw = np.array([g[1] for g in good])
                med[k] = float(np.median(pos)) if len(pos) else float("nan")
                rows.append((f"{d:g}", f"{noise:g}", lab, f"{100 * len(good) / max(1, len(res[k])):.0f}",
                             f"{med[k]:.2f}", f"{_pct(pos, 95):.2f}",
                             f"{np.median(yaw) if len(yaw) else float('nan'):.2f}", f"{_pct(yaw, 95):.2f}",
                             f"{100 * np.mean(yaw > 5) if len(yaw) else float('nan'):.0f}",
                             f"{statistics.median(ms[k]):.2f}" if ms[k] else "-"))
                if k in ("a+incl", "c+incl") and d >= 7.49 and len(yaw):
                    goals.setdefault(f"flip_{k}", []).append(100 * float(np.mean(yaw > 5)))
                if k in ("a", "c") and d >= 7.49:
                    goals.setdefault(f"flip_{k}", []).append(100 * float(np.mean(yaw > 5)) if len(yaw) else None)
            goals["a_over_b"][(d, noise)] = med["a"] / med["b"] if med.get("b") else float("nan")
            goals["c_over_opt"][(d, noise)] = med["c"] / med["opt"] if med.get("opt") else float("nan")
            goals["am_ms"].extend(ms["a"])
            goals["dead_ms"].extend(ms["a-dead"])
            if args.dead_led:
                goals["dead_over_a"][(d, noise)] = (med["a-dead"] / med["a"] if med["a"] > 0 else float("nan"),
                                                    res["a-dead"].count(None), len(res["a-dead"]))
            goals.setdefault("jac_ms", []).append((statistics.median(ms["c"]), statistics.median(ms["c_analytic"])))
            print(f"  {d:g} m, noise {noise:g} DN done", file=sys.stderr)
    print(_table(rows))
    print()
    print("goals (ratios measured in this run):")
    for (d, n), r in goals["a_over_b"].items():
        if d >= 3:
            print(f"  (a)/(b) median position error at {d:g} m, {n:g} DN: {r:.2f}  (goal <= 0.5)")
    for (d, n), r in goals["c_over_opt"].items():
        print(f"  (c)/joint optimum median position error at {d:g} m, {n:g} DN: {r:.3f}  (goal <= 1.10)")
    for (d, n), (r, lost, total) in goals["dead_over_a"].items():
        goal = "  (goal <= 1.5)" if abs(d - 3.0) < 1e-9 and abs(n - 8.0) < 1e-9 else ""
        print(f"  (a) one LED dead / four markers, median position error at {d:g} m, {n:g} DN: {r:.2f}"
              f"{goal}  ({total - lost}/{total} ok)")
    for k, lab in (("a", "AM"), ("a+incl", "AM + inclinometer"), ("c", "(c) GT+noise"),
                   ("c+incl", "(c) GT+noise + inclinometer")):
        vals = goals.get(f"flip_{k}", [])
        shown = ", ".join(_fmt_pct(v) for v in vals) or "n/a (no ok fix)"
        print(f"  {lab}: ok fixes with yaw error > 5 deg at 7.5 m, per noise level: {shown}"
              + ("  (goal 0%)" if "incl" in k else ""))
    print(f"  full AM fix (10 images 1024x1024, detection + pose): median {statistics.median(goals['am_ms']):.1f} ms "
          f"(goal <= 10 ms): detection {statistics.median(goals['am_detect_ms']):.1f} ms, "
          f"pose {statistics.median(goals['am_pose_ms']):.1f} ms")
    if goals["dead_ms"]:
        print(f"  AM fix with one LED dead (three markers): median {statistics.median(goals['dead_ms']):.1f} ms")
    jn = statistics.median(a for a, _ in goals["jac_ms"])
    ja = statistics.median(b for _, b in goals["jac_ms"])
    print(f"  pose estimator alone, numerical vs analytic Jacobian: {jn:.2f} vs {ja:.2f} ms median "
          f"(same optimum: max position difference {goals.get('jac_diff_m', 0.0) * 1e9:.1f} nm)")
    if args.passive and args.passive_distances:
        _bench_passive_search(args, cm, base_rig, markers)
        if args.track_error:
            _bench_passive_tracking(args, cm, base_rig, markers)
    if args.faults:
        _bench_faults(args, cm, scene, base_rig, markers, est_incl, rng, est_pf if args.passive else None)
    if args.stacked:
        _bench_stacked(args, cm, scene, base_rig, markers, est, rng)
    if args.policy:
        _policy_goals(bench_policy.policy_table(args, scene, markers, _Scenario, _table,
                                                {"am": est_incl, "passive": est_pf}, rng))
    if args.heads:
        _head_goals(bench_policy.head_table(args, _table, head_mission))
    return 0


def _policy_goals(out: dict[str, Any]) -> None:
    print("goals (the policy's modes, measured in this run):")
    print("  a fix in every trial: " + ", ".join(f"{d:g} m {ok:.0f}%" for d, ok in out["ok"].items())
          + "  (goal 100% everywhere)")
    def ratio(d: float, r: float) -> str:
        iv = out["intervals"].get(d)
        return f"{d:g} m {r:.2f}" + (f" (90% {iv[0]:.2f}-{iv[1]:.2f})" if iv else "")

    print("  marker modes, median position error / joint optimum: "
          + ", ".join(ratio(d, r) for d, r in out["ratios"].items()) + "  (goal <= 1.2)")
    if out["passive_20"] is not None:
        med, yaw5 = out["passive_20"]
        print(f"  passive features at 20 m: median {med / 10:.1f} cm (goal <= 10 cm), yaw errors > 5 deg "
              f"{yaw5:.1f}% (goal <= 1%)")
    if out["am_ms"]:
        print(f"  single-sequence AM fix, detection + pose: median {statistics.median(out['am_ms']):.1f} ms "
              f"(goal <= 10 ms)")
    if out["passive_ms"]:
        print(f"  passive fix, detection + pose: median {statistics.median(out['passive_ms']):.1f} ms "
              f"(goal <= 100 ms)")


def _head_goals(out: dict[Any, float]) -> None:
    print("goals (the head, measured in this run):")
    for d in sorted({d for d, _ in out}):
        cal, nom, true = out[(d, "calibrated")], out[(d, "nominal")], out[(d, "true")]
        print(f"  {d:g} m: median position error calibrated {cal:.1f} mm, nominal {nom:.1f} mm, true {true:.1f} mm; "
              f"calibrated / true {cal / true:.2f} (goal <= 1.2), nominal / true {nom / true:.2f} "
              f"(must be measurably worse; no fix counts as worse)")


def _passive_terrain(seed: int) -> tuple[np.ndarray, tuple[float, float]]:
    """Terrain for the far passive-feature trials: the same relief as :func:`_terrain` (a few cm,
    ~0.8 m features) on 30 x 26 m, so that a rover 20 m out stands on terrain, not on its border."""
    import cv2

    rng = np.random.default_rng(seed + 1000)
    n = rng.standard_normal((33, 38)).astype(np.float32)
    return cv2.resize(n, (601, 521), interpolation=cv2.INTER_CUBIC) * 0.04, (-3.0, -13.0)


def passive_scene(seed: int):
    """The scene of the passive-feature search trials (bench and tests)."""
    heights, origin = _passive_terrain(seed)
    return sim_render.SceneRenderer(heights, 0.05, origin, [], seed=seed)


def passive_trial(cm, scene, rig, d: float, rng, pred_error: tuple[float, float] = (0.3, 20.0)):
    """One search trial: a scenario whose prediction is ``pred_error`` (m, deg) off and its LED-off
    frames, rendered in the region of interest the prediction and its uncertainty give."""
    from nkauto_vision.passive import prediction_windows

    sc = _Scenario(cm, scene, rig, d, rng, pred_offset_m=pred_error[0], pred_offset_deg=pred_error[1])
    wins = prediction_windows(rig, sc.v_pred, sc.gravity, pred_error_m=pred_error[0], pred_error_deg=pred_error[1])
    frames = sim_render.render_sequence(scene, rig, sc.R_ws, sc.P_h, sc.body, rng, windows=wins, n_leds=0)
    return sc, frames


def _accuracy_cells(results: list) -> tuple[str, ...]:
    """Table cells of a method's trials (position, yaw errors of each fix; None: no fix): trials,
    fix %, position median and 95th percentile (mm), yaw median (deg), share over 5 deg."""
    good = [r for r in results if r is not None]
    pos = np.array([g[0] for g in good]) * 1e3
    yaw = np.array([g[1] for g in good])
    nan = float("nan")
    return (str(len(results)), f"{100 * len(good) / max(1, len(results)):.0f}",
            f"{np.median(pos) if len(pos) else nan:.1f}", f"{_pct(pos, 95):.1f}",
            f"{np.median(yaw) if len(yaw) else nan:.2f}", f"{100 * np.mean(yaw > 5) if len(yaw) else nan:.1f}")


def _bench_passive_search(args, cm, base_rig, markers) -> None:
    """(e) The passive-feature search from a prediction ``--prediction-error`` off, at
    ``--passive-distances``, nominal noise, inclinometer; (e0) the chamfer refinement it replaces,
    on the same frames (its time is the reference of the goal "<= 100 ms a fix")."""
    from nkauto_vision.passive import PassiveFeaturePerception

    err_m, err_deg = (float(x) for x in args.prediction_error.split(","))
    rig = cm.with_noise(base_rig, 8.0)
    scene = passive_scene(args.seed)
    rng = np.random.default_rng(args.seed + 7)
    new = PassiveFeaturePerception(pred_error_m=err_m, pred_error_deg=err_deg)
    old = PassiveFeaturePerception(search=False)
    trials = args.passive_trials or args.trials
    rows: list[tuple[str, ...]] = [("dist m", "method", "trials", "fix %", "pos med mm", "pos p95 mm",
                                    "yaw med deg", ">5deg %", "NEES pos med", "|yaw|/sig med", "ms/fix")]
    ratios: list[tuple[float, float, float]] = []
    refusals: dict[float, list[str]] = {}
    print(f"passive search: {trials} trials per distance, prediction {err_m:g} m / {err_deg:g} deg off, 8 DN, "
          "inclinometer", file=sys.stderr)
    for d in (float(x) for x in args.passive_distances.split(",")):
        res: dict[str, list] = {"e": [], "e0": []}
        ms: dict[str, list[float]] = {"e": [], "e0": []}
        for _ in range(trials):
            sc, frames = passive_trial(cm, scene, rig, d, rng, (err_m, err_deg))
            for k, per in (("e", new), ("e0", old)):
                if k == "e0" and not args.passive_baseline:
                    continue
                # the prior stereo_pose gives a prediction this far off: half its window
                prior = (err_m / 2, err_deg / 2) if k == "e" else None
                t0 = time.perf_counter()
                loc = per.localise(frames, rig, markers, v_pred=sc.v_pred, gravity=sc.gravity, R_ws=sc.R_ws,
                                   P_h=sc.P_h, prior=prior)
                ms[k].append((time.perf_counter() - t0) * 1e3)
                err = _fix_errors(sc, loc)
                if err is None:
                    res[k].append(None)
                    if k == "e":
                        refusals.setdefault(d, []).append(loc.status)
                    continue
                nees = yaw_n = float("nan")
                if loc.pose is not None and loc.pose.cov is not None and loc.pose.p is not None:
                    e = np.asarray(loc.pose.p) - sc.p_true
                    nees = float(e @ np.linalg.solve(loc.pose.cov[3:6, 3:6], e))
                if loc.world_cov is not None and loc.world is not None:
                    yaw_n = abs(_wrap(loc.world[2] - sc.body.yaw)) / math.sqrt(loc.world_cov[2, 2])
                res[k].append((*err, nees, yaw_n))
            print(".", end="", file=sys.stderr, flush=True)
        for k, lab in (("e", "(e) passive search"), ("e0", "(e0) chamfer refine (before)")):
            if not res[k]:
                continue
            good = [r for r in res[k] if r is not None]
            nees_a = np.array([g[2] for g in good])
            yn_a = np.array([g[3] for g in good])
            nan = float("nan")
            rows.append((f"{d:g}", lab, *_accuracy_cells(res[k]),
                         f"{np.nanmedian(nees_a) if k == 'e' and len(nees_a) else nan:.2f}",
                         f"{np.nanmedian(yn_a) if k == 'e' and len(yn_a) else nan:.2f}",
                         f"{statistics.median(ms[k]):.0f}"))
        if ms["e"] and ms["e0"]:
            ratios.append((d, statistics.median(ms["e"]), statistics.median(ms["e0"])))
        print(f" {d:g} m done", file=sys.stderr)
    print()
    print(f"passive-feature search: prediction {err_m:g} m / {err_deg:g} deg off (random directions), nominal noise "
          f"8 DN, inclinometer; LED-off frames in the prediction's region of interest; NEES: position error "
          f"squared over its covariance (3 dof: median 2.37 if honest); |yaw|/sig: median 0.67 if honest")
    print(_table(rows))
    for d, a, b in ratios:
        print(f"  {d:g} m: search {a:.0f} ms vs chamfer refinement {b:.0f} ms a fix in the same run: ratio {a / b:.2f}")
    if ratios:
        a = statistics.median(r[1] for r in ratios)
        b = statistics.median(r[2] for r in ratios)
        print(f"  all distances: median {a:.0f} vs {b:.0f} ms, ratio {a / b:.2f} (goal <= 100 ms where the "
              f"refinement took 550-850 ms: ratio <= ~0.15)")
    bench_policy.print_refusals(refusals, example_chars=90)


def _ippe_left(rig, markers, centroids: dict[int, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Baseline (b): OpenCV solvePnP IPPE on the left camera's centroids, as an SCS pose (R, p)."""
    import cv2

    ids = sorted(centroids)
    _, rv, tv = cv2.solvePnP(markers[ids], np.array([centroids[i] for i in ids]), rig.left.K, rig.left.dist,
                             flags=cv2.SOLVEPNP_IPPE)
    Rc = cv2.Rodrigues(rv)[0]
    return rig.left.R.T @ Rc, rig.left.R.T @ (tv.ravel() - rig.left.t)


def _bench_stacked(args, cm, scene, rig, markers, est, rng) -> None:
    """Off-line maximum precision at the nominal noise: the rover stands still while K flashing
    sequences are taken and averaged (detect_markers stacks them), against solvePnP IPPE on the
    same stacked centroids."""
    rig = cm.with_noise(rig, args.stack_noise)
    rows = [("dist m", "noise DN", "sequences", "trials", "AM ok %", "AM pos med mm", "IPPE pos med mm",
             "(a)/(b)", "s/fix incl. rendering")]
    for item in args.stacked.split(","):
        d_text, k_text = item.split(":")
        d, k = float(d_text), int(k_text)
        am, ippe, t_fix = [], [], []
        for _ in range(args.stack_trials):
            sc = _Scenario(cm, scene, rig, d, rng)
            t0 = time.perf_counter()
            frames = [f for _ in range(k)
                      for f in sim_render.render_sequence(scene, rig, sc.R_ws, sc.P_h, sc.body, rng)]
            loc = est.localise(frames, rig, markers, v_pred=sc.v_pred)
            t_fix.append(time.perf_counter() - t0)
            am.append(sc.errors(loc.pose.R, loc.pose.p)[0] * 1e3 if loc.ok else None)
            cl = loc.detection.centroids.get("left", {}) if loc.detection else {}
            ids = sorted(cl)
            if loc.ok and len(ids) >= 4:
                ippe.append(sc.errors(*_ippe_left(rig, markers, cl))[0] * 1e3)
        good = [e for e in am if e is not None]
        ma = statistics.median(good) if good else float("nan")
        mb = statistics.median(ippe) if ippe else float("nan")
        rows.append((f"{d:g}", f"{args.stack_noise:g}", str(k), str(args.stack_trials),
                     f"{100 * len(good) / args.stack_trials:.0f}", f"{ma:.2f}", f"{mb:.2f}",
                     f"{ma / mb:.2f}" if good and ippe else "-", f"{statistics.median(t_fix):.2f}"))
        print(f"  stacked: {d:g} m, {k} sequences done", file=sys.stderr)
    print()
    print("off-line maximum precision: K flashing sequences of a standing rover averaged")
    print(_table(rows))


def _bench_faults(args, cm, scene, rig, markers, est, rng, est_pf=None) -> None:
    """Each injected image fault at 3 m: an image-quality fault must be flagged (never a silent
    wrong pose); a missing marker (dead LED, a rock in front of it) leaves a partial constellation
    that still gives a fix, which the example column describes."""
    rows = [("fault (3 m, nominal noise)", "trials", "AM flagged %", "silent > 5 cm", "worst silent mm",
             "AM ok pos med mm", "PF ok %", "PF pos med mm", "example AM status")]
    for name in ("none", "dead_led", "vibration", "illumination", "overexposure", "occluding_rock"):
        flagged, silent, worst, example = 0, 0, 0.0, ""
        pf_err, am_err = [], []
        for _ in range(args.fault_trials):
            sc = _Scenario(cm, scene, rig, 3.0, rng)
            faults = make_fault(cm, name, sc, rng)
            frames = sim_render.render_sequence(scene, rig, sc.R_ws, sc.P_h, sc.body, rng, faults=faults)
            if est_pf is not None:
                lp = est_pf.localise(frames, rig, markers, v_pred=sc.v_pred, gravity=sc.gravity)
                if lp.ok:
                    pf_err.append(sc.errors(lp.pose.R, lp.pose.p)[0] * 1e3)
            loc = est.localise(frames, rig, markers, v_pred=sc.v_pred, gravity=sc.gravity)
            if not loc.ok:
                flagged += 1
                example = example or loc.status[:70]
            else:
                e = sc.errors(loc.pose.R, loc.pose.p)[0]
                am_err.append(e * 1e3)
                worst = max(worst, e * 1e3)
                silent += e > 0.05
                if len(loc.pose.markers_used) < len(markers) or set(loc.pose.used.get("left", [])) != set(
                        loc.pose.used.get("right", [])):
                    example = example or f"ok, {loc.pose.detail}"
        rows.append((name, str(args.fault_trials), f"{100 * flagged / args.fault_trials:.0f}", str(silent),
                     f"{worst:.1f}", f"{statistics.median(am_err):.1f}" if am_err else "-",
                     f"{100 * len(pf_err) / args.fault_trials:.0f}" if est_pf else "-",
                     f"{statistics.median(pf_err):.1f}" if pf_err else "-", example[:60]))
    print()
    print(_table(rows))


def make_fault(cm, name: str, sc, rng):
    """An injected image fault for scenario ``sc`` (shared by the bench and the tests)."""
    if name == "none":
        return None
    if name == "dead_led":
        return sim_render.ImageFaults(dead_leds=(int(rng.integers(0, 4)),))
    if name == "vibration":
        return sim_render.ImageFaults(vibration_px=1.0)
    if name == "illumination":
        return sim_render.ImageFaults(illumination_gain=0.8)
    if name == "overexposure":
        return sim_render.ImageFaults(overexposure=200.0)
    if name == "occluding_rock":
        # a rock 15 cm in front of one marker on its line of sight, wide and tall enough for both cameras
        m = sc.body.markers_world()[int(rng.integers(0, 4))]
        v = sc.P_h - m
        c = m + v * (0.15 / np.linalg.norm(v[:2]))
        ang = np.linspace(0, 2 * np.pi, 9)[:-1]
        poly = c[:2] + 0.045 * np.column_stack([np.cos(ang), np.sin(ang)])
        return sim_render.ImageFaults(occluders=[(poly, float(c[2] - sc.body.z + 0.04))])
    raise ValueError(name)


def _bench_passive_tracking(args, cm, base_rig, markers) -> None:
    """(f) Passive tracking: from a close prediction (``--track-error``, what stereo_pose has after a
    good fix and a few centimetres of dead reckoning) the full search and the tracked refinement
    (``SearchOptions.track``) on the same frames, rendered in the window stereo_pose reads out."""
    from nkauto_vision.localiser import PASSIVE_MIN_ERROR, passive_prior, passive_track_bound
    from nkauto_vision.passive import PassiveFeaturePerception, prediction_windows

    err_m, err_deg = (float(x) for x in args.track_error.split(","))
    rig = cm.with_noise(base_rig, 8.0)
    scene = passive_scene(args.seed)
    rng = np.random.default_rng(args.seed + 11)
    per = PassiveFeaturePerception(pred_error_m=PASSIVE_MIN_ERROR[0], pred_error_deg=PASSIVE_MIN_ERROR[1])
    # stereo_pose's search window after a fix and 25 mm of straight driving (a fix every 5 s at 5 mm/s)
    search = {"gate_m": 0.0325, "heading_span_deg": 12.0}
    prior, track = passive_prior(search), passive_track_bound(search)
    assert prior is not None and prior[0] is not None and prior[1] is not None and track is not None
    trials = args.passive_trials or args.trials
    rows: list[tuple[str, ...]] = [("dist m", "method", "trials", "fix %", "pos med mm", "pos p95 mm",
                                    "yaw med deg", ">5deg %", "tracked %", "ms/fix")]
    print(f"passive tracking: {trials} trials per distance, prediction {err_m:g} m / {err_deg:g} deg off",
          file=sys.stderr)
    for d in (float(x) for x in args.passive_distances.split(",")):
        res: dict[str, list] = {"full": [], "track": []}
        ms: dict[str, list[float]] = {"full": [], "track": []}
        kept = 0
        for _ in range(trials):
            sc = _Scenario(cm, scene, rig, d, rng, pred_offset_m=err_m, pred_offset_deg=err_deg)
            wins = prediction_windows(rig, sc.v_pred, sc.gravity, pred_error_m=PASSIVE_MIN_ERROR[0],
                                      pred_error_deg=PASSIVE_MIN_ERROR[1])
            frames = sim_render.render_sequence(scene, rig, sc.R_ws, sc.P_h, sc.body, rng, windows=wins, n_leds=0)
            for k in ("full", "track"):
                t0 = time.perf_counter()
                loc = per.localise(frames, rig, markers, v_pred=sc.v_pred, gravity=sc.gravity, R_ws=sc.R_ws,
                                   P_h=sc.P_h, prior=prior, track=track if k == "track" else None)
                ms[k].append((time.perf_counter() - t0) * 1e3)
                res[k].append(_fix_errors(sc, loc))
                if k == "track" and loc.pose is not None and loc.pose.info.get("tracked"):
                    kept += 1
            print(".", end="", file=sys.stderr, flush=True)
        for k, lab in (("full", "(f) full search"), ("track", "(f) tracked")):
            rows.append((f"{d:g}", lab, *_accuracy_cells(res[k]),
                         f"{100 * kept / trials:.0f}" if k == "track" else "-", f"{statistics.median(ms[k]):.1f}"))
        print(f" {d:g} m done", file=sys.stderr)
    print()
    print(f"passive tracking: prediction {err_m:g} m / {err_deg:g} deg off (random directions), 8 DN, inclinometer, "
          f"prior {prior[0] * 100:.2f} cm / {prior[1]:g} deg; tracked: refined from the prediction, kept within "
          f"{track[0]:g} m / {track[1]:g} deg when plausible, else the full search; same frames for both")
    print(_table(rows))


def add_commands(commands: Commands) -> None:
    b = commands.add_bench("localisation", "pose accuracy and speed of the vision pipeline vs baselines",
                           bench_localisation)
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--trials", type=int, default=20)
    b.add_argument("--distances", default="1.6,3,5,7.5")
    b.add_argument("--noise", default="2,8", help="pixel noise levels (grey levels), comma-separated; 8 is the "
                   "nominal camera (marker SNR 1 at 7.5 m), 2 a four times quieter one (e.g. 16 frames averaged)")
    b.add_argument("--no-passive", dest="passive", action="store_false",
                   help="skip (d) passive features and the passive search table (e)")
    b.add_argument("--passive-distances", default="10,15,20", metavar="D,...",
                   help="slant distances (m) of the passive-feature search table (e), e.g. 1.6,3,5,7.5,10,15,20; "
                        "empty: no table")
    b.add_argument("--prediction-error", default="0.3,20", metavar="M,DEG",
                   help="how far the prediction of table (e) is off: metres (random horizontal direction), degrees "
                        "of yaw (random side)")
    b.add_argument("--passive-trials", type=int, default=0, help="trials per distance of table (e) (default --trials)")
    b.add_argument("--track-error", default="0.03,3", metavar="M,DEG",
                   help="table (f), passive tracking against the full search: how far the close prediction is off "
                        "(empty: no table)")
    b.add_argument("--no-passive-baseline", dest="passive_baseline", action="store_false",
                   help="table (e) without the chamfer refinement (e0) it is timed against")
    b.add_argument("--no-faults", dest="faults", action="store_false", help="skip the injected-fault table")
    b.add_argument("--no-dead-led", dest="dead_led", action="store_false",
                   help="skip the (a) row with one LED dead (a second rendering of each trial)")
    b.add_argument("--fault-trials", type=int, default=10)
    b.add_argument("--stacked", metavar="D:K,...", default="",
                   help="also the off-line maximum-precision table: at distance D (m) average K sequences, "
                        "e.g. 5:8,7.5:25 (slow: K renderings per fix)")
    b.add_argument("--stack-noise", type=float, default=8.0, help="pixel noise of the stacked table (DN)")
    b.add_argument("--stack-trials", type=int, default=6)
    b.add_argument("--no-policy", dest="policy", action="store_false",
                   help="skip the range-policy table (the mode stereo_pose picks at each distance)")
    b.add_argument("--policy-distances", default="1.6,3,5,7.5,10,15,20", metavar="D,...")
    b.add_argument("--policy-trials", type=int, default=20)
    b.add_argument("--policy-noise", type=float, default=8.0, help="pixel noise of the policy table (DN)")
    b.add_argument("--min-snr", type=float, default=3.0, help="the policy's min_snr (stereo_pose option)")
    b.add_argument("--max-sequences", type=int, default=16, help="the policy's max_sequences")
    b.add_argument("--no-heads", dest="heads", action="store_false",
                   help="skip the calibrated / nominal / true head table (in the loop, slow)")
    b.add_argument("--head-mission", default="missions/far_sites.yaml", metavar="MISSION.yaml",
                   help="the mission whose perturbed head and calibration the head table uses")
    b.add_argument("--head-distances", default="5,10", metavar="D,...")
    b.add_argument("--head-trials", type=int, default=10)
