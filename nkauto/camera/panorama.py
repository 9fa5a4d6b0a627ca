"""The Imaging Head's stereo panorama: its data types and the PANORAMA_DIR format.

Panoramas are acquired in simulation by :mod:`nkauto.sim.panorama`.

A panorama is ``rings`` (tilt) x ``segments`` (pan) stereo pairs with overlap between
neighbouring segments and between the two rings (the calibration of the pan and tilt axes
needs both, seed 3.4.3). Images are rendered from a textured heightmap through a *true* rig and
PTU that were disturbed "after landing"; the panorama carries the *nominal* rig and PTU, which
is all the ground station knows before calibration. The PTU does not reach the commanded grid
exactly: each view records the angles it reports (encoder read-back), which deviate from the
grid by ``angle_jitter_deg`` (seed 3.4.5).

Directory format (see docs/calibration.md)::

    panorama.yaml   format: nkauto-panorama/1
                    rig: rig.yaml                   # nominal rig, SEQ_DIR rig format
                    ptu: {pan_offset_deg: 0, tilt_offset_deg: 0, axis_skew_deg: 0,
                          mount_roll_deg: 0, mount_pitch_deg: 0}   # nominal PTU
                    head_position_m: [x, y, z]      # PTU centre (SCS origin) in the world
                    views: [{ring: 0, segment: 0, pan_deg: .., tilt_deg: ..,
                             left: r0_s00_left.png, right: r0_s00_right.png}, ...]
    rig.yaml        the nominal rig
    *.png           16-bit grey images (12-bit DN)
    truth.yaml      optional, for benchmarks: rig: truth_rig.yaml, ptu: {...},
                    heights: truth_heights.npy, resolution_m: r, origin_m: [x0, y0]
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from nkauto import spec
from nkauto.camera.ptu import PTU
from nkauto.camera.rig import StereoRig
from nkauto.camera.seqdir import read_grey_image, read_rig, rig_from_mapping
from nkauto.errors import MissionError, UserError
from nkauto.files import load_npy, named_file, read_checked, replace_dir, write_text_atomic
from nkauto.yaml_source import mark_of

FORMAT = "nkauto-panorama/1"
CALIBRATION_FORMAT = "nkauto-calibration/1"
PTU_FIELDS = ("pan_offset", "tilt_offset", "axis_skew", "mount_roll", "mount_pitch")

@dataclass
class View:
    """One stereo pair of the panorama."""

    ring: int
    segment: int
    pan_rad: float                 # PTU angles of this pair (as the PTU reports them)
    tilt_rad: float
    left: np.ndarray               # uint16 images (12-bit DN), shape (H, W)
    right: np.ndarray

    def image(self, which: str) -> np.ndarray:
        return self.left if which == "left" else self.right


@dataclass
class Panorama:
    rig: StereoRig                 # the NOMINAL rig (what ground believes before calibration)
    ptu: PTU                       # the nominal PTU (zero misalignment)
    head_position_m: np.ndarray    # world (lander-fixed) position of the PTU centre, shape (3,)
    views: list[View]
    truth: dict | None = None      # {"rig", "ptu", "heights", "resolution_m", "origin_m"}
    path: Path | None = None
    _index: dict = field(default_factory=dict, repr=False, compare=False)

    def view(self, ring: int, segment: int) -> View:
        if not self._index:
            self._index.update({(v.ring, v.segment): v for v in self.views})
        try:
            return self._index[(ring, segment)]
        except KeyError:
            raise KeyError(f"no view ring {ring} segment {segment}") from None

    @property
    def rings(self) -> list[int]:
        return sorted({v.ring for v in self.views})

    @property
    def segments(self) -> list[int]:
        return sorted({v.segment for v in self.views})

    def has(self, ring: int, segment: int) -> bool:
        try:
            self.view(ring, segment)
            return True
        except KeyError:
            return False


def camera_pose_world(rig: StereoRig, ptu: PTU, head_position_m, pan_rad: float, tilt_rad: float,
                      which: str) -> tuple[np.ndarray, np.ndarray]:
    """(R_world_cam, C_world): camera-to-world rotation (columns = camera axes in the world) and
    the optical centre in the world, for PTU angles (pan, tilt)."""
    cam = rig.cameras[which]
    R_ws = ptu.R_world_scs(pan_rad, tilt_rad)
    return R_ws @ cam.R.T, np.asarray(head_position_m, float) + R_ws @ cam.centre_scs


# -- files -------------------------------------------------------------------------------------
def _rig_dict(rig: StereoRig) -> dict[str, Any]:
    W, H = rig.image_size
    return {"image_size": [W, H],
            **{n: {"K": c.K.tolist(), "dist": c.dist.tolist(), "R": c.R.tolist(), "t": c.t.tolist()}
               for n, c in rig.cameras.items()}}


def ptu_dict(ptu: PTU) -> dict[str, float]:
    return {f"{k}_deg": math.degrees(getattr(ptu, f"{k}_rad")) for k in PTU_FIELDS}


def _dump(path: Path, doc: Any) -> None:
    path.write_text(yaml.safe_dump(doc, default_flow_style=None, sort_keys=False))


def save_panorama(pano: Panorama, directory: str | Path) -> Path:
    """Write ``pano`` as a PANORAMA_DIR (atomically: a temporary folder renamed into place; an
    existing panorama there is replaced)."""
    root = Path(directory)
    with replace_dir(root) as tmp:
        _dump(tmp / "rig.yaml", _rig_dict(pano.rig))
        rows = []
        for v in pano.views:
            names = {w: f"r{v.ring}_s{v.segment:02d}_{w}.png" for w in ("left", "right")}
            for w, name in names.items():
                if not cv2.imwrite(str(tmp / name), np.asarray(v.image(w), np.uint16)):
                    raise UserError(f"{root / name}: could not write the image")
            rows.append({"ring": v.ring, "segment": v.segment, "pan_deg": math.degrees(v.pan_rad),
                         "tilt_deg": math.degrees(v.tilt_rad), **names})
        _dump(tmp / "panorama.yaml", {"format": FORMAT, "rig": "rig.yaml", "ptu": ptu_dict(pano.ptu),
                                      "head_position_m": np.asarray(pano.head_position_m, float).tolist(),
                                      "views": rows})
        if pano.truth is not None:
            t = pano.truth
            _dump(tmp / "truth_rig.yaml", _rig_dict(t["rig"]))
            np.save(tmp / "truth_heights.npy", np.asarray(t["heights"], np.float32))
            _dump(tmp / "truth.yaml", {"rig": "truth_rig.yaml", "ptu": ptu_dict(t["ptu"]),
                                       "heights": "truth_heights.npy", "resolution_m": float(t["resolution_m"]),
                                       "origin_m": [float(t["origin_m"][0]), float(t["origin_m"][1])]})
    return root


PTU_SPEC = spec.Obj({f"{k}_deg": spec.Num(unit="deg", default=0.0) for k in PTU_FIELDS}, default={},
                    doc="PTU misalignment: offsets of the pan and tilt encoders, axis skew, mount tilt")
VIEW_SPEC = spec.Obj({"ring": spec.Int(min=0), "segment": spec.Int(min=0),
                      "pan_deg": spec.Num(unit="deg", doc="the angles the PTU reported for this pair"),
                      "tilt_deg": spec.Num(unit="deg"), "left": spec.Str(), "right": spec.Str()},
                     required=("ring", "segment", "pan_deg", "tilt_deg", "left", "right"))
PANORAMA_SPEC = spec.Obj({
    "format": spec.Enum([FORMAT]),
    "rig": spec.Str(doc="the nominal rig's file (SEQ_DIR rig.yaml format)"),
    "ptu": PTU_SPEC,
    "head_position_m": spec.Matrix((3,), doc="the PTU centre (SCS origin) in the world, metres"),
    "views": spec.ListOf(VIEW_SPEC, min_len=1),
}, required=("format", "rig", "head_position_m", "views"), doc="panorama.yaml")
TRUTH_SPEC = spec.Obj({"rig": spec.Str(), "ptu": PTU_SPEC, "heights": spec.Str(doc="a .npy heightmap"),
                       "resolution_m": spec.Num(unit="m", gt=0), "origin_m": spec.Vec2(unit="m")},
                      required=("rig", "ptu", "heights", "resolution_m", "origin_m"), doc="truth.yaml (benchmarks)")
CALIBRATION_SPEC = spec.Obj({"format": spec.Enum([CALIBRATION_FORMAT]), "rig": spec.Raw(doc="SEQ_DIR rig format"),
                             "ptu": PTU_SPEC, "report": spec.Raw(default=None, doc="ignored on reading")},
                            required=("format", "rig"), doc="what nkauto calibrate writes")


def _ptu(d: Any) -> PTU:
    return PTU(**{f"{k}_rad": float(d[f"{k}_deg"]) for k in PTU_FIELDS})


def load_panorama(directory: str | Path) -> Panorama:
    """Read and check a PANORAMA_DIR; every problem is one line naming the file (with line:col in
    the YAML files)."""
    root = Path(directory)
    if not root.is_dir():
        raise UserError(f"{directory}: no such panorama directory")
    d = read_checked(root / "panorama.yaml", PANORAMA_SPEC, "panorama file")
    rig = read_rig(named_file(d, "rig", root, "rig file", "panorama.yaml", "a rig file"))
    views, seen = [], set()
    for k, row in enumerate(d["views"]):
        key = (row["ring"], row["segment"])
        if key in seen:
            raise MissionError(f"views[{k}]: ring {key[0]} segment {key[1]} appears twice", mark_of(d["views"], k))
        seen.add(key)
        files = {w: named_file(row, w, root, "image file", "panorama.yaml", "an image", f"views[{k}].{w}")
                 for w in ("left", "right")}
        imgs = {w: read_grey_image(f, rig.image_size, "the rig").astype(np.uint16) for w, f in files.items()}
        views.append(View(row["ring"], row["segment"], row["pan_deg"], row["tilt_deg"], imgs["left"], imgs["right"]))
    truth = None
    tf = root / "truth.yaml"
    if tf.is_file():
        t = read_checked(tf, TRUTH_SPEC, "truth file")
        truth = {"rig": read_rig(named_file(t, "rig", root, "rig file", "truth.yaml", "a rig file")),
                 "ptu": _ptu(t["ptu"]),
                 "heights": load_npy(named_file(t, "heights", root, "heights file", "truth.yaml", "a .npy"),
                                     "truth heights", ndim=2),
                 "resolution_m": t["resolution_m"], "origin_m": tuple(t["origin_m"])}
    return Panorama(rig, _ptu(d["ptu"]), np.asarray(d["head_position_m"], float), views, truth, root)


# -- calibration files -------------------------------------------------------------------------
def save_calibration(rig: StereoRig, ptu: PTU, path: str | Path, extra: dict | None = None) -> Path:
    """Write a calibrated head (rig in the SEQ_DIR rig format + PTU) atomically; ``extra`` is
    stored under ``report`` (ignored on reading)."""
    doc = {"format": CALIBRATION_FORMAT, "rig": _rig_dict(rig), "ptu": ptu_dict(ptu)}
    if extra:
        doc["report"] = extra
    return write_text_atomic(path, yaml.safe_dump(doc, default_flow_style=None, sort_keys=False))


def load_calibration(path: str | Path) -> tuple[StereoRig, PTU]:
    """Read what ``nkauto calibrate`` wrote: (rig, ptu); every problem is one located line."""
    d = read_checked(path, CALIBRATION_SPEC, "calibration file")
    return rig_from_mapping(d["rig"], mark_of(d, "rig"), "rig"), _ptu(d["ptu"])


__all__ = ["CALIBRATION_FORMAT", "FORMAT", "Panorama", "View", "camera_pose_world", "load_calibration",
           "load_panorama", "ptu_dict", "save_calibration", "save_panorama"]
