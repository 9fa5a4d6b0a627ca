"""``nkauto capture MISSION --pose X,Y,HEADING_DEG -o SEQ_DIR``: a flashing sequence of the
mission's simulated rover standing at a pose, written as a SEQ_DIR for ``nkauto localise``.

The Imaging Head is pointed at the rover (as ``point_ptu_at_rover`` points it), and the
simulated head takes one full-frame capture: per camera a reference image and one image per LED.
The SEQ_DIR's ``rig.yaml`` is the rig the ground believes: ``--rig mission`` (the default: the
calibration file the mission's localiser names in its ``calibration`` option, the head the
mission itself would localise with; the nominal head when it names none), ``nominal``, a
calibration file made by ``nkauto calibrate``, or ``true`` (the simulated head itself, for a test
of the estimator alone). ``truth.yaml``
beside it gives the rover's true pose, in the world and in the Imaging Head frame (SCS), to
compare ``localise``'s answer with.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from nkauto.api import Build, CaptureRequest, Commands, UserError, load_prepared, write_text_atomic
from nkauto.api import camera as cm


def _pose(text: str) -> tuple[float, float, float]:
    parts = [p.strip() for p in text.split(",")]
    try:
        x, y, heading = (float(p) for p in parts)
    except ValueError:
        raise UserError(f"--pose: expected X,Y,HEADING_DEG (numbers), got {text!r}") from None
    if not all(math.isfinite(v) for v in (x, y, heading)):
        raise UserError(f"--pose: numbers must be finite, got {text!r}")
    return x, y, math.radians(heading)


def _mission_calibration(prepared: Any) -> Path | None:
    """The calibration file the mission's localiser names (its ``calibration`` option), if any."""
    name = prepared.mission.plugins.get("localiser")
    value = (prepared.options.get(name) or {}).get("calibration") if name else None
    if not value or value == "nominal":   # (as stereo_pose reads it: "nominal" names no file)
        return None
    return Path(prepared.mission.path).parent / str(value)


def _rig(choice: str, rover: Any, prepared: Any) -> tuple[Any, str]:
    """The rig written to rig.yaml and what it is (see the module docstring)."""
    nominal = cm.stereo_rig()
    if choice == "mission":
        own = _mission_calibration(prepared)
        if own is None:
            return nominal, "the nominal head (the mission's localiser names no calibration)"
        choice = str(own)
    if choice == "nominal":
        return nominal, "the nominal head"
    if choice == "true":
        return rover.head_truth()[0], "the simulated true head"
    path = Path(choice)
    if not path.is_file():
        raise UserError(f"--rig: {choice}: no such calibration file (or say mission, nominal or true)")
    calibrated, _ = cm.load_calibration(path)
    sized = cm.at_image_size(calibrated, nominal.image_size)
    return cm.StereoRig(sized.left, sized.right, nominal.photometry), f"the calibration {choice}"


def cmd_capture(args: argparse.Namespace) -> int:
    from nkauto_sim.rover import SimRover

    x, y, heading = _pose(args.pose)
    target = Path(args.output)
    if target.exists() and not (target.is_dir() and ((target / "rig.yaml").is_file() or not any(target.iterdir()))):
        raise UserError(f"-o {args.output}: exists and is no SEQ_DIR (nothing is overwritten but an earlier "
                        "capture's folder or an empty one): choose another path")
    prepared = load_prepared(args.mission)
    mission = prepared.mission
    x0, y0, x1, y1 = mission.world.terrain.bounds_m
    if not (x0 <= x <= x1 and y0 <= y <= y1):
        raise UserError(f"--pose: ({x:g}, {y:g}) is outside {mission.name}'s terrain "
                        f"[{x0:g}, {x1:g}] x [{y0:g}, {y1:g}] m")
    mission.world.rover.start_position_m = (x, y)
    mission.world.rover.start_heading_rad = heading
    rover = prepared.host.registry("rover interface").make(
        "pymunk_world", Build("pymunk_world", {}, mission, np.random.default_rng(args.seed)))
    if not isinstance(rover, SimRover):
        raise UserError("capture needs the simulated rover (pymunk_world)")
    rover.advance(1.0)   # settle on the ground
    head = rover._head
    truth = rover.ground_truth()
    body = head.body(truth)
    rover.set_ptu(*cm.PTU().point_at(head.position_m, body.ocs_origin_world))
    captured = rover.capture_sequence(CaptureRequest())
    _, ptu = rover.head_truth()
    R_ws = ptu.R_world_scs(*rover.ptu)
    ocs_in_scs = R_ws.T @ (np.asarray(body.ocs_origin_world) - np.asarray(head.position_m))
    rig, rig_is = _rig(args.rig, rover, prepared)
    out = cm.save_seqdir(cm.SeqData(rig, cm.default_markers(), captured.frames), args.output)
    pan, tilt = captured.ptu_rad
    write_text_atomic(Path(out) / "truth.yaml", (
        "# the simulated truth of this capture (nkauto capture); localise does not read it\n"
        f"mission: {mission.name}\nseed: {args.seed}\n"
        f"world_pose: {{x_m: {truth.x:.6f}, y_m: {truth.y:.6f}, yaw_deg: {math.degrees(truth.yaw):.4f}}}\n"
        f"ocs_origin_in_scs_m: [{ocs_in_scs[0]:.6f}, {ocs_in_scs[1]:.6f}, {ocs_in_scs[2]:.6f}]\n"
        f"range_m: {float(np.linalg.norm(ocs_in_scs)):.4f}\n"
        f"ptu_deg: {{pan: {math.degrees(pan):.4f}, tilt: {math.degrees(tilt):.4f}}}\n"))
    moved = math.hypot(truth.x - x, truth.y - y)
    if moved > 0.01:   # the world put the rover where it could stand (e.g. out of the lander)
        print(f"note: the rover stands at ({truth.x:.3f}, {truth.y:.3f}) m, {moved:.2f} m from --pose "
              f"({x:g}, {y:g}): the world moved it where it could stand", file=sys.stderr)
    print(f"{out}: {len(captured.frames)} frames of {mission.name}'s rover at ({truth.x:.3f}, {truth.y:.3f}) m, "
          f"{float(np.linalg.norm(ocs_in_scs)):.2f} m from the Imaging Head; rig.yaml is {rig_is}; "
          f"truth in {Path(out) / 'truth.yaml'}")
    return 0


def add_commands(commands: Commands) -> None:
    p = commands.add("capture", "write a SEQ_DIR: the mission's simulated rover at a pose, seen by the Imaging Head",
                     cmd_capture)
    p.add_argument("mission")
    p.add_argument("--pose", required=True, metavar="X,Y,HEADING_DEG", help="where the rover stands (world frame)")
    p.add_argument("-o", "--output", required=True, metavar="SEQ_DIR")
    p.add_argument("--seed", type=int, default=0, help="pixel noise seed")
    p.add_argument("--rig", default="mission", metavar="mission|nominal|true|CALIBRATION.yaml",
                   help="the rig written to rig.yaml: the calibration the mission's localiser names (default; "
                        "the nominal head if none), the nominal head, the simulated true head, "
                        "or a calibration made by nkauto calibrate")
