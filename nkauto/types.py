"""Plain data exchanged between the tree, the plugins and the world (SI units, world frame)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: ``Fix.source`` marks of what the predictor-corrector made of a fix: a gross fix awaiting the
#: next one's verdict gets the suffix; a rejected outlier is replaced by the prediction
SUSPECT_SUFFIX = " (suspect)"
PREDICTED_SOURCE = "predicted (outlier rejected)"
#: the source of a pose carried forward from the last fix by the command (no image taken)
DEAD_RECKONED_SOURCE = "dead reckoning"


@dataclass
class Fix:
    """A localisation fix of the rover (OCS origin) in the world frame.

    ``ok`` False means no usable pose: ``status`` says why ("no markers", "dropout", ...).
    ``t_s`` is when the images were taken (the middle of the capture: a driving rover's mean
    pose), not when the fix was computed. ``z``, ``roll`` and ``pitch`` are the rest of the 3-D pose where the localiser
    estimates it (NaN otherwise); ``mode`` names how it was made (``am``, ``am_stacked``,
    ``passive``, ...), so that a change of mode shows in telemetry.
    """

    t_s: float
    x: float = float("nan")
    y: float = float("nan")
    yaw: float = float("nan")
    ok: bool = True
    status: str = "ok"
    covariance: np.ndarray | None = None  # 3x3 over (x, y, yaw)
    source: str = ""
    z: float = float("nan")
    roll: float = float("nan")
    pitch: float = float("nan")
    mode: str = ""
    #: the localiser's advice: no new fix is worth taking for this long (s); a stacked fix,
    #: taken with the rover standing, sets it so that the rover drives between such fixes
    next_fix_s: float = 0.0
    #: 1 sigma (m) of the error that this fix shares with every fix near here, so that neither
    #: averaging nor the outlier gate sees it: the head's calibration (its vergence moves a far
    #: rover along the line of sight). Arrivals allow for it; ``covariance`` leaves it out.
    systematic_m: float = 0.0

    @property
    def dead_reckoned(self) -> bool:
        """A pose carried forward from the last fix (between fixes), not measured."""
        return self.source == DEAD_RECKONED_SOURCE

    @property
    def unconfirmed(self) -> bool:
        """True for a fix the predictor-corrector doubts: a gross jump awaiting the next fix's
        verdict, or the prediction standing in for a rejected outlier (the rover holds still)."""
        return self.source.endswith(SUSPECT_SUFFIX) or self.source == PREDICTED_SOURCE


@dataclass
class PathPlan:
    """A path segment list (PSL): waypoints (x, y, heading_rad); segment i joins i and i+1."""

    waypoints: list[tuple[float, float, float]]
    status: str = "ok"
    cost: float = 0.0
    planner: str = ""
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def n_segments(self) -> int:
        return max(0, len(self.waypoints) - 1)

    def segment(self, i: int) -> tuple[tuple[float, float], tuple[float, float]]:
        a, b = self.waypoints[i], self.waypoints[i + 1]
        return (a[0], a[1]), (b[0], b[1])

    @property
    def length_m(self) -> float:
        w = np.asarray([p[:2] for p in self.waypoints], dtype=float)
        return float(np.sum(np.hypot(*np.diff(w, axis=0).T))) if len(w) > 1 else 0.0


@dataclass
class IscEvent:
    """Something the piloting level could not handle; the ISC pool classifies and recovers."""

    kind: str  # off_track, no_progress, lost, plugin_error, tether, ...
    t_s: float
    x: float
    y: float
    severity: float = 1.0
    detail: str = ""
    hypothesis: str | None = None  # the hypothesis whose alarm raised it (a discrepancy), if any


#: the active-marker flashing sequence of the seed (§6.5.1): a reference exposure with every LED
#: off, then one exposure per LED
FLASHING_SEQUENCE: tuple[tuple[int, ...], ...] = ((), (0,), (1,), (2,), (3,))


@dataclass
class CaptureRequest:
    """What a localiser asks the Imaging Head for (:class:`nkauto.api.ImagingHead`).

    Both cameras expose together. Each exposure takes ``exposure_s`` and the readout of its
    window ``readout_s`` before the next one starts, so a sequence lasts
    ``len(leds) * (exposure_s + readout_s)`` and the rover, if it drives, moves meanwhile.
    ``repeats`` sequences are taken back to back (stacking: the caller stops the rover first).
    ``windows`` are regions of interest per camera, ``(x0, y0, width, height)`` in full-frame
    pixels (None: the full frame). The defaults are justified in docs/vision.md.
    """

    leds: tuple[tuple[int, ...], ...] = FLASHING_SEQUENCE
    repeats: int = 1
    windows: dict[str, tuple[int, int, int, int]] | None = None
    exposure_s: float = 0.02
    readout_s: float = 0.05

    @property
    def duration_s(self) -> float:
        return self.repeats * len(self.leds) * (self.exposure_s + self.readout_s)


@dataclass
class CapturedSequence:
    """The frames of a capture (both cameras, in capture order, each with its ``t_s``), when it
    started and ended (mission clock), and the PTU angles it was taken at."""

    frames: list[Any]
    t_start_s: float
    t_end_s: float
    ptu_rad: tuple[float, float]


@dataclass(frozen=True)
class PointingReference:
    """A stereo pair of the terrain the Imaging Head took at commanded ``pan_rad``, ``tilt_rad``
    while its calibration held (the lander takes it with the calibration panorama, before the
    run): what the ground compares a new image with to tell whether the PTU slipped."""

    pan_rad: float
    tilt_rad: float
    left: np.ndarray
    right: np.ndarray


@dataclass(frozen=True)
class HeadModel:
    """The Imaging Head as a localiser believes it (the ground's calibration): the stereo rig,
    the PTU and the SCS origin in the world (m)."""

    rig: Any
    ptu: Any
    position_m: np.ndarray


@dataclass(frozen=True)
class PointingImages:
    """What goes down with an operator request about the head's pointing: the reference pair,
    a new left image taken at the reference's commanded pointing, the head model the fixes are
    made with, and the ground's height near the lander (m, guides the stereo search)."""

    reference: PointingReference
    now_left: np.ndarray
    head: HeadModel
    ground_z_m: float

    @property
    def bytes(self) -> int:
        """The size of the new image as downlinked (the reference pair is on the ground already)."""
        return int(self.now_left.nbytes)

    def downlink_s(self, bit_s: float) -> float:
        """Seconds the new image takes to go down at ``bit_s``."""
        return self.bytes * 8.0 / bit_s


#: traversability zones of a terrain planner's zone map (:meth:`nkauto.api.LegPlanner.zone_map`),
#: by code: the red-orange-green map of the seed (§5) plus the cells nobody has seen
ZONES: tuple[str, ...] = ("green", "orange", "red", "unseen")


@dataclass
class TourSite:
    """A site to visit on a tour (``priority`` 1 = must visit; larger = optional)."""

    name: str
    x: float
    y: float
    priority: int = 1
    comment: str = ""


@dataclass
class TourLeg:
    """One leg of a tour: its plan and the tether it uses, has used and leaves (m)."""

    frm: str
    to: str
    plan: PathPlan
    tether_m: float
    used_m: float
    left_m: float


@dataclass
class TourPlan:
    """The order of the visits round the lander under the tether budget, with every leg planned;
    ``reasons`` says why a site was skipped (optional) or is unreachable (must visit)."""

    order: list[str]
    legs: list[TourLeg]
    budget_m: float
    skipped: list[str] = field(default_factory=list)
    unreachable: list[str] = field(default_factory=list)
    reasons: dict[str, str] = field(default_factory=dict)
    ok: bool = True
    table: str = ""

    @property
    def used_m(self) -> float:
        return self.legs[-1].used_m if self.legs else 0.0
