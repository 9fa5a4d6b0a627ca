"""The Imaging Head camera model (core; shared by the vision plugins, ground calibration and the
simulator's renderer): pinhole cameras with distortion, the stereo rig, the PTU, frames and
rotations, the rover body and its markers, and the file formats SEQ_DIR and PANORAMA_DIR.

Plain numpy/OpenCV: no trees, runner, CLI or plugins here; image synthesis is in :mod:`nkauto.sim`.
"""
from .body import RoverBody, default_markers
from .frame import Frame
from .frames import (
    R_to_euler_zxz,
    R_to_rpy,
    euler_zxz_to_R,
    is_rotation,
    orthonormalise,
    pose_to_vector,
    rot_x,
    rot_y,
    rot_z,
    rotation_angle,
    rpy_to_R,
    vector_to_pose,
)
from .pinhole import Camera, distort, intrinsics
from .ptu import PTU, R_H_S
from .rig import (
    SEED_TABLE2_AREA_PX,
    SEED_TABLE3_MONO_M,
    SEED_TABLE3_STEREO_M,
    Photometry,
    StereoRig,
    at_image_size,
    stereo_rig,
    with_noise,
)
from .seqdir import SeqData, load_seqdir, read_rig, save_seqdir

__all__ = [
    "Camera", "Frame", "PTU", "at_image_size", "Photometry", "R_H_S", "R_to_euler_zxz", "R_to_rpy", "RoverBody",
    "SEED_TABLE2_AREA_PX", "SEED_TABLE3_MONO_M", "SEED_TABLE3_STEREO_M", "SeqData", "StereoRig",
    "default_markers", "distort", "euler_zxz_to_R", "intrinsics", "is_rotation",
    "load_seqdir", "orthonormalise", "pose_to_vector", "read_rig", "rot_x", "rot_y", "rot_z",
    "rotation_angle", "rpy_to_R", "save_seqdir", "stereo_rig", "vector_to_pose", "with_noise",
]
