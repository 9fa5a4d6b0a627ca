"""The rover's 3-D pose on the terrain: z, roll and pitch from the heights under its tracks.

pymunk gives x, y and yaw; the terrain gives the rest. The plane through the four track-contact
corners (front/rear x left/right track) sets the attitude. Conventions (right-handed, body x
forward, y left, z up; Z-Y-X Euler angles, as in ROS): ``roll`` > 0 when the left track is higher,
``pitch`` > 0 when the nose is lower than the tail. On a plane the angles are exact.
"""
from __future__ import annotations

import math
from typing import NamedTuple

from nkauto.sim.world.heightmap import Heightmap


class Pose3D(NamedTuple):
    """Ground-truth 3-D pose (m, rad): position of the footprint centre, Z-Y-X Euler angles."""

    x: float
    y: float
    z: float
    roll: float
    pitch: float
    yaw: float


class FootprintAttitude(NamedTuple):
    """Terrain under the footprint: plane height at the centre, angles, and world gradient."""

    z: float
    roll: float
    pitch: float
    grad_x: float  # dh/dx of the footprint plane (world frame)
    grad_y: float  # dh/dy


def footprint_attitude(
    hm: Heightmap, x: float, y: float, yaw: float, half_length: float, half_track: float
) -> FootprintAttitude:
    """Fit the plane under the four track corners of a rover at (x, y, yaw).

    ``half_length``: half the track contact length; ``half_track``: half the distance between the
    track centre lines.
    """
    c = math.cos(yaw)
    s = math.sin(yaw)
    fx, fy = half_length * c, half_length * s  # forward half-vector
    lx, ly = -half_track * s, half_track * c  # left half-vector
    h = hm.height
    h_fl = h(x + fx + lx, y + fy + ly)
    h_fr = h(x + fx - lx, y + fy - ly)
    h_rl = h(x - fx + lx, y - fy + ly)
    h_rr = h(x - fx - lx, y - fy - ly)
    g_fwd = ((h_fl + h_fr) - (h_rl + h_rr)) / (4.0 * half_length)
    g_left = ((h_fl + h_rl) - (h_fr + h_rr)) / (4.0 * half_track)
    pitch = -math.atan(g_fwd)
    roll = math.atan(g_left / math.sqrt(1.0 + g_fwd * g_fwd))
    z = 0.25 * (h_fl + h_fr + h_rl + h_rr)
    return FootprintAttitude(z, roll, pitch, g_fwd * c - g_left * s, g_fwd * s + g_left * c)
