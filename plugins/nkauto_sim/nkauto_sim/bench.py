"""``nkauto bench capture``: what a capture through the Imaging Head seam costs against the
renderer's own flashing sequence of the same windows (the seam must not make fixes dearer).
``nkauto bench render``: what the image synthesis of one active-marker fix costs, by range."""
from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from nkauto.api import Build, CaptureRequest, Commands, load_prepared
from nkauto.api import camera as cm
from nkauto.api import sim as nksim

#: the gate round the projected markers of the benches' windows, pixels
GATE_PX = 40.0


def _marker_windows(rig, R_ws: np.ndarray, P_h: np.ndarray, body) -> dict[str, tuple[int, int, int, int]]:
    """Per camera the window round the projected markers of ``body``, ``GATE_PX`` each side."""
    windows = {}
    for cam in ("left", "right"):
        uv = rig.cameras[cam].project((body.markers_world() - P_h) @ R_ws)
        x0, y0 = np.floor(uv.min(axis=0) - GATE_PX).astype(int)
        x1, y1 = np.ceil(uv.max(axis=0) + GATE_PX).astype(int)
        windows[cam] = (int(x0), int(y0), int(x1 - x0), int(y1 - y0))
    return windows


def bench_capture(args: argparse.Namespace) -> int:
    """Median of ``--repeats`` standing captures (both cameras' marker ROIs, 5 exposures) of the
    mission's rover at its start, interleaved with ``render_sequence`` on the same windows."""
    prepared = load_prepared(args.mission)
    from nkauto_sim.rover import SimRover

    rover = prepared.host.registry("rover interface").make(
        "pymunk_world", Build("pymunk_world", {}, prepared.mission, np.random.default_rng(args.seed)))
    assert isinstance(rover, SimRover)
    head = rover._head
    body = head.body(rover.ground_truth())
    rover.set_ptu(*cm.PTU().point_at(head.position_m, body.ocs_origin_world))
    rig, ptu = rover.head_truth()
    R_ws = ptu.R_world_scs(*rover.ptu)
    windows = _marker_windows(cm.stereo_rig(), R_ws, head.position_m, body)
    req = CaptureRequest(windows=windows)
    rng = np.random.default_rng(args.seed)
    rover.capture_sequence(req)  # builds the scene and the ray table
    a, b = [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        rover.capture_sequence(req)
        a.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        nksim.render_sequence(head.scene, rig, R_ws, head.position_m, body, rng, windows=req.windows)
        b.append(time.perf_counter() - t0)
    capture, sequence = statistics.median(a) * 1e3, statistics.median(b) * 1e3
    dist = float(np.linalg.norm(body.ocs_origin_world - head.position_m))
    print(f"{args.mission}: rover {dist:.2f} m from the Imaging Head, ROIs "
          + ", ".join(f"{c} {w[2]}x{w[3]}" for c, w in windows.items()))
    print(f"standing capture through the seam {capture:.1f} ms, render_sequence {sequence:.1f} ms "
          f"(median of {args.repeats}, interleaved): ratio {capture / sequence:.2f}")
    return 0


def bench_render(args: argparse.Namespace) -> int:
    """Median time to synthesise one active-marker fix (both cameras' windows, the five
    exposures of a flashing sequence: reference and four LEDs, noise and quantisation) of the
    mission's rover at each of ``--ranges`` from the Imaging Head, driving (5 mm/s: the rover is
    redrawn per exposure) and standing (drawn once)."""
    import dataclasses

    prepared = load_prepared(args.mission)
    from nkauto_sim.rover import SimRover

    rover = prepared.host.registry("rover interface").make(
        "pymunk_world", Build("pymunk_world", {}, prepared.mission, np.random.default_rng(args.seed)))
    assert isinstance(rover, SimRover)
    head = rover._head
    scene, P_h = head.scene, head.position_m
    rig, _ = rover.head_truth()
    start = head.body(rover.ground_truth())
    away = start.ocs_origin_world[:2] - P_h[:2]
    away = away / max(float(np.linalg.norm(away)), 1e-9)
    leds = [(), (0,), (1,), (2,), (3,)]
    period_s = 0.07   # exposure 20 ms + readout 50 ms (CaptureRequest's defaults)
    rng = np.random.default_rng(args.seed)
    print(f"{args.mission}: one AM fix = 2 cameras x {len(leds)} exposures, windows the markers "
          f"+ {GATE_PX:.0f} px; median of {args.repeats} (goal: 3 ms)")
    print("  before: per-frame normal draws, each window's terrain ray-cast for every fix (the code before "
          "the noise bank and the terrain tiles); re-pointed: the terrain tiles cast afresh (the PTU moved since the "
          "last fix); held: the PTU's pointing held (its dead band), the tiles kept")
    cases = (("before", True, True), ("re-pointed", False, True), ("held", False, False))
    head_row = " ".join(f"{f'{m} {c}':>18}" for m in ("driving", "standing") for c, _, _ in cases)
    print(f"{'range m':>8} {'windows (px)':>18} {head_row}")
    ratios: list[float] = []
    for r in args.ranges:
        x, y = (P_h[:2] + r * away).tolist()
        body = dataclasses.replace(start, x=x, y=y, z=scene.ground_height(x, y))
        rover.set_ptu(*cm.PTU().point_at(P_h, body.ocs_origin_world))
        _, ptu = rover.head_truth()
        R_ws = ptu.R_world_scs(*rover.ptu)
        windows = _marker_windows(rig, R_ws, P_h, body)
        c, sn = math.cos(body.yaw), math.sin(body.yaw)
        step = 0.005 * period_s
        driving = [nksim.Exposure(on, dataclasses.replace(body, x=x + k * step * c, y=y + k * step * sn), k * period_s)
                   for k, on in enumerate(leds)]
        standing = [nksim.Exposure(on, body, k * period_s) for k, on in enumerate(leds)]
        nksim.render_exposures(scene, rig, R_ws, P_h, standing, rng, windows=windows)  # the ray table
        times: dict[tuple[str, str], list[float]] = {}
        for _ in range(args.repeats):
            for name, exposures in (("driving", driving), ("standing", standing)):
                for case, drawn, cold in cases:
                    scene.tile_terrain = case != "before"
                    if cold:
                        scene.forget_terrain()
                    t0 = time.perf_counter()
                    nksim.render_exposures(scene, rig, R_ws, P_h, exposures, rng, windows=windows, drawn_noise=drawn)
                    times.setdefault((name, case), []).append(time.perf_counter() - t0)
        scene.tile_terrain = True
        med = {k: statistics.median(v) * 1e3 for k, v in times.items()}
        ratios += [med[(m, "before")] / med[(m, "held")] for m in ("driving", "standing")]
        sizes = ", ".join(f"{w[2]}x{w[3]}" for w in windows.values())
        cells = " ".join(f"{med[(m, c)]:18.2f}" for m in ("driving", "standing") for c, _, _ in cases)
        print(f"{r:8.1f} {sizes:>18} {cells}")
    print(f"  before / held: {min(ratios):.1f}-{max(ratios):.1f}x faster in this run")
    return 0


def bench_hidden(args: argparse.Namespace) -> int:
    """Where the rover's markers are hidden from the Imaging Head by rocks (the renderer's line of
    sight against the rock prisms, at random points 2-15.5 m out), and how much of that a
    marker-height viewshed (:func:`nkauto.api.hidden_from_head`) predicts from the ground's DEM
    (the mission's ``ground.dem``) and from the simulated world's own DEM (rocks as prisms)."""
    from nkauto.api import dem_from_world, fill_unseen, hidden_from_head, load_dem

    prepared = load_prepared(args.mission)
    mission = prepared.mission
    from nkauto_sim.rover import SimRover

    rover = prepared.host.registry("rover interface").make(
        "pymunk_world", Build("pymunk_world", {}, mission, np.random.default_rng(args.seed)))
    assert isinstance(rover, SimRover)
    head = rover._head
    scene, P_h = head.scene, head.position_m
    g = np.random.default_rng(args.seed)
    r = np.sqrt(g.uniform(2.0 ** 2, 15.5 ** 2, args.points))
    a = g.uniform(-math.pi, math.pi, args.points)
    xy = P_h[:2] + np.c_[r * np.cos(a), r * np.sin(a)]
    height = args.marker_height
    truth = np.array([scene.occluded(np.array([x, y, scene.ground_height(x, y) + height]), P_h) for x, y in xy])
    dems = [("simulated world (rocks as prisms)", dem_from_world(mission.world, 0.05))]
    if mission.ground_dem is not None:
        dems.insert(0, (f"ground DEM {mission.ground_dem.name}", load_dem(mission.ground_dem)))
    print(f"{args.mission}: {args.points} points 2-15.5 m out, marker plane {height * 100:.0f} cm up")
    print(f"{'DEM':44s} {'margin':>7s} {'seen pts':>9s} {'hidden':>7s} {'predicted':>10s} {'recall':>7s} "
          f"{'precision':>10s}")
    for name, dem in dems:
        h = np.asarray(dem.heights, float)
        unseen = np.isnan(h)
        filled = fill_unseen(h)
        j = np.rint((xy[:, 1] - dem.origin[1]) / dem.resolution).astype(int)
        i = np.rint((xy[:, 0] - dem.origin[0]) / dem.resolution).astype(int)
        ok = (j >= 0) & (j < h.shape[0]) & (i >= 0) & (i < h.shape[1])
        ok[ok] &= ~unseen[j[ok], i[ok]]
        head_xyz = dem.imaging_head or (float(P_h[0]), float(P_h[1]), mission.world.imaging_head_height_m)
        for margin in (0.0, 0.05):
            pred = hidden_from_head(filled, dem.resolution, dem.origin, head_xyz, height, margin)[j[ok], i[ok]]
            t = truth[ok]
            hit = int((pred & t).sum())
            print(f"{name[:44]:44s} {margin * 100:5.0f}cm {int(ok.sum()):9d} {int(t.sum()):7d} {int(pred.sum()):10d} "
                  f"{hit / max(1, int(t.sum())):7.2f} {hit / max(1, int(pred.sum())):10.2f}")
    return 0


def _count(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1; got {text!r}")
    return n


def _height(text: str) -> float:
    try:
        h = float(text)
    except ValueError:
        h = -1.0
    if not (0.0 <= h <= 1.0):
        raise argparse.ArgumentTypeError(f"expected a height in metres, 0-1; got {text!r}")
    return h


def _ranges(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected ranges in metres like 2,5,10; got {text!r}") from None
    if not values or any(not (0.5 <= v <= 50.0) for v in values):
        raise argparse.ArgumentTypeError(f"ranges must lie in 0.5-50 m; got {text!r}")
    return values


def add_commands(commands: Commands) -> None:
    b = commands.add_bench("capture", "cost of an Imaging Head capture against the bare renderer", bench_capture)
    b.add_argument("--mission", default="missions/demo.yaml")
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--repeats", type=_count, default=20)
    b = commands.add_bench("render", "image synthesis time of one active-marker fix, by range", bench_render)
    b.add_argument("--mission", default="missions/ring_survey.yaml",
                   help="whose world, rover and Imaging Head (default: %(default)s)")
    b.add_argument("--seed", type=int, default=0, help="pixel noise seed (default: %(default)s)")
    b.add_argument("--repeats", type=_count, default=20, help="fixes timed per range and case (default: %(default)s)")
    b.add_argument("--ranges", type=_ranges, default=_ranges("2,5,10,15"), help="metres, e.g. 2,5,10,15")
    b = commands.add_bench("hidden", "where rocks hide the rover from the head, and what a DEM viewshed predicts",
                           bench_hidden)
    b.add_argument("--mission", default="missions/ring_survey.yaml",
                   help="whose world, head and ground DEM (default: %(default)s)")
    b.add_argument("--points", type=_count, default=20000, help="random test points (default: %(default)s)")
    b.add_argument("--marker-height", type=_height, default=0.09,
                   help="height of the marker plane above the ground, m (default: %(default)s)")
    b.add_argument("--seed", type=int, default=0, help="where the points fall (default: %(default)s)")
