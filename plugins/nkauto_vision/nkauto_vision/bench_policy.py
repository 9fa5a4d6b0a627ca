"""Two tables of ``nkauto bench localisation``: the range policy over the whole range, and the
head the localiser believes (calibrated, nominal, true) on a perturbed head.

**Policy** (synthetic trials of :mod:`.bench`, the nominal head, ``--policy-noise`` DN): at each
distance the mode that :class:`~.policy.RangePolicy` picks for the nominal head (one sequence,
K stacked sequences of a standing rover, or passive features), its share of fixes, position and
yaw errors, and the milliseconds of detection and pose (the rendering apart). For the marker
modes the median is set against the joint stereo least-squares optimum for centroids as noisy as
the detected ones. Each fix gets the search window stereo_pose has right after a good fix.

**Heads** (in the loop: ``missions/far_sites.yaml``'s world and its perturbed Imaging Head,
the ``stereo_pose`` localiser on the simulated rover interface, the rover driving at full
speed): the same trials localised with the calibration the mission names (after the baseline
measured from the markers at the mission's start, as in a dry run), with the nominal head, and
with the true head (what no flight code may know: the reference).
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import sys
import time
from typing import Any

import numpy as np

from nkauto.api import Build
from nkauto.api import camera as cm
from nkauto.api import sim as sim_render
from nkauto_vision import pose
from nkauto_vision.localiser import SEARCH_BASE_M, SEARCH_BASE_RAD
from nkauto_vision.policy import RangePolicy

#: the search window stereo_pose has right after a good fix (the trials' prediction is 1 cm / 1 deg
#: off, inside it): the marker gate and headings as in a mission, and the passive search's prior
FRESH_SEARCH = {"gate_m": SEARCH_BASE_M, "heading_span_deg": math.degrees(SEARCH_BASE_RAD)}


def _row_stats(errors: list[tuple[float, float] | None]) -> tuple[str, str, str, str, list[float]]:
    """(ok %, median mm, p95 mm, yaw > 5 deg %) of a list of (position m, yaw deg) or None."""
    good = [e for e in errors if e is not None]
    pos = np.array([g[0] for g in good]) * 1e3
    yaw = np.array([g[1] for g in good])
    ok = f"{100 * len(good) / max(1, len(errors)):.0f}"
    if not len(pos):
        return ok, "-", "-", "-", []
    return (ok, f"{np.median(pos):.2f}", f"{np.percentile(pos, 95):.2f}", f"{100 * np.mean(yaw > 5):.1f}",
            list(pos))


#: noise draws per trial for the joint-stereo optimum (its median is then ~3x steadier than the
#: pipeline's, whose trials are rendered)
OPTIMUM_DRAWS = 10


def _ratio_interval(pos: list[float], optimum_median: float, draws: int = 2000) -> tuple[float, float]:
    """5-95 % bootstrap interval of median(pos) / ``optimum_median``: how much of a ratio is the
    chance of a median over few trials (seeded: the same figures every run)."""
    rs = np.random.default_rng(0)
    a = np.asarray(pos, float)
    meds = np.median(a[rs.integers(0, len(a), (draws, len(a)))], axis=1) / optimum_median
    return float(np.percentile(meds, 5)), float(np.percentile(meds, 95))


def policy_table(args: argparse.Namespace, scene: Any, markers: np.ndarray, scenario: Any,
                 table: Any, estimators: dict[str, Any], rng: np.random.Generator) -> dict[str, Any]:
    """The policy's mode at each of ``args.policy_distances`` (see the module doc); returns the
    figures the goals are checked against."""
    rig = cm.with_noise(cm.stereo_rig(), args.policy_noise)
    policy = RangePolicy(rig, min_snr=args.min_snr, max_sequences=args.max_sequences)
    single, stacked = policy.limits_m()
    rows = [("dist m", "mode", "K", "ok %", "pos med mm", "pos p95 mm", ">5deg %", "opt med mm", "/opt",
             "/opt 90%", "detect ms", "pose ms", "render ms")]
    out: dict[str, Any] = {"ratios": {}, "ok": {}, "passive_20": None, "am_ms": [], "passive_ms": [],
                           "intervals": {}}
    refusals: dict[float, list[str]] = {}
    wrong: dict[float, list[str]] = {}   # ok fixes with a yaw error over 5 deg, and why
    fallbacks: dict[float, int] = {}   # stacked fixes whose markers failed: passive on the same capture
    for d in [float(x) for x in args.policy_distances.split(",")]:
        policy.forget()
        mode = policy.choose(d)
        k = mode.sequences
        errs: list[tuple[float, float] | None] = []
        opt: list[float] = []
        cerr: list[float] = []
        detect_ms, pose_ms, render_ms = [], [], []
        truths: list[tuple[Any, dict[str, Any]]] = []
        for _ in range(args.policy_trials):
            sc = scenario(cm, scene, rig, d, rng)
            t0 = time.perf_counter()
            frames: list[Any] = []
            truth: dict[str, Any] = {}
            for _ in range(k if mode.name == "am_stacked" else 1):
                f, truth = sim_render.render_sequence(scene, rig, sc.R_ws, sc.P_h, sc.body, rng, with_truth=True)
                frames.extend(f if mode.name != "passive" else [x for x in f if not x.leds_on])
            render_ms.append((time.perf_counter() - t0) * 1e3)
            est = estimators["passive" if mode.name == "passive" else "am"]
            t0 = time.perf_counter()
            loc = est.localise(frames, rig, markers, v_pred=sc.v_pred, gravity=sc.gravity, search=FRESH_SEARCH)
            if mode.name == "am_stacked" and not loc.ok:   # as stereo_pose: passive on the reference frames
                alt = estimators["passive"].localise([f for f in frames if not f.leds_on], rig, markers,
                                                     v_pred=sc.v_pred, gravity=sc.gravity, search=FRESH_SEARCH)
                fallbacks[d] = fallbacks.get(d, 0) + 1
                if alt.ok:
                    loc = alt
            total = (time.perf_counter() - t0) * 1e3
            detect_ms.append(loc.ms.get("detect", total))
            pose_ms.append(loc.ms.get("pose", 0.0))
            errs.append(sc.errors(loc.pose.R, loc.pose.p) if loc.ok and loc.pose is not None else None)
            if errs[-1] is None:
                refusals.setdefault(d, []).append(loc.status)
            elif errs[-1][1] > 5.0 and loc.pose is not None:   # what the search saw when it went wrong
                info = loc.pose.detail or {}
                second = info.get("second") or {}
                wrong.setdefault(d, []).append(
                    f"yaw {errs[-1][1]:.1f} deg, {errs[-1][0] * 1e3:.0f} mm off"
                    + (f"; broad minimum {info['broad']['yaw_deg']:.0f} deg / {info['broad']['m'] * 100:.0f} cm"
                       if info.get("broad") else "")
                    + (f"; runner-up chi2 +{second['dchi2']:.1f}" if "dchi2" in second else "")
                    + ("; the runner-up won on the fine level" if info.get("swapped") else ""))
            if mode.name != "passive" and loc.ok and loc.detection is not None:
                for cam in ("left", "right"):
                    for i, uv in loc.detection.centroids.get(cam, {}).items():
                        cerr.extend(np.array(uv) - truth[cam][i])
            truths.append((sc, truth))
        if mode.name != "passive":
            sig = float(np.sqrt(np.mean(np.square(cerr)))) if len(cerr) > 8 else float("nan")
            for sc, truth in truths if math.isfinite(sig) else []:
                true_uv = np.array([[truth[c][i] for i in range(len(markers))] for c in ("left", "right")])
                for _ in range(OPTIMUM_DRAWS):
                    meas = true_uv + rng.normal(0, sig, (2, len(markers), 2))
                    Ro, po = cm.vector_to_pose(pose.joint_optimum(rig, markers, meas, sc.v_true))
                    opt.append(sc.errors(Ro, po)[0] * 1e3)
        ok, med, p95, yaw5, pos = _row_stats(errs)
        om = statistics.median(opt) if opt else float("nan")
        ratio = float(np.median(pos)) / om if pos and opt else float("nan")
        spread = _ratio_interval(pos, om) if pos and opt else None
        rows.append((f"{d:g}", mode.name, str(k), ok, med, p95, yaw5, f"{om:.2f}" if opt else "-",
                     f"{ratio:.2f}" if opt and pos else "-",
                     f"{spread[0]:.2f}-{spread[1]:.2f}" if spread else "-", f"{statistics.median(detect_ms):.1f}",
                     f"{statistics.median(pose_ms):.1f}", f"{statistics.median(render_ms):.0f}"))
        out["ok"][d] = float(ok)
        if mode.name != "passive":
            out["ratios"][d] = ratio
            out["intervals"][d] = spread
            if mode.name == "am":
                out["am_ms"].extend(a + b for a, b in zip(detect_ms, pose_ms))
        else:
            out["passive_ms"].extend(a + b for a, b in zip(detect_ms, pose_ms))
            if abs(d - 20.0) < 1e-9 and pos:
                out["passive_20"] = (float(np.median(pos)), float(yaw5))
        print(f"  policy: {d:g} m ({mode.name}) done", file=sys.stderr)
    print()
    print(f"the range policy (min_snr {args.min_snr:g}, up to {args.max_sequences} sequences: one sequence to "
          f"{single:.1f} m, stacked to {stacked:.1f} m, passive beyond), {args.policy_noise:g} DN, "
          f"{args.policy_trials} trials per distance; detect/pose ms exclude rendering")
    print(table(rows))
    for d, n in fallbacks.items():
        print(f"  {d:g} m: the markers failed in {n} stacked fix(es): passive features on the same capture "
              f"(counted in the row; as stereo_pose does)")
    print_refusals(refusals)
    for d, lines in wrong.items():
        print(f"  {d:g} m: yaw errors over 5 deg: " + " | ".join(lines))
    return out


def print_refusals(refusals: dict[float, list[str]], example_chars: int = 100) -> None:
    """One line per distance: how many trials gave no fix, by the kind of their status
    (the text before its first colon), with an example status."""
    for d, statuses in refusals.items():
        kinds: dict[str, int] = {}
        for st in statuses:
            kinds[st.split(":")[0]] = kinds.get(st.split(":")[0], 0) + 1
        print(f"  {d:g} m: no fix in {len(statuses)} trial(s): " + ", ".join(f"{n} x {k}" for k, n in kinds.items())
              + f" (e.g. '{statuses[0][:example_chars]}')")


def head_table(args: argparse.Namespace, table: Any, prepared: Any) -> dict[tuple[float, str], float]:
    """Calibrated, nominal and true head on the mission's perturbed head (see the module doc);
    ``prepared``: ``args.head_mission`` loaded before the other tables run, so a bad file fails at once."""
    from nkauto.api import UserError
    from nkauto_vision.localiser import StereoPoseLocaliser

    mission = prepared.mission
    options = dict(prepared.options.get("stereo_pose") or {})
    if not options.get("calibration"):
        raise UserError(f"{args.head_mission}: plugins.options.stereo_pose names no calibration file")
    rover_kind = mission.plugins.get("rover") or "pymunk_world"

    def make_rover(world: Any, seed: int) -> Any:
        built = dataclasses.replace(mission, world=world)
        build = Build(rover_kind, {}, built, np.random.default_rng(seed))
        return prepared.host.registry("rover interface").make(rover_kind, build)

    def make_localiser(built: Any, opts: dict[str, Any]) -> StereoPoseLocaliser:
        return StereoPoseLocaliser(Build("stereo_pose", opts, built, np.random.default_rng(0)))

    rng = np.random.default_rng([args.seed, 7])
    # the calibrated head as a dry run has it: the file, then the baseline from the markers at the start
    start = make_rover(mission.world, args.seed)
    if not callable(getattr(start, "head_truth", None)):
        raise UserError(f"{args.head_mission}: the rover interface {rover_kind} is not simulated (no true head)")
    calibrated = make_localiser(mission, options)
    first = calibrated.fix(start, start.time_s)
    heads = {"calibrated": (calibrated.rig, calibrated.ptu), "nominal": (cm.stereo_rig(), cm.PTU()),
             "true": start.head_truth()}
    print(f"  heads: calibrated from {options['calibration']}, first fix {first.status}; "
          + "; ".join(calibrated.notes[1:]), file=sys.stderr)
    rows = [("dist m", "head", "trials", "ok %", "pos med mm", "pos p95 mm", ">5deg %", "mode", "example status")]
    out: dict[tuple[float, str], float] = {}
    for d in [float(x) for x in args.head_distances.split(",")]:
        errs: dict[str, list[tuple[float, float] | None]] = {h: [] for h in heads}
        modes: dict[str, set[str]] = {h: set() for h in heads}
        example: dict[str, str] = {h: "" for h in heads}
        for _ in range(args.head_trials):
            world = _place(mission.world, d, rng)
            placed = dataclasses.replace(mission, world=world)
            pred_noise = rng.normal(0.0, 1.0, 3) * (0.01, 0.01, math.radians(1.0))
            noise_seed = int(rng.integers(2**31))
            for name, (rig, ptu) in heads.items():
                rover = make_rover(world, noise_seed)
                rover.advance(1.0)  # settle on the ground
                loc = make_localiser(placed, {**options, "baseline_from_markers": False})
                loc.rig, loc.ptu = rig, ptu
                loc.policy.rig = rig
                truth0 = rover.ground_truth()
                loc.pred = [truth0.x + pred_noise[0], truth0.y + pred_noise[1], truth0.yaw + pred_noise[2]]
                loc.t_pred = rover.time_s
                rover.set_track_speeds(world.rover.max_speed_m_s, world.rover.max_speed_m_s)
                t0 = rover.time_s
                fix = loc.fix(rover, rover.time_s)
                truth1, t1 = rover.ground_truth(), rover.time_s
                modes[name].add(fix.mode)
                if not fix.ok:
                    errs[name].append(None)
                    example[name] = example[name] or fix.status[:58]
                    continue
                a = (fix.t_s - t0) / max(t1 - t0, 1e-9)  # the truth at the fix's time stamp
                tx, ty = truth0.x + a * (truth1.x - truth0.x), truth0.y + a * (truth1.y - truth0.y)
                tyaw = truth0.yaw + a * (truth1.yaw - truth0.yaw)
                errs[name].append((math.hypot(fix.x - tx, fix.y - ty),
                                   abs(math.degrees((fix.yaw - tyaw + math.pi) % (2 * math.pi) - math.pi))))
        for name in heads:
            ok, med, p95, yaw5, pos = _row_stats(errs[name])
            rows.append((f"{d:g}", name, str(args.head_trials), ok, med, p95, yaw5, ",".join(sorted(modes[name])),
                         example[name]))
            out[(d, name)] = float(np.median(pos)) if pos else float("nan")
        print(f"  heads: {d:g} m done", file=sys.stderr)
    print()
    print(f"the head the localiser believes, on the perturbed head of {args.head_mission} (in the loop: "
          f"stereo_pose on the simulated rover, driving at full speed; horizontal position error)")
    print(table(rows))
    return out


def _place(world: Any, d: float, rng: np.random.Generator) -> Any:
    """The world with the rover started at slant distance ``d`` from the Imaging Head (to the
    OCS origin, 9 cm above the ground), away from rocks, heading across the line of sight."""
    lx, ly = world.lander.position_m
    h = world.imaging_head_height_m + world.terrain.height_at(lx, ly)
    x0, x1, y0, y1 = _extent(world.terrain)
    for _ in range(200):
        az = math.radians(45.0) + rng.uniform(-0.5, 0.5)
        r = math.sqrt(max(0.25, d * d - (h - 0.09) ** 2))
        for _ in range(3):  # the ground under the rover moves its height: three corrections
            x, y = lx + r * math.cos(az), ly + r * math.sin(az)
            if not (x0 + 1 < x < x1 - 1 and y0 + 1 < y < y1 - 1):
                break
            dz = h - world.terrain.height_at(x, y) - 0.09
            r = math.sqrt(max(0.25, d * d - dz * dz))
        else:
            if all(math.hypot(x - k.center_m[0], y - k.center_m[1]) > 0.6 for k in _rocks(world)):
                rover = dataclasses.replace(world.rover, start_position_m=(x, y),
                                            start_heading_rad=az + math.pi / 2 + rng.uniform(-0.5, 0.5))
                return dataclasses.replace(world, rover=rover)
    raise RuntimeError(f"no free place {d:g} m from the Imaging Head on this terrain")


def _extent(terrain: Any) -> tuple[float, float, float, float]:
    h, w = terrain.heights.shape
    ox, oy = terrain.origin_m
    return ox, ox + w * terrain.resolution_m, oy, oy + h * terrain.resolution_m


def _rocks(world: Any) -> list[Any]:
    out = []
    for rock in world.rocks:
        c = getattr(rock, "center_m", None)
        if c is None and getattr(rock, "polygon_m", None) is not None:
            c = tuple(np.mean(np.asarray(rock.polygon_m), axis=0))
        if c is not None:
            out.append(argparse.Namespace(center_m=c))
    return out
