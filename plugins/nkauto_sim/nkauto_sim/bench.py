"""``nkauto bench capture``: what a capture through the Imaging Head seam costs against the
renderer's own flashing sequence of the same windows (the seam must not make fixes dearer)."""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from nkauto.api import Build, CaptureRequest, Commands, load_prepared
from nkauto.api import camera as cm
from nkauto.api import sim as nksim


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
    windows = {}
    for cam in ("left", "right"):
        uv = cm.stereo_rig().cameras[cam].project((body.markers_world() - head.position_m) @ R_ws)
        x0, y0 = np.floor(uv.min(axis=0) - 40.0).astype(int)
        x1, y1 = np.ceil(uv.max(axis=0) + 40.0).astype(int)
        windows[cam] = (int(x0), int(y0), int(x1 - x0), int(y1 - y0))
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


def add_commands(commands: Commands) -> None:
    b = commands.add_bench("capture", "cost of an Imaging Head capture against the bare renderer", bench_capture)
    b.add_argument("--mission", default="missions/demo.yaml")
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--repeats", type=int, default=20)
