"""The Imaging Head: a stereo rig (baseline, toe-in) of two pinhole cameras, its photometry,
and the figures of seed Tables 2 and 3.

Defaults (fitted to the seed's tables, see docs/vision.md): 1024 x 1024 px, f = 2500 px
(23.2 deg field of view), baseline 0.515 m, toe-in 5.08 deg per camera (optical axes cross
2.9 m ahead). The SCS origin is midway between the optical centres.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from nkauto.camera.frames import rot_y
from nkauto.camera.pinhole import Camera, intrinsics


@dataclass
class Photometry:
    """How markers and terrain appear: LED size and brightness, PSF, noise, saturation (12 bit)."""

    led_size_m: float = 3.27e-3        # side of the emitting area seen face-on
    led_top_fraction: float = 0.15     # share of that area from the flat top (foreshortened)
    psf_sigma_px: float = 0.8          # optics + pixel blur of a point
    noise_dn: float = 8.0              # read noise, grey levels (1 sigma)
    saturation_dn: float = 4095.0      # 12-bit full well
    background_dn: float = 1400.0      # mean terrain level
    snr1_distance_m: float = 7.5       # the marker's DIA signal-to-noise ratio is 1 here (seed 6.5.2) ...
    snr1_noise_dn: float = 8.0         # ... at this read noise (fixes the LED brightness)
    head_height_m: float = 1.5         # above the ground, for the tables' viewing geometry
    marker_height_m: float = 0.09      # above the ground


@dataclass
class StereoRig:
    left: Camera
    right: Camera
    photometry: Photometry = field(default_factory=Photometry)

    @property
    def cameras(self) -> dict[str, Camera]:
        return {"left": self.left, "right": self.right}

    @property
    def image_size(self) -> tuple[int, int]:
        return self.left.image_size

    @property
    def baseline_m(self) -> float:
        return float(np.linalg.norm(self.left.centre_scs - self.right.centre_scs))

    @property
    def f_px(self) -> float:
        return float(self.left.K[0, 0])

    # -- photometry -------------------------------------------------------------------------
    def elevation(self, distance_m: float) -> float:
        """Angle under which the head sees a marker at slant ``distance_m`` (tables' geometry)."""
        ph = self.photometry
        return math.asin(min(1.0, (ph.head_height_m - ph.marker_height_m) / distance_m))

    def marker_area_px(self, distance_m: float, elevation_rad: float | None = None) -> float:
        """Image area (pixels) of one active marker (seed Table 2)."""
        ph = self.photometry
        e = self.elevation(distance_m) if elevation_rad is None else elevation_rad
        k = 1.0 - ph.led_top_fraction + ph.led_top_fraction * math.sin(max(0.0, e))
        return (self.f_px * ph.led_size_m / distance_m) ** 2 * k

    def spot_sigma_px(self, distance_m: float, elevation_rad: float | None = None) -> float:
        d = math.sqrt(self.marker_area_px(distance_m, elevation_rad))
        return math.sqrt(self.photometry.psf_sigma_px ** 2 + d * d / 16.0)

    def led_energy_dn(self, distance_m: float, elevation_rad: float | None = None) -> float:
        """Total signal of a lit marker (DN summed over the spot), falling with 1/distance^2,
        scaled so that the DIA peak SNR is 1 at ``snr1_distance_m``."""
        ph = self.photometry
        d1 = ph.snr1_distance_m
        s1 = self.spot_sigma_px(d1)
        e1 = math.sqrt(2.0) * ph.snr1_noise_dn * 2.0 * math.pi * s1 * s1  # peak = sqrt(2) sigma_n
        return e1 * (d1 / distance_m) ** 2

    def marker_snr(self, distance_m: float, noise_dn: float | None = None) -> float:
        """Peak signal of a marker in a difference image over that image's noise."""
        n = self.photometry.noise_dn if noise_dn is None else noise_dn
        s = self.spot_sigma_px(distance_m)
        return self.led_energy_dn(distance_m) / (2.0 * math.pi * s * s) / (math.sqrt(2.0) * n)

    def marker_range_m(self, snr: float = 1.0, noise_dn: float | None = None) -> float:
        """Distance where the marker SNR falls to ``snr`` (bisection)."""
        lo, hi = 0.3, 100.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if self.marker_snr(mid, noise_dn) > snr else (lo, mid)
        return 0.5 * (lo + hi)

    # -- coverage (Table 3) -------------------------------------------------------------------
    def _interval(self, cam: Camera, depth: float) -> tuple[float, float]:
        xs = np.linspace(-3.0 * depth, 3.0 * depth, 24001)
        pts = np.stack([xs, np.zeros_like(xs), np.full_like(xs, depth)], axis=1)
        ok = cam.in_image(cam.project(pts)) & (cam.to_camera(pts)[:, 2] > 0)
        return float(xs[ok].min()), float(xs[ok].max())

    def mono_range_m(self, distance_m: float) -> float:
        """Width seen by one camera across the boresight at ``distance_m`` (seed Table 3)."""
        a, b = self._interval(self.left, distance_m)
        return b - a

    def stereo_coverage_m(self, distance_m: float) -> float:
        """Width seen by both cameras at ``distance_m`` (seed Table 3)."""
        la, lb = self._interval(self.left, distance_m)
        ra, rb = self._interval(self.right, distance_m)
        return max(0.0, min(lb, rb) - max(la, ra))


def stereo_rig(f_px: float = 2500.0, image_size: tuple[int, int] = (1024, 1024), baseline_m: float = 0.515,
               toe_in_deg: float = 5.08, dist=(-0.01, 0.0, 0.0, 0.0, 0.0),
               photometry: Photometry | None = None) -> StereoRig:
    """A symmetric rig: each camera turned ``toe_in_deg`` towards the other."""
    K = intrinsics(f_px, image_size)
    a = math.radians(toe_in_deg)
    cams = {}
    for name, sx, sa in (("left", -1.0, 1.0), ("right", 1.0, -1.0)):
        # camera z axis in the SCS: (sin(sa*a), 0, cos(sa*a)); R's rows are the camera axes
        R = rot_y(sa * a).T
        c = np.array([sx * baseline_m / 2.0, 0.0, 0.0])
        cams[name] = Camera(K, np.asarray(dist, float), R, -R @ c, image_size, name)
    return StereoRig(cams["left"], cams["right"], photometry or Photometry())


def with_noise(rig: StereoRig, noise_dn: float) -> StereoRig:
    return StereoRig(rig.left, rig.right, replace(rig.photometry, noise_dn=noise_dn))


def at_image_size(rig: StereoRig, image_size: tuple[int, int]) -> StereoRig:
    """The same head read out at another resolution (a calibration made on half-size panorama
    images, used at full size): focal lengths and principal point scaled, the extrinsics and the
    distortion (in normalised coordinates) unchanged."""
    if tuple(image_size) == tuple(rig.image_size):
        return rig
    sx, sy = image_size[0] / rig.image_size[0], image_size[1] / rig.image_size[1]
    cams = {}
    for name, c in rig.cameras.items():
        K = c.K.copy()
        K[0, 0], K[0, 1], K[1, 1] = K[0, 0] * sx, K[0, 1] * sx, K[1, 1] * sy
        K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
        cams[name] = Camera(K, c.dist.copy(), c.R.copy(), c.t.copy(), (int(image_size[0]), int(image_size[1])), name)
    return StereoRig(cams["left"], cams["right"], rig.photometry)


#: seed Tables 2 and 3 (distance m -> value)
SEED_TABLE2_AREA_PX = {1.6: 25.0, 7.5: 1.0, 10.0: 0.6, 20.0: 0.15}
SEED_TABLE3_MONO_M = {1.6: 0.65, 10.0: 4.10, 20.0: 8.20}
SEED_TABLE3_STEREO_M = {1.6: 0.44, 10.0: 2.78, 20.0: 5.06}
