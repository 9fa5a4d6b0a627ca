"""The rover as the Imaging Head sees it: the footprint pose, a box body and the active markers
on the payload cab (OCS frame: origin in the marker plane, x forward, z up)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from nkauto.camera.frames import rpy_to_R


@dataclass
class RoverBody:
    """The rover as the cameras see it: footprint pose, a box body, markers on top."""

    x: float
    y: float
    z: float
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    length_m: float = 0.25
    width_m: float = 0.16
    height_m: float = 0.085
    ocs_height_m: float = 0.09  # OCS origin (marker plane) above the footprint centre
    markers_ocs: np.ndarray = field(default_factory=lambda: default_markers())

    @property
    def R_world(self) -> np.ndarray:
        return rpy_to_R(self.roll, self.pitch, self.yaw)

    @property
    def ocs_origin_world(self) -> np.ndarray:
        return self._ocs_origin(self.R_world)

    def markers_world(self, R: np.ndarray | None = None) -> np.ndarray:
        """The markers in the world frame; ``R``: :attr:`R_world` when the caller has it already."""
        R = self.R_world if R is None else R   # built once for both terms
        return self._ocs_origin(R) + np.asarray(self.markers_ocs) @ R.T

    def _ocs_origin(self, R: np.ndarray) -> np.ndarray:
        return np.array([self.x, self.y, self.z]) + R[:, 2] * self.ocs_height_m


def default_markers(half_x: float = 0.05, half_y: float = 0.05) -> np.ndarray:
    """Four coplanar markers on the payload cab (OCS, z = 0), LED ids 0..3."""
    return np.array([[half_x, half_y, 0.0], [half_x, -half_y, 0.0], [-half_x, -half_y, 0.0],
                     [-half_x, half_y, 0.0]])
