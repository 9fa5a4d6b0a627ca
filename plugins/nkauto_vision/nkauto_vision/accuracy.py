"""What ``stereo_pose`` expects of its fixes by range (:class:`nkauto.api.LocalisationModel`), for
the ground's travel cost map.

The stereo error law from the camera model: a disparity error of ``sigma_px`` moves a point at
range ``r`` along the line of sight by ``r**2 * sigma_px / (f * B)`` (focal length ``f`` in
pixels, baseline ``B``), the dominant part of a fix's error. The mode at each range is the range
policy's (:class:`~nkauto_vision.policy.RangePolicy`: its limits come from the believed head's
marker SNR), and each mode has its own disparity-equivalent error, the 95th percentiles that
``nkauto bench localisation`` measures (docs/vision.md, the policy table):

- markers (``am`` and ``am_stacked``): 0.15-0.40 mm per m² of range² at 1.6-7.5 m, i.e.
  0.19-0.52 px with f B = 2500 px x 0.515 m: ``MARKER_SIGMA_PX`` = 0.52 px, the largest;
- passive features: 0.08-0.18 mm per m² at 10-20 m, 0.10-0.23 px: ``PASSIVE_SIGMA_PX`` = 0.25 px.

Beyond ``max_range_m`` (the farthest range the bench qualifies passive fixes at, 20 m) no fix
is expected: those cells are red in the cost map.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: disparity-equivalent 95 % error of a marker fix, pixels (see the module docstring)
MARKER_SIGMA_PX = 0.52
#: disparity-equivalent 95 % error of a passive fix, pixels
PASSIVE_SIGMA_PX = 0.25
#: the farthest range a fix is expected at, metres (the localisation bench's farthest row)
MAX_RANGE_M = 20.0


@dataclass(frozen=True)
class StereoAccuracy:
    """The expected 95 % fix error by range of a head with focal length ``f_px`` and baseline
    ``baseline_m``, under a range policy whose single marker sequence reaches ``single_limit_m``
    and stacked sequences ``marker_limit_m``."""

    f_px: float
    baseline_m: float
    single_limit_m: float
    marker_limit_m: float
    passive_only: bool = False
    max_range_m: float = MAX_RANGE_M

    @classmethod
    def of(cls, rig, policy, max_range_m: float = MAX_RANGE_M) -> StereoAccuracy:
        """From the believed stereo rig and the localiser's range policy."""
        f = float(rig.left.K[0, 0])
        baseline = float(np.linalg.norm(np.asarray(rig.right.centre_scs) - np.asarray(rig.left.centre_scs)))
        single, stacked = policy.limits_m()
        return cls(f, baseline, float(single), float(stacked), bool(policy.passive_only), float(max_range_m))

    def mode_at(self, range_m: float) -> str:
        if range_m > self.max_range_m:
            return "none"
        if self.passive_only or range_m > self.marker_limit_m:
            return "passive"
        return "am" if range_m <= self.single_limit_m else "am_stacked"

    def expected_error_m(self, range_m):
        r = np.asarray(range_m, dtype=np.float64)
        markers = np.logical_and(not self.passive_only, r <= self.marker_limit_m)
        sigma = np.where(markers, MARKER_SIGMA_PX, PASSIVE_SIGMA_PX)
        err = r ** 2 * sigma / (self.f_px * self.baseline_m)
        return np.where(r > self.max_range_m, np.inf, err)
