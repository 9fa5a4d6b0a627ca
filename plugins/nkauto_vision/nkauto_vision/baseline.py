"""The stereo baseline's length from the rover's own markers.

Terrain images calibrate the Imaging Head only up to scale (``nkauto calibrate`` fixes the
baseline to its nominal length), but a landing shifts each camera by millimetres, and a 0.5 %
error of the baseline is a 0.5 % error of every range: 25 mm at 5 m, more than the whole error
budget there. The rover's marker constellation is a known length in the scene. Seen by both
cameras, it fixes the range twice: from its disparity (which scales with the baseline) and from
its size in each image (which does not). One stacked fix near the lander therefore measures the
baseline to a few parts in ten thousand; the localiser takes it at the start of a mission
(docs/vision.md, "The head the localiser believes").
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from nkauto.api import camera as cm

CAMERAS = ("left", "right")


def with_baseline_scale(rig: Any, scale: float) -> Any:
    """The same head with both optical centres moved apart (``scale`` > 1) or together about
    their midpoint in the SCS; the cameras' orientations and intrinsics unchanged."""
    mid = 0.5 * (rig.left.centre_scs + rig.right.centre_scs)
    cams = {}
    for name in CAMERAS:
        cam = rig.cameras[name]
        c = mid + scale * (cam.centre_scs - mid)
        cams[name] = cm.Camera(cam.K, cam.dist, cam.R, -cam.R @ c, cam.image_size, cam.name)
    return cm.StereoRig(cams["left"], cams["right"], rig.photometry)


@dataclass
class BaselineScale:
    """The estimated factor on the believed baseline, its 1-sigma, and the fit's rms residual."""

    scale: float
    sigma: float
    residual_px: float
    markers: int


def estimate_baseline_scale(rig: Any, X_ocs: np.ndarray, centroids: dict[str, dict[int, tuple[float, float]]],
                            v0: np.ndarray, sigma_px: float = 0.1) -> BaselineScale | None:
    """Pose (6) and baseline scale (1) fitted jointly to the marker centroids of both cameras,
    from the pose ``v0`` (a fix with the believed head). None unless at least four markers are
    seen by both cameras (fewer leave the size and the disparity entangled with the pose)."""
    both = sorted(set(centroids.get("left", {})) & set(centroids.get("right", {})))
    if len(both) < 4:
        return None
    X = np.asarray(X_ocs, float)
    meas = {c: np.array([centroids[c][i] for i in both], float) for c in CAMERAS}

    def residuals(q: np.ndarray) -> np.ndarray:
        R, p = cm.vector_to_pose(q[:6])
        head = with_baseline_scale(rig, float(np.exp(q[6])))
        Y = X[both] @ R.T + p
        return np.concatenate([(head.cameras[c].project(Y) - meas[c]).ravel() for c in CAMERAS]) / sigma_px

    fit = least_squares(residuals, np.append(np.asarray(v0, float), 0.0), x_scale="jac", method="lm")
    J = fit.jac
    try:
        cov = np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return None
    dof = max(1, fit.fun.size - 7)
    chi2 = float(fit.fun @ fit.fun) / dof
    rms = float(np.sqrt(np.mean((fit.fun * sigma_px) ** 2)))
    s = float(np.exp(fit.x[6]))
    return BaselineScale(s, s * float(np.sqrt(cov[6, 6] * max(1.0, chi2))), rms, len(both))
