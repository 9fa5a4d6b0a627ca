"""Pan-tilt unit carrying the Imaging Head, with possibly misaligned axes.

Ideal chain: ``R_W_S = Rz(pan) Ry(-tilt) R_H_S`` (pan about the world vertical, tilt > 0 looks
up, the head frame H has x along the boresight, y left, z up; ``R_H_S`` turns it into the
OpenCV-like SCS). Calibration errors that the ground side estimates later:
``mount_roll``/``mount_pitch`` (pan axis not vertical), ``pan_offset``/``tilt_offset``
(encoder zeros) and ``axis_skew`` (tilt axis not perpendicular to the pan axis).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from nkauto.camera.frames import rot_x, rot_y, rot_z

#: columns: the SCS axes (x right, y down, z boresight) in the head frame (x boresight, y left, z up)
R_H_S = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@dataclass
class PTU:
    pan_offset_rad: float = 0.0
    tilt_offset_rad: float = 0.0
    axis_skew_rad: float = 0.0
    mount_roll_rad: float = 0.0
    mount_pitch_rad: float = 0.0

    def R_world_scs(self, pan: float, tilt: float) -> np.ndarray:
        """Rotation of the SCS in the world for commanded angles (rad)."""
        mount = rot_y(self.mount_pitch_rad) @ rot_x(self.mount_roll_rad)
        return (mount @ rot_z(pan + self.pan_offset_rad) @ rot_x(self.axis_skew_rad)
                @ rot_y(-(tilt + self.tilt_offset_rad)) @ R_H_S)

    def slipped(self, delta_rad: float) -> PTU:
        """This PTU with its pan slipped by ``delta_rad``: it looks that much further round than
        its encoder reads (a PTU offset)."""
        return replace(self, pan_offset_rad=self.pan_offset_rad + delta_rad)

    def point_at(self, head_pos: np.ndarray, target: np.ndarray) -> tuple[float, float]:
        """Commanded (pan, tilt) putting ``target`` (world) on the boresight (a few fixed-point
        iterations absorb the misalignment)."""
        d = np.asarray(target, dtype=float) - np.asarray(head_pos, dtype=float)
        pan = math.atan2(d[1], d[0])
        tilt = math.atan2(d[2], math.hypot(d[0], d[1]))
        pan_c, tilt_c = pan - self.pan_offset_rad, tilt - self.tilt_offset_rad
        for _ in range(3):
            z = self.R_world_scs(pan_c, tilt_c)[:, 2]
            pan_c += pan - math.atan2(z[1], z[0])
            tilt_c += tilt - math.atan2(z[2], math.hypot(z[0], z[1]))
        return pan_c, tilt_c
