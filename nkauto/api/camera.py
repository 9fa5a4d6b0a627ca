"""The Imaging Head camera model for plugins: pinhole cameras with distortion, the stereo rig, the
PTU, frames and rotations, the rover body and its markers, SEQ_DIR and the panorama types.

It is :mod:`nkauto.camera`, re-exported so that a plugin imports only :mod:`nkauto.api`
(``from nkauto.api import camera as cm`` or ``from nkauto.api.camera import StereoRig``).
"""
from __future__ import annotations

from nkauto.camera import *  # noqa: F403 - the camera model's public names, re-exported
from nkauto.camera import __all__ as _camera_all
from nkauto.camera.panorama import Panorama, View, camera_pose_world, load_calibration
from nkauto.camera.seqdir import SeqData

__all__ = [*_camera_all, "Panorama", "View", "camera_pose_world", "load_calibration", "SeqData"]
