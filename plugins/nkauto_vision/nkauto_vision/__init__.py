"""nkauto vision plugin: perceptions ``active_marker`` and ``passive_feature`` and the
``stereo_pose`` localiser (seed §6.5-6.6). See docs/vision.md.

Pure algorithms live in :mod:`.pose` (triangulation, linear guess, Gauss-Newton) and
:mod:`.detect` (difference image analysis, motion fragments); :mod:`.passive` fits the rover's
silhouette edges; :mod:`.localiser` wires them to the mission's rover interface.
"""
from __future__ import annotations

from typing import Any

from nkauto.api import Commands, Registrar, hookimpl, spec
from nkauto_vision.localiser import (
    ActiveMarkerPerception,
    StereoPoseEstimator,
    StereoPoseLocaliser,
)

NKAUTO_API = "1.0"


def make_perception(name: str, options: dict[str, Any] | None = None) -> Any:
    options = options or {}
    if name == "active_marker":
        return ActiveMarkerPerception(gate_m=options.get("gate_m", 0.03))
    if name == "passive_feature":
        from nkauto_vision.passive import PassiveFeaturePerception
        return PassiveFeaturePerception()
    raise ValueError(f"unknown perception '{name}' (known: active_marker, passive_feature)")


_LOC_PARAMS = {
    "perception": spec.Enum(["active_marker", "passive_feature"], default=None,
                            doc="feature extraction (default: the mission's plugins.perception, else active_marker; "
                                "passive_feature: never the markers)"),
    "inclinometer": spec.Bool(default=True, doc="fuse the rover's inclinometer roll and pitch"),
    "follow_ptu": spec.Bool(default=True, doc="point the PTU at the predicted rover before each fix"),
    "ptu_deadband_deg": spec.Num(unit="deg", min=0, default=2.0, doc="the PTU follows the predicted rover only when "
                             "it is further than this off the pointing (0: every fix; docs/vision.md)"),
    "passive_tracking": spec.Bool(default=True, doc="a passive fix refines from a close prediction first and "
                                  "searches only when that fit is implausible (docs/vision.md)"),
    "calibration": spec.File(default=None, keywords=("nominal",),
                             doc="the head calibration to use (a file nkauto calibrate wrote, relative to the "
                                 "mission file); default or 'nominal': the nominal head"),
    "noise_dn": spec.Num(min=0, default=None, doc="the cameras' pixel noise the detector assumes (grey levels; "
                                                  "default: the head model's, 8)"),
    "gate_m": spec.Num(unit="m", min=0.001, default=0.03, doc="search gate around the predicted marker constellation"),
    "min_snr": spec.Num(min=0.1, default=3.0, doc="marker SNR a fix needs: sets the range of one sequence and of "
                                                  "stacked ones (the range policy, docs/vision.md)"),
    "baseline_from_markers": spec.Bool(default=True, doc="measure the stereo baseline from the markers at the first "
                                       "fix within 3 m (the rover stands for 4 stacked sequences); docs/vision.md"),
    "stacked_interval_s": spec.Num(unit="s", min=0, default=10.0, doc="how long the rover drives on dead "
                                   "reckoning after a stacked fix (it stands for those)"),
    "vergence_sigma_mrad": spec.Num(unit="mrad", min=0, default=0.1, doc="1 sigma of the believed head's "
                                    "vergence error (the calibration's weak mode): a fix at range r shares an error "
                                    "r^2 sigma / b along the line of sight, which arrivals allow for"),
    "max_sequences": spec.Int(min=2, max=64, default=16, doc="the most flashing sequences stacked for one fix"),
    "exposure_s": spec.Num(unit="s", gt=0, default=0.02, doc="exposure of each image"),
    "readout_s": spec.Num(unit="s", min=0, default=0.05, doc="readout of each image's region of interest"),
}


@hookimpl
def nkauto_register_perceptions(registry: Registrar) -> None:
    registry.add("active_marker", lambda build: make_perception("active_marker", dict(build.options)),
                 doc="active LED markers: flashing sequence, difference images, sub-pixel centroids")
    registry.add("passive_feature", lambda build: make_perception("passive_feature", dict(build.options)),
                 doc="passive features: the rover's silhouette edges fitted in both cameras")


@hookimpl
def nkauto_register_localisers(registry: Registrar) -> None:
    registry.add("stereo_pose", StereoPoseLocaliser, params=_LOC_PARAMS,
                 doc="Imaging Head stereo model-based pose estimation (seed 6.6)")


@hookimpl
def nkauto_add_commands(commands: Commands) -> None:
    from nkauto_vision import bench

    bench.add_commands(commands)


__all__ = ["ActiveMarkerPerception", "StereoPoseEstimator", "StereoPoseLocaliser", "make_perception"]
