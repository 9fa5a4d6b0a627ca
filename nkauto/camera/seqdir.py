"""The SEQ_DIR format: one flashing sequence on disk, for simulated and real testbed data.

```
rig.yaml      image_size: [w, h]
              left:  {K: 3x3, dist: [k1, k2, p1, p2, k3], R: 3x3, t: [3]}   # X_cam = R X_scs + t
              right: {...}
markers.yaml  markers: [[x, y, z], ...]        # rover frame (OCS), metres; index = LED id
frames.yaml   frames: [{file: l_ref.png, camera: left, leds_on: []}, ...]
              optional: gravity: {up_scs: [3], roll_deg: r, pitch_deg: p}   # inclinometer
              optional: prediction: {position_m: [3], euler_zxz_deg: [3]}  # predicted pose (ROI)
*.png         8- or 16-bit grey images
```
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from nkauto.camera.frame import Frame
from nkauto.camera.frames import is_rotation
from nkauto.camera.pinhole import Camera
from nkauto.camera.rig import Photometry, StereoRig
from nkauto.errors import UserError


@dataclass
class SeqData:
    rig: StereoRig
    markers: np.ndarray                 # (n, 3) OCS
    frames: list[Frame]
    gravity: dict[str, Any] | None = None
    path: Path | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def _yaml(path: Path) -> Any:
    if not path.is_file():
        raise UserError(f"{path}: no such file")
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise UserError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None


def _array(value: Any, shape: tuple[int, ...], where: str) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise UserError(f"{where}: expected numbers of shape {shape}") from None
    if a.shape != shape:
        raise UserError(f"{where}: expected shape {list(shape)}, got {list(a.shape)}")
    if not np.all(np.isfinite(a)):
        raise UserError(f"{where}: values must be finite")
    return a


def read_grey_image(path: Path, size: tuple[int, int], size_source: str) -> np.ndarray:
    """An 8- or 16-bit grey image of ``size`` (W, H); a :class:`UserError` naming the file
    otherwise (``size_source`` says where the expected size came from)."""
    if not path.is_file():
        raise UserError(f"{path}: no such image file")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise UserError(f"{path}: unreadable image")
    if img.ndim != 2 or img.dtype not in (np.uint8, np.uint16):
        raise UserError(f"{path}: expected an 8- or 16-bit grey image, got {img.dtype} with shape {img.shape}")
    W, H = size
    if img.shape != (H, W):
        raise UserError(f"{path}: image is {img.shape[1]}x{img.shape[0]}, {size_source} says {W}x{H}")
    return img


def rig_from_mapping(d: Any, where: str) -> StereoRig:
    """A rig from a mapping in the SEQ_DIR rig format (image_size, left, right, photometry);
    every problem is a :class:`UserError` naming ``where`` (a file, or a file and a key)."""
    if not isinstance(d, dict):
        raise UserError(f"{where}: expected a mapping with image_size, left, right")
    size = _array(d.get("image_size"), (2,), f"{where}: image_size")
    if np.any(size < 1) or np.any(size != np.round(size)):
        raise UserError(f"{where}: image_size must be two positive integers")
    cams = {}
    for name in ("left", "right"):
        c = d.get(name)
        if not isinstance(c, dict):
            raise UserError(f"{where}: missing camera '{name}'")
        K = _array(c.get("K"), (3, 3), f"{where}: {name}.K")
        R = _array(c.get("R"), (3, 3), f"{where}: {name}.R")
        if not is_rotation(R, 1e-5):
            raise UserError(f"{where}: {name}.R is not a rotation matrix (R R^T != I or det != 1)")
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise UserError(f"{where}: {name}.K must have positive focal lengths")
        cams[name] = Camera(K, _array(c.get("dist", [0] * 5), (5,), f"{where}: {name}.dist"), R,
                            _array(c.get("t"), (3,), f"{where}: {name}.t"), (int(size[0]), int(size[1])), name)
    ph = Photometry(**d["photometry"]) if isinstance(d.get("photometry"), dict) else Photometry()
    return StereoRig(cams["left"], cams["right"], ph)


def read_rig(path: Path) -> StereoRig:
    return rig_from_mapping(_yaml(path), str(path))


def load_seqdir(path: str | Path) -> SeqData:
    """Read and check a SEQ_DIR; every problem is a :class:`UserError` naming the file."""
    root = Path(path)
    if not root.is_dir():
        raise UserError(f"{path}: no such sequence directory")
    rig = read_rig(root / "rig.yaml")
    md = _yaml(root / "markers.yaml")
    if not isinstance(md, dict) or not isinstance(md.get("markers"), list) or not md["markers"]:
        raise UserError(f"{root / 'markers.yaml'}: expected 'markers:' a list of [x, y, z]")
    markers = _array(md["markers"], (len(md["markers"]), 3), f"{root / 'markers.yaml'}: markers")
    fd = _yaml(root / "frames.yaml")
    if not isinstance(fd, dict) or not isinstance(fd.get("frames"), list) or not fd["frames"]:
        raise UserError(f"{root / 'frames.yaml'}: expected 'frames:' a list of {{file, camera, leds_on}}")
    frames = []
    for k, f in enumerate(fd["frames"]):
        where = f"{root / 'frames.yaml'}: frames[{k}]"
        if not isinstance(f, dict) or not {"file", "camera", "leds_on"} <= set(f):
            raise UserError(f"{where}: needs file, camera and leds_on")
        if f["camera"] not in ("left", "right"):
            raise UserError(f"{where}: camera must be 'left' or 'right', got {f['camera']!r}")
        leds = f["leds_on"] or []
        if not isinstance(leds, list) or not all(isinstance(i, int) and 0 <= i < len(markers) for i in leds):
            raise UserError(f"{where}: leds_on must list LED ids 0..{len(markers) - 1}")
        img = read_grey_image(root / str(f["file"]), rig.image_size, "rig.yaml")
        frames.append(Frame(f["camera"], tuple(leds), img, (0, 0), str(f["file"])))
    for cam in ("left", "right"):
        if not any(fr.camera == cam and not fr.leds_on for fr in frames):
            raise UserError(f"{root / 'frames.yaml'}: no reference image (leds_on: []) for the {cam} camera")
    grav = fd.get("gravity")
    if grav is not None:
        if not isinstance(grav, dict) or not {"up_scs", "roll_deg", "pitch_deg"} <= set(grav):
            raise UserError(f"{root / 'frames.yaml'}: gravity needs up_scs, roll_deg, pitch_deg")
        grav = {"up_scs": _array(grav["up_scs"], (3,), "gravity.up_scs"),
                "roll": math.radians(float(grav["roll_deg"])), "pitch": math.radians(float(grav["pitch_deg"]))}
    extra: dict[str, Any] = {}
    pred = fd.get("prediction")
    if pred is not None:
        if not isinstance(pred, dict) or not {"position_m", "euler_zxz_deg"} <= set(pred):
            raise UserError(f"{root / 'frames.yaml'}: prediction needs position_m and euler_zxz_deg")
        e = np.radians(_array(pred["euler_zxz_deg"], (3,), "prediction.euler_zxz_deg"))
        extra["v_pred"] = np.concatenate([e, _array(pred["position_m"], (3,), "prediction.position_m")])
    return SeqData(rig, markers, frames, grav, root, extra)


def _cam_dict(c: Camera) -> dict[str, Any]:
    return {"K": c.K.tolist(), "dist": c.dist.tolist(), "R": c.R.tolist(), "t": c.t.tolist()}


def save_seqdir(seq: SeqData, path: str | Path) -> Path:
    """Write a sequence (full-frame images as 16-bit PNG) in the SEQ_DIR format."""
    root = Path(path)
    root.mkdir(parents=True, exist_ok=True)
    W, H = seq.rig.image_size
    rig = {"image_size": [W, H], "left": _cam_dict(seq.rig.left), "right": _cam_dict(seq.rig.right)}
    (root / "rig.yaml").write_text(yaml.safe_dump(rig, default_flow_style=None, sort_keys=False))
    (root / "markers.yaml").write_text(yaml.safe_dump({"markers": np.asarray(seq.markers).tolist()},
                                                      default_flow_style=None))
    rows = []
    for k, fr in enumerate(seq.frames):
        img = fr.image
        if fr.origin != (0, 0) or img.shape != (H, W):
            full = np.zeros((H, W), img.dtype)
            x0, y0 = fr.origin
            full[y0:y0 + img.shape[0], x0:x0 + img.shape[1]] = img
            img = full
        name = fr.file or f"{fr.camera}_{k:02d}_{'ref' if not fr.leds_on else 'led' + '_'.join(map(str, fr.leds_on))}.png"
        cv2.imwrite(str(root / name), img)
        rows.append({"file": name, "camera": fr.camera, "leds_on": list(fr.leds_on)})
    doc: dict[str, Any] = {"frames": rows}
    if seq.gravity is not None:
        doc["gravity"] = {"up_scs": np.asarray(seq.gravity["up_scs"]).tolist(),
                          "roll_deg": math.degrees(seq.gravity["roll"]), "pitch_deg": math.degrees(seq.gravity["pitch"])}
    if seq.extra.get("v_pred") is not None:
        v = np.asarray(seq.extra["v_pred"], float)
        doc["prediction"] = {"position_m": v[3:].tolist(), "euler_zxz_deg": np.degrees(v[:3]).tolist()}
    (root / "frames.yaml").write_text(yaml.safe_dump(doc, default_flow_style=None, sort_keys=False))
    return root
