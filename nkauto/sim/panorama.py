"""Panorama acquisition in simulation: the terrain, the Imaging Head disturbed "after landing",
and the rendered stereo pairs.

The head that renders the images is a *true* rig and PTU disturbed from nominal; the panorama
carries the *nominal* rig and PTU, which is all the ground station knows before calibration. The
PTU does not reach the commanded grid exactly: each view records the angles it reports (encoder
read-back), which deviate from the grid by ``angle_jitter_deg`` (seed 3.4.5).
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import cv2
import numpy as np
from scipy.ndimage import gaussian_filter

from nkauto.camera.panorama import Panorama, View
from nkauto.camera.pinhole import Camera
from nkauto.camera.ptu import PTU
from nkauto.camera.rig import StereoRig, stereo_rig, with_noise
from nkauto.errors import UserError
from nkauto.sim.raycast import DetailTexture, render_terrain
from nkauto.sim.render import SceneRenderer, expose

#: panorama camera: 512 x 512 px, f = 1250 px keeps the seed head's 23.2 deg field of view
#: (half the seed's 1024 px / 2500 px sensor, so that a panorama renders in seconds)
PANO_F_PX = 1250.0
PANO_IMAGE_SIZE = (512, 512)


# -- terrains ---------------------------------------------------------------------------------
def panorama_terrain(kind: str = "relief", seed: int = 0, size_m: float = 32.0,
                     resolution_m: float = 0.04) -> tuple[np.ndarray, float, tuple[float, float]]:
    """A square heightmap centred on the lander: ``relief`` (hummocks of ~0.12 m RMS over 2.5 m
    plus 2.5 cm over 1 m) or ``planar`` (a plane with 1 mm roughness and a 1 % slope: the
    degenerate case of seed 3.3.1). Returns (heights, resolution_m, origin_m)."""
    n = int(round(size_m / resolution_m)) + 1
    rng = np.random.default_rng(seed + 7919)
    xs = (np.arange(n) - (n - 1) / 2) * resolution_m
    xx, yy = np.meshgrid(xs, xs)
    if kind == "relief":
        h = gaussian_filter(rng.standard_normal((n, n)), 2.5 / resolution_m / 4, mode="wrap")
        h *= 0.12 / h.std()
        d = gaussian_filter(rng.standard_normal((n, n)), 1.0 / resolution_m / 4, mode="wrap")
        h += d * (0.025 / d.std())
    elif kind == "planar":
        h = gaussian_filter(rng.standard_normal((n, n)), 1.0, mode="wrap")
        h *= 0.001 / h.std()
    else:
        raise UserError(f"terrain kind must be 'relief' or 'planar', got {kind!r}")
    h = h + 0.01 * xx
    h -= h[n // 2, n // 2]
    return h.astype(np.float32), resolution_m, (float(xs[0]), float(xs[0]))


# -- the disturbed head ------------------------------------------------------------------------
def _small_rotation(rng: np.random.Generator, angle_rad: float) -> np.ndarray:
    axis = rng.standard_normal(3)
    axis /= np.linalg.norm(axis)
    R, _ = cv2.Rodrigues(axis * angle_rad)
    return R


def perturbed_rig_and_ptu(seed: int = 0, rotation_deg: float = 0.5, translation_mm: float = 3.0,
                          axis_deg: float = 0.4, mount_deg: float = 0.0,
                          f_px: float = PANO_F_PX, image_size: tuple[int, int] = PANO_IMAGE_SIZE
                          ) -> tuple[StereoRig, PTU, StereoRig]:
    """The head "after landing": (rig_true, ptu_true, rig_nominal).

    Each camera is turned by ``rotation_deg`` about a random axis and moved by ``translation_mm``
    in the tilt stage's frame (so the inter-camera pose and both axes, seen from the cameras,
    change); the PTU gets a tilt-encoder offset and an axis skew of about ``axis_deg``. The pan
    axis defines the lander's vertical and its zero the lander's x (the world frame that the
    terrain model is built in), so ``mount_deg`` (pan axis tilt) and the pan offset default to 0:
    images of the terrain alone cannot see them (the lander's inclinometer does).
    """
    rng = np.random.default_rng(seed + 104729)
    nominal = stereo_rig(f_px=f_px, image_size=image_size)
    cams = {}
    for name, cam in nominal.cameras.items():
        dR = _small_rotation(rng, math.radians(rotation_deg))
        R = dR @ cam.R                          # camera turned in its mount
        c = cam.centre_scs + rng.normal(0.0, translation_mm * 1e-3 / math.sqrt(3.0), 3)
        cams[name] = Camera(cam.K, cam.dist, R, -R @ c, cam.image_size, name)
    rig_true = StereoRig(cams["left"], cams["right"], nominal.photometry)
    sgn = rng.choice([-1.0, 1.0], 2)
    ptu_true = PTU(pan_offset_rad=0.0,
                   tilt_offset_rad=math.radians(axis_deg * sgn[0] * rng.uniform(0.8, 1.5)),
                   axis_skew_rad=math.radians(axis_deg * sgn[1] * rng.uniform(0.8, 1.5)),
                   mount_roll_rad=math.radians(mount_deg) * rng.uniform(-1, 1),
                   mount_pitch_rad=math.radians(mount_deg) * rng.uniform(-1, 1))
    return rig_true, ptu_true, nominal


def true_head_of(perturbation, noise_dn: float | None = None, f_px: float | None = None,
                 image_size: tuple[int, int] | None = None) -> tuple[StereoRig, PTU]:
    """The simulated Imaging Head of a mission (``WorldModel.imaging_head_perturbation`` and
    ``imaging_head_noise_dn``), at the nominal 1024 x 1024, f = 2500 px or at another size: the
    same perturbation at any size (the calibration benchmark's 512 x 512 panorama of a mission's
    head calibrates that mission's head)."""
    nominal = stereo_rig()
    f = nominal.f_px if f_px is None else float(f_px)
    size = nominal.image_size if image_size is None else (int(image_size[0]), int(image_size[1]))
    if perturbation is None:
        rig, ptu = stereo_rig(f_px=f, image_size=size), PTU()
    else:
        rig, ptu, _ = perturbed_rig_and_ptu(
            perturbation.seed, rotation_deg=math.degrees(perturbation.rotation_rad),
            translation_mm=perturbation.translation_m * 1e3, axis_deg=math.degrees(perturbation.axis_rad),
            f_px=f, image_size=size)
    if noise_dn is not None:
        rig = with_noise(rig, float(noise_dn))
    return rig, ptu


# -- acquisition -------------------------------------------------------------------------------
def acquire_panorama(heights: np.ndarray, resolution_m: float, origin_m: Sequence[float], *, rings: int = 2,
                     segments: int = 6, pan_start_deg: float = -37.5, pan_step_deg: float = 15.0,
                     tilt_deg: Sequence[float] = (-35.0, -21.0), head_position_m=(0.0, 0.0, 1.5),
                     rig_true: StereoRig | None = None, ptu_true: PTU | None = None,
                     rig_nominal: StereoRig | None = None, noise_dn: float = 2.0,
                     angle_jitter_deg: float = 0.3, image_size: tuple[int, int] = PANO_IMAGE_SIZE,
                     f_px: float = PANO_F_PX, psf_sigma_px: float = 0.7, seed: int = 0,
                     texture_seed: int | None = None, detail_texture: bool = True,
                     progress: Callable[[str], None] | None = None) -> Panorama:
    """Render a panorama: ring r at ``tilt_deg[r]``, segment s at ``pan_start + s * pan_step``
    (degrees), each pair at the angles the PTU actually reached (grid + N(0, angle_jitter_deg)),
    which are the angles recorded. Without ``rig_true``/``ptu_true`` the head is disturbed with
    :func:`perturbed_rig_and_ptu` (``seed``). ``progress`` gets a line per stereo pair rendered."""
    if rings < 1 or segments < 1 or len(tilt_deg) < rings:
        raise UserError(f"panorama: need rings >= 1, segments >= 1 and a tilt per ring (got {rings}, "
                        f"{segments}, {list(tilt_deg)})")
    if rig_true is None or ptu_true is None:
        rt, pt, rn = perturbed_rig_and_ptu(seed, f_px=f_px, image_size=image_size)
        rig_true = rig_true or rt
        ptu_true = ptu_true or pt
        rig_nominal = rig_nominal or rn
    rig_nominal = rig_nominal or stereo_rig(f_px=f_px, image_size=image_size)
    tseed = seed if texture_seed is None else texture_seed
    scene = SceneRenderer(heights, resolution_m, origin_m, seed=tseed)
    detail = DetailTexture(tseed) if detail_texture else None
    rng = np.random.default_rng(seed)
    P_h = np.asarray(head_position_m, float)
    level = rig_true.photometry.background_dn
    views = []
    for r in range(rings):
        for s in range(segments):
            pan = math.radians(pan_start_deg + s * pan_step_deg + rng.normal(0.0, angle_jitter_deg))
            tilt = math.radians(tilt_deg[r] + rng.normal(0.0, angle_jitter_deg))
            R_ws = ptu_true.R_world_scs(pan, tilt)
            imgs = {}
            for which in ("left", "right"):
                img = render_terrain(scene, rig_true.cameras[which], R_ws, P_h, level, detail=detail)
                if psf_sigma_px > 0:
                    img = cv2.GaussianBlur(img, (0, 0), psf_sigma_px)
                imgs[which] = expose(img, rng, noise_dn, rig_true.photometry.saturation_dn, bloom=False)
            views.append(View(r, s, pan, tilt, imgs["left"], imgs["right"]))
            if progress is not None:
                progress(f"panorama: pair {len(views)}/{rings * segments} rendered (ring {r + 1}, segment {s + 1})")
    truth = {"rig": rig_true, "ptu": ptu_true, "heights": np.asarray(heights, np.float32),
             "resolution_m": float(resolution_m), "origin_m": (float(origin_m[0]), float(origin_m[1]))}
    return Panorama(rig_nominal, PTU(), P_h, views, truth)


__all__ = ["PANO_F_PX", "PANO_IMAGE_SIZE", "acquire_panorama", "panorama_terrain", "perturbed_rig_and_ptu",
           "true_head_of"]
