"""The Imaging Head camera model (core; shared by the vision plugins and ground calibration).

Plain numpy/OpenCV: no trees, runner, CLI or plugins here, and the world never imports it.
"""
from .frames import (R_to_euler_zxz, R_to_rpy, euler_zxz_to_R, is_rotation, orthonormalise, pose_to_vector,
                     rot_x, rot_y, rot_z, rotation_angle, rpy_to_R, vector_to_pose)
from .pinhole import Camera, distort, intrinsics
from .ptu import PTU, R_H_S
from .render import (Frame, ImageFaults, RoverBody, SceneRenderer, add_spot, default_markers, expose,
                     render_sequence)
from .rig import (SEED_TABLE2_AREA_PX, SEED_TABLE3_MONO_M, SEED_TABLE3_STEREO_M, Photometry, StereoRig,
                  stereo_rig, with_noise)
from .seqdir import SeqData, load_seqdir, read_rig, save_seqdir

__all__ = [
    "Camera", "Frame", "ImageFaults", "PTU", "Photometry", "R_H_S", "R_to_euler_zxz", "R_to_rpy", "RoverBody",
    "SEED_TABLE2_AREA_PX", "SEED_TABLE3_MONO_M", "SEED_TABLE3_STEREO_M", "SceneRenderer", "SeqData", "StereoRig",
    "add_spot", "default_markers", "distort", "euler_zxz_to_R", "expose", "intrinsics", "is_rotation",
    "load_seqdir", "orthonormalise", "pose_to_vector", "read_rig", "render_sequence", "rot_x", "rot_y", "rot_z",
    "rotation_angle", "rpy_to_R", "save_seqdir", "stereo_rig", "vector_to_pose", "with_noise",
]
