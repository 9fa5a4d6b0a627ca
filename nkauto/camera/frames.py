"""Frames and rotations shared by the camera model and the pose estimators.

Frames (seed §6.6):

- **W** world: x, y on the ground, z up (the simulator's frame).
- **OCS** object (rover) frame: origin in the plane of the markers, directly above the rover's
  footprint centre; x forward, y left, z up (perpendicular to the marker plane).
- **SCS** sensor frame of the Imaging Head: origin midway between the two cameras, OpenCV-like
  axes: x right, y down, z along the head's boresight.
- **camera** frames (OpenCV): ``X_cam = R X_scs + t``; **IPC** image-plane coordinates (pixels).

A rover pose in the SCS is ``X_scs = R X_ocs + p``; its pose vector is the seed's Euler z-x-z
vector ``(alpha, beta, gamma, tx, ty, tz)`` with ``R = Rz(alpha) Rx(beta) Rz(gamma)``.
"""
from __future__ import annotations

import math

import numpy as np


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def euler_zxz_to_R(alpha: float, beta: float, gamma: float) -> np.ndarray:
    """``Rz(alpha) @ Rx(beta) @ Rz(gamma)`` (seed eq. 8)."""
    return rot_z(alpha) @ rot_x(beta) @ rot_z(gamma)


def R_to_euler_zxz(R: np.ndarray) -> tuple[float, float, float]:
    """Inverse of :func:`euler_zxz_to_R`, beta in [0, pi]; at beta = 0 or pi gamma is set to 0."""
    R = np.asarray(R, dtype=float)
    sb = math.hypot(R[0, 2], R[1, 2])
    beta = math.atan2(sb, R[2, 2])
    if sb < 1e-12:
        return math.atan2(R[1, 0], R[0, 0]) if R[2, 2] > 0 else math.atan2(-R[1, 0], R[0, 0]), beta, 0.0
    return math.atan2(R[0, 2], -R[1, 2]), beta, math.atan2(R[2, 0], R[2, 1])


def rpy_to_R(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Z-Y-X (ROS) rover attitude: ``Rz(yaw) Ry(pitch) Rx(roll)``; body x forward, y left, z up."""
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def R_to_rpy(R: np.ndarray) -> tuple[float, float, float]:
    R = np.asarray(R, dtype=float)
    return (math.atan2(R[2, 1], R[2, 2]), math.asin(max(-1.0, min(1.0, -R[2, 0]))),
            math.atan2(R[1, 0], R[0, 0]))


def orthonormalise(M: np.ndarray) -> np.ndarray:
    """The rotation nearest to ``M`` in the Frobenius norm (polar decomposition via SVD)."""
    U, _, Vt = np.linalg.svd(np.asarray(M, dtype=float))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def is_rotation(R: np.ndarray, tol: float = 1e-6) -> bool:
    R = np.asarray(R, dtype=float)
    return R.shape == (3, 3) and bool(np.all(np.isfinite(R))) and \
        np.allclose(R @ R.T, np.eye(3), atol=tol) and abs(np.linalg.det(R) - 1.0) < tol


def rotation_angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Angle (rad) of the rotation taking ``Ra`` to ``Rb``."""
    c = (np.trace(np.asarray(Ra).T @ np.asarray(Rb)) - 1.0) / 2.0
    return math.acos(max(-1.0, min(1.0, c)))


def pose_to_vector(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    return np.array([*R_to_euler_zxz(R), *np.asarray(p, dtype=float)])


def vector_to_pose(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return euler_zxz_to_R(v[0], v[1], v[2]), np.asarray(v[3:6], dtype=float)
