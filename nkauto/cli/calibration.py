"""``nkauto calibrate PANORAMA_DIR`` and ``nkauto bench calibration`` (seed section 3).

Registered by :mod:`nkauto.cli` through ``COMMAND_MODULES``; bad input raises
:class:`~nkauto.errors.UserError` (one line on stderr, exit status 2).
"""
from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from nkauto.contract.roles import Commands
from nkauto.errors import UserError


def _progress(quiet: bool):
    if quiet:
        return None
    return lambda msg: print(msg, file=sys.stderr, flush=True)


def describe(rig, ptu, ptu_result=None) -> list[str]:
    """Readable lines of a calibrated head (angles in degrees)."""
    from nkauto.camera import R_to_rpy
    from nkauto.ground.calibration.relative import relative_pose, rotvec

    R, t = relative_pose(rig)
    rv = np.degrees(rotvec(R))
    lines = [f"baseline {np.linalg.norm(t):.4f} m (fixed to the nominal length)",
             f"right from left: rotation {np.linalg.norm(rv):.4f} deg "
             f"about [{rv[0]:+.4f}, {rv[1]:+.4f}, {rv[2]:+.4f}] deg "
             f"(rotation vector), t = [{t[0]:+.5f}, {t[1]:+.5f}, {t[2]:+.5f}] m"]
    for w, c in rig.cameras.items():
        r, p, y = np.degrees(R_to_rpy(c.R.T))
        lines.append(f"{w:>5} camera in the SCS (Z-Y-X angles about the SCS axes): x {r:+.4f}  y {p:+.4f}  "
                     f"z {y:+.4f} deg,  centre "
                     f"[{c.centre_scs[0]:+.5f}, {c.centre_scs[1]:+.5f}, {c.centre_scs[2]:+.5f}] m")
    lines.append(f"PTU: tilt offset {math.degrees(ptu.tilt_offset_rad):+.4f} deg, axis skew "
                 f"{math.degrees(ptu.axis_skew_rad):+.4f} deg (pan axis = lander vertical, pan 0 = lander x)")
    if ptu_result is not None:
        a, b = ptu_result.tilt_axis_ih, ptu_result.pan_axis_ih
        lines.append(f"axes in the Imaging Head frame: tilt [{a[0]:+.6f}, {a[1]:+.6f}, {a[2]:+.6f}], "
                     f"pan at tilt 0 [{b[0]:+.6f}, {b[1]:+.6f}, {b[2]:+.6f}]")
    return lines


def cmd_calibrate(args: Any) -> int:
    from nkauto.camera.panorama import load_panorama, save_calibration
    from nkauto.ground.calibration.head import axes_of, calibrate_head
    from nkauto.ground.calibration.relative import (
        angle_deg,
        direction_error_deg,
        relative_pose,
    )

    if args.iterations < 1:
        raise UserError(f"--iterations: must be >= 1, got {args.iterations}")
    pano = load_panorama(args.panorama)
    truth_axes = axes_of(pano.truth["rig"], pano.truth["ptu"]) if pano.truth else None
    cal = calibrate_head(pano, seed=args.seed, iterations=args.iterations, progress=_progress(args.quiet),
                         truth_axes=truth_axes)
    res = cal.ptu_result
    for line in describe(cal.rig, cal.ptu, res):
        print(line)
    print(f"{'iteration':>9} {'axis change (deg)':>18}"
          + ("  tilt err  pan err (deg, vs truth.yaml)" if truth_axes else ""))
    for h in res.history:
        ch = "-" if "change_deg" not in h else f"{h['change_deg']:.5f}"
        extra = f"  {h['tilt_error_deg']:8.4f} {h['pan_error_deg']:8.4f}" if truth_axes else ""
        print(f"{h['iteration']:>9} {ch:>18}{extra}")
    if pano.truth:
        Rt, tt = relative_pose(pano.truth["rig"])
        R, t = relative_pose(cal.rig)
        print(f"against truth.yaml: relative rotation error {angle_deg(R, Rt):.4f} deg, translation direction error "
              f"{direction_error_deg(t, tt):.4f} deg")
    out = Path(args.output) if args.output else Path(args.panorama) / "calibration.yaml"
    rel = cal.relative
    report = {"stereo_inliers": rel.n_inliers, "stereo_matches": rel.n_matches, "epipolar_rms_px": round(rel.rms_px, 4),
              "view_pairs": len(res.pairs), "iterations": len(res.history),
              "tilt_axis_ih": [round(float(x), 8) for x in res.tilt_axis_ih],
              "pan_axis_ih": [round(float(x), 8) for x in res.pan_axis_ih]}
    save_calibration(cal.rig, cal.ptu, out, report)
    print(f"wrote {out}")
    return 0


#: the Imaging Head's sensor (seed Tables 2 and 3): a mission's head is calibrated at this size
FULL_SENSOR = "1024x1024"


def cmd_panorama(args: Any) -> int:
    from nkauto.camera.panorama import save_panorama
    from nkauto.camera.rig import stereo_rig
    from nkauto.sim.panorama import (
        acquire_panorama,
        panorama_terrain,
        perturbed_rig_and_ptu,
        true_head_of,
    )

    target = args.output_opt or args.output
    if not target:
        raise UserError("nkauto panorama: name the output directory (PANORAMA_DIR or -o PANORAMA_DIR)")

    size = args.size or (FULL_SENSOR if args.mission else "512x512")
    try:
        w, h = (int(x) for x in size.lower().split("x"))
    except ValueError:
        raise UserError(f"--size: expected WxH, e.g. 512x512, got {args.size!r}") from None
    tilts = _tilts(args.tilt, args.rings)
    if w < 32 or h < 32 or args.segments < 1 or not 1 <= args.rings <= 4:
        raise UserError("--size must be at least 32x32, --segments >= 1, --rings 1 to 4")
    if args.world and not args.mission:
        raise UserError("--world images a mission's own world: name it with --mission MISSION.yaml")
    f = args.f if args.f is not None else 1250.0 * w / 512.0
    head_m = (0.0, 0.0, 1.5)
    about = ""
    if args.mission:
        # the mission's own simulated head (its seeded perturbation), at the panorama's size
        from nkauto.mission import load_mission

        world = load_mission(args.mission).world
        rt, pt = true_head_of(world.imaging_head_perturbation, f_px=f, image_size=(w, h))
        rn = stereo_rig(f_px=f, image_size=(w, h))
        head_m = (0.0, 0.0, world.imaging_head_height_m)
        about = f", the Imaging Head of {args.mission}"
    else:
        rt, pt, rn = perturbed_rig_and_ptu(args.seed, f_px=f, image_size=(w, h))
    terrain = args.terrain
    if args.world:
        # the mission's own ground with its rocks, seen from the Imaging Head on the lander
        from nkauto.terrain.dem import dem_from_world

        dem = dem_from_world(world, min(0.05, world.terrain.resolution_m))
        heights, res, origin = dem.heights.astype(np.float32), dem.resolution, dem.origin
        lx, ly = world.lander.position_m
        j, i = dem.cell(lx, ly)
        head_m = (float(lx), float(ly), float(dem.heights[j, i]) + float(world.imaging_head_height_m))
        terrain = "the mission's own"
    else:
        heights, res, origin = panorama_terrain(args.terrain, args.seed)
    pano = acquire_panorama(heights, res, origin, rings=args.rings, segments=args.segments, rig_true=rt, ptu_true=pt,
                            rig_nominal=rn, seed=args.seed, image_size=(w, h), f_px=f, head_position_m=head_m,
                            pan_start_deg=args.pan_start, tilt_deg=tilts,
                            progress=_progress(args.quiet))
    if args.no_truth:
        pano.truth = None
    out = save_panorama(pano, target)
    print(f"wrote {out}: {len(pano.views)} stereo pairs ({args.rings} rings x {args.segments} segments), {w}x{h} px, "
          f"f {f:.0f} px, {terrain} terrain{about}" + ("" if args.no_truth else ", with truth.yaml"))
    return 0


def _tilts(text: str | None, rings: int) -> list[float]:
    """The tilt of each ring in degrees from ``--tilt`` (default -35, -21 for two rings)."""
    if text is None:
        default = [-35.0, -21.0, -49.0, -7.0]
        return default[:max(rings, 1)]
    try:
        tilts = [float(v) for v in text.split(",")]
    except ValueError:
        raise UserError(f"--tilt: expected degrees separated by commas, e.g. -20,-8, got {text!r}") from None
    if len(tilts) != rings or not all(-89.0 <= t <= 0.0 for t in tilts):
        raise UserError(f"--tilt: one tilt per ring ({rings}), each from -89 to 0 degrees, got {text!r}")
    return tilts


def cmd_bench_calibration(args: Any) -> int:
    from nkauto.bench.calibration import run

    return run(args)


def add_commands(commands: Commands) -> None:
    p = commands.add("calibrate", "calibrate the Imaging Head (cameras, pan and tilt axes) from a panorama",
                     cmd_calibrate)
    p.add_argument("panorama", metavar="PANORAMA_DIR", help="panorama directory (see docs/calibration.md)")
    p.add_argument("-o", "--output", metavar="FILE.yaml", help="where to write the calibration "
                   "(default PANORAMA_DIR/calibration.yaml)")
    p.add_argument("--iterations", type=int, default=3, help="pan/tilt alternations (seed: three suffice)")
    p.add_argument("--seed", type=int, default=0, help="RANSAC seed")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")

    a = commands.add("panorama", "render a simulated Imaging Head panorama (disturbed head) into a "
                              "PANORAMA_DIR", cmd_panorama)
    a.add_argument("output", metavar="PANORAMA_DIR", nargs="?", help="where to write it (or -o)")
    a.add_argument("-o", "--output", dest="output_opt", metavar="PANORAMA_DIR", help="same as the positional argument")
    a.add_argument("--seed", type=int, default=0, help="head disturbance, terrain, texture and noise")
    a.add_argument("--mission", metavar="MISSION.yaml", help="image that mission's simulated Imaging Head (its "
                   "world.imaging_head perturbation and height) instead of one disturbed with --seed")
    a.add_argument("--terrain", choices=("relief", "planar"), default="relief")
    a.add_argument("--rings", type=int, default=2)
    a.add_argument("--segments", type=int, default=6, help="segments per ring, 15 deg apart (24: all round)")
    a.add_argument("--tilt", metavar="DEG,...", help="tilt of each ring in degrees, e.g. -20,-8 (default -35,-21)")
    a.add_argument("--pan-start", type=float, default=-37.5, metavar="DEG", help="pan of the first segment")
    a.add_argument("--world", action="store_true", help="image the mission's own world (its terrain and rocks, "
                   "from its lander) instead of a calibration terrain: the panorama the ground builds its DEM "
                   "from (`nkauto terrain`, then the mission's ground.dem)")
    a.add_argument("--size", metavar="WxH", help="image size (default 512x512, renders in seconds; with --mission "
                   f"the head's own sensor, {FULL_SENSOR}: at full resolution the calibration's weak mode, the "
                   "cameras' vergence, is several times better, which triangulation far out needs)")
    a.add_argument("--f", type=float, help="focal length in pixels (default: 23.2 deg field of view)")
    a.add_argument("--no-truth", action="store_true", help="leave out truth.yaml")
    a.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")

    b = commands.add_bench("calibration", "terrain-only calibration: combined segments vs one pair "
                           "(findEssentialMat), planar terrain, pan/tilt axes per iteration", cmd_bench_calibration)
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--noise", type=float, default=0.5, help="feature position noise (px, 1 sigma)")
    b.add_argument("--segments", type=int, default=8, help="segments per ring (15 deg apart)")
    b.add_argument("--draws", type=int, default=5, help="noise draws for the spread of the combined result")
    b.add_argument("--iterations", type=int, default=4)
    b.add_argument("--save", metavar="DIR", help="also write the textured panorama there")
    b.add_argument("--out", default="out/bench_calibration", help="folder for the plot")
