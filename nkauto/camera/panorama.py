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

from nkauto.camera.ptu import PTU
from nkauto.camera.rig import StereoRig
from nkauto.camera.seqdir import read_grey_image, read_rig, rig_from_mapping
from nkauto.errors import Mark, MissionError, UserError
from nkauto.files import replace_dir, write_text_atomic
from nkauto.yaml_source import load_yaml, mark_of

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


def _err(msg: str, mark: Mark | None) -> MissionError:
    return MissionError(msg, mark)


def _number(container, key, where_mark) -> float:
    v = container.get(key) if isinstance(container, dict) else None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise _err(f"'{key}' must be a finite number, got {v!r}", mark_of(container, key) or where_mark)
    return float(v)


def _read_ptu(d: Any, mark: Mark | None) -> PTU:
    if not isinstance(d, dict):
        raise _err("'ptu' must be a mapping of " + ", ".join(f"{k}_deg" for k in PTU_FIELDS), mark)
    unknown = set(d) - {f"{k}_deg" for k in PTU_FIELDS}
    if unknown:
        k = sorted(unknown)[0]
        raise _err(f"'ptu' has an unknown key '{k}' (known: {', '.join(f'{k}_deg' for k in PTU_FIELDS)})",
                   mark_of(d, k) or mark)
    return PTU(**{f"{k}_rad": math.radians(_number(d, f"{k}_deg", mark)) if f"{k}_deg" in d else 0.0
                  for k in PTU_FIELDS})


def _rig_file(root: Path, name: Any, mark: Mark | None) -> StereoRig:
    if not isinstance(name, str) or not name:
        raise _err("'rig' must name a rig file (SEQ_DIR rig.yaml format)", mark)
    return read_rig(root / name)


def load_panorama(directory: str | Path) -> Panorama:
    """Read and check a PANORAMA_DIR; every problem is a :class:`UserError` naming the file
    (with line:col in YAML files)."""
    root = Path(directory)
    if not root.is_dir():
        raise UserError(f"{directory}: no such panorama directory")
    f = root / "panorama.yaml"
    d = load_yaml(f)
    fm = getattr(d, "mark", None) or Mark(str(f), 1, 1)
    if not isinstance(d, dict):
        raise _err("expected a mapping with format, rig, ptu, head_position_m, views", fm)
    if d.get("format") != FORMAT:
        raise _err(f"'format' must be {FORMAT!r}, got {d.get('format')!r}", mark_of(d, "format") or fm)
    rig = _rig_file(root, d.get("rig"), mark_of(d, "rig") or fm)
    ptu = _read_ptu(d.get("ptu", {}), mark_of(d, "ptu") or fm)
    hp = d.get("head_position_m")
    if not (isinstance(hp, list) and len(hp) == 3 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                          and math.isfinite(x) for x in hp)):
        raise _err(f"'head_position_m' must be [x, y, z] in metres, got {hp!r}", mark_of(d, "head_position_m") or fm)
    rows = d.get("views")
    if not isinstance(rows, list) or not rows:
        raise _err("'views' must be a non-empty list of {ring, segment, pan_deg, tilt_deg, left, right}",
                   mark_of(d, "views") or fm)
    views, seen = [], set()
    for k, row in enumerate(rows):
        m = mark_of(rows, k) or fm
        if not isinstance(row, dict):
            raise _err(f"views[{k}] must be a mapping", m)
        missing = [key for key in ("ring", "segment", "pan_deg", "tilt_deg", "left", "right") if key not in row]
        if missing:
            raise _err(f"views[{k}] lacks {', '.join(missing)}", m)
        for key in ("ring", "segment"):
            if isinstance(row[key], bool) or not isinstance(row[key], int) or row[key] < 0:
                raise _err(f"views[{k}].{key} must be an integer >= 0, got {row[key]!r}", mark_of(row, key))
        if (row["ring"], row["segment"]) in seen:
            raise _err(f"views[{k}]: ring {row['ring']} segment {row['segment']} appears twice", m)
        seen.add((row["ring"], row["segment"]))
        pan, tilt = (math.radians(_number(row, key, m)) for key in ("pan_deg", "tilt_deg"))
        imgs = {}
        for w in ("left", "right"):
            if not isinstance(row[w], str) or not row[w]:
                raise _err(f"views[{k}].{w} must be an image file name", mark_of(row, w))
            imgs[w] = read_grey_image(root / row[w], rig.image_size, "the rig").astype(np.uint16)
        views.append(View(int(row["ring"]), int(row["segment"]), pan, tilt, imgs["left"], imgs["right"]))
    truth = None
    tf = root / "truth.yaml"
    if tf.is_file():
        t = load_yaml(tf)
        tm = getattr(t, "mark", None) or Mark(str(tf), 1, 1)
        if not isinstance(t, dict) or not {"rig", "ptu", "heights", "resolution_m", "origin_m"} <= set(t):
            raise _err("expected rig, ptu, heights, resolution_m, origin_m", tm)
        hf = root / str(t["heights"])
        try:
            heights = np.load(hf, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise UserError(f"{hf}: cannot read heights ({exc})") from None
        o = t["origin_m"]
        if not (isinstance(o, list) and len(o) == 2):
            raise _err("'origin_m' must be [x0, y0]", mark_of(t, "origin_m"))
        truth = {"rig": _rig_file(root, t["rig"], mark_of(t, "rig")), "ptu": _read_ptu(t["ptu"], mark_of(t, "ptu")),
                 "heights": heights, "resolution_m": _number(t, "resolution_m", tm),
                 "origin_m": (float(o[0]), float(o[1]))}
    return Panorama(rig, ptu, np.asarray(hp, float), views, truth, root)


# -- calibration files -------------------------------------------------------------------------
def save_calibration(rig: StereoRig, ptu: PTU, path: str | Path, extra: dict | None = None) -> Path:
    """Write a calibrated head (rig in the SEQ_DIR rig format + PTU) atomically; ``extra`` is
    stored under ``report`` (ignored on reading)."""
    doc = {"format": CALIBRATION_FORMAT, "rig": _rig_dict(rig), "ptu": ptu_dict(ptu)}
    if extra:
        doc["report"] = extra
    return write_text_atomic(path, yaml.safe_dump(doc, default_flow_style=None, sort_keys=False))


def load_calibration(path: str | Path) -> tuple[StereoRig, PTU]:
    """Read what ``nkauto calibrate`` wrote: (rig, ptu)."""
    p = Path(path)
    d = load_yaml(p)
    fm = getattr(d, "mark", None) or Mark(str(p), 1, 1)
    if not isinstance(d, dict) or d.get("format") != CALIBRATION_FORMAT:
        raise _err(f"'format' must be {CALIBRATION_FORMAT!r}", mark_of(d, "format") if isinstance(d, dict) else fm)
    r = d.get("rig")
    if not isinstance(r, dict):
        raise _err("'rig' must be a mapping (SEQ_DIR rig format)", mark_of(d, "rig") or fm)
    rig = rig_from_mapping(r, f"{p}: rig")
    return rig, _read_ptu(d.get("ptu", {}), mark_of(d, "ptu") or fm)


__all__ = ["CALIBRATION_FORMAT", "FORMAT", "Panorama", "View", "camera_pose_world", "load_calibration",
           "load_panorama", "ptu_dict", "save_calibration", "save_panorama"]
