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

import contextlib
import dataclasses
import math
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from nkauto import spec
from nkauto.camera.frame import Frame
from nkauto.camera.frames import is_rotation
from nkauto.camera.pinhole import Camera
from nkauto.camera.rig import Photometry, StereoRig
from nkauto.errors import Mark, MissionError, UserError
from nkauto.files import read_checked, regular_file, replace_dir
from nkauto.yaml_source import load_yaml, mark_of


@dataclass
class SeqData:
    rig: StereoRig
    markers: np.ndarray                 # (n, 3) OCS
    frames: list[Frame]
    gravity: dict[str, Any] | None = None
    path: Path | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def _ph_field(default: Any) -> spec.Num:
    """A photometry field: a number, defaulting to the dataclass's (every field is a float)."""
    return spec.Num(default=default)


CAMERA_SPEC = spec.Obj({
    "K": spec.Matrix((3, 3), doc="intrinsics (pixels)"),
    "dist": spec.Matrix((5,), default=[0.0] * 5, doc="OpenCV distortion k1, k2, p1, p2, k3"),
    "R": spec.Matrix((3, 3), doc="rotation SCS -> camera (X_cam = R X_scs + t)"),
    "t": spec.Matrix((3,), doc="translation (m)"),
}, required=("K", "R", "t"), doc="one camera of the rig")
PHOTOMETRY_SPEC = spec.Obj({f.name: _ph_field(f.default) for f in dataclasses.fields(Photometry)},
                           default={}, doc="how markers and terrain appear (defaults: the seed's head)")
RIG_SPEC = spec.Obj({"image_size": spec.Matrix((2,), doc="[width, height] in pixels"),
                     "left": CAMERA_SPEC, "right": CAMERA_SPEC, "photometry": PHOTOMETRY_SPEC},
                    required=("image_size", "left", "right"), doc="the stereo rig (SEQ_DIR rig.yaml)")
MARKERS_SPEC = spec.Obj({"markers": spec.ListOf(spec.Matrix((3,)), min_len=1, doc="OCS [x, y, z] (m) per LED id")},
                        required=("markers",))
FRAMES_SPEC = spec.Obj({
    "frames": spec.ListOf(spec.Obj({"file": spec.Str(), "camera": spec.Enum(["left", "right"]),
                                    "leds_on": spec.ListOf(spec.Int(min=0), default=[])},
                                   required=("file", "camera", "leds_on")), min_len=1),
    "gravity": spec.Obj({"up_scs": spec.Matrix((3,)), "roll_deg": spec.Num(unit="deg"),
                         "pitch_deg": spec.Num(unit="deg")}, required=("up_scs", "roll_deg", "pitch_deg"),
                        default=None, doc="the inclinometer: the vertical in the SCS, roll and pitch"),
    "prediction": spec.Obj({"position_m": spec.Matrix((3,)), "euler_zxz_deg": spec.Matrix((3,))},
                           required=("position_m", "euler_zxz_deg"), default=None,
                           doc="the predicted pose (SCS), for the region of interest"),
}, required=("frames",))


@contextlib.contextmanager
def _native_stderr_silenced() -> Iterator[None]:
    """The process's stderr (file descriptor 2) sent to /dev/null for a moment: libpng prints its
    own "libpng error: IHDR: CRC error" line there on a damaged PNG, a second line beside the
    UserError that names the file."""
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:   # no stderr at all: nothing to silence
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def read_grey_image(path: Path, size: tuple[int, int], size_source: str) -> np.ndarray:
    """An 8- or 16-bit grey image of ``size`` (W, H); a :class:`UserError` naming the file
    otherwise (``size_source`` says where the expected size came from)."""
    regular_file(path, "image file")
    with _native_stderr_silenced():
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise UserError(f"{path}: unreadable image")
    if img.ndim != 2 or img.dtype not in (np.uint8, np.uint16):
        raise UserError(f"{path}: expected an 8- or 16-bit grey image, got {img.dtype} with shape {img.shape}")
    W, H = size
    if img.shape != (H, W):
        raise UserError(f"{path}: image is {img.shape[1]}x{img.shape[0]}, {size_source} says {W}x{H}")
    return img


#: the shortest stereo baseline a rig may have (m), and the shortest focal length (px)
MIN_BASELINE_M = 0.001
MIN_FOCAL_PX = 1.0


def rig_from_mapping(d: Any, mark: Mark | None = None, path: str = "") -> StereoRig:
    """A rig from a mapping in the SEQ_DIR rig format (image_size, left, right, photometry),
    checked by :data:`RIG_SPEC`; every problem is a located MissionError (``path`` prefixes it,
    e.g. ``rig`` inside a calibration file)."""
    r = RIG_SPEC.check(d, mark, path)
    size = r["image_size"]
    if np.any(size < 1) or np.any(size != np.round(size)) or np.any(size > 100_000):
        spec.Spec.fail("image_size must be two positive integers (pixels)", mark_of(r, "image_size"),
                       spec_path(path, "image_size"))
    cams = {}
    for name in ("left", "right"):
        c = r[name]
        if not is_rotation(c["R"], 1e-5):
            spec.Spec.fail("not a rotation matrix (R R^T != I or det != 1)", mark_of(c, "R"),
                           spec_path(path, f"{name}.R"))
        K = c["K"]
        if K[0, 0] < MIN_FOCAL_PX or K[1, 1] < MIN_FOCAL_PX:   # 1e-320 px was a singular matrix in calibrate
            spec.Spec.fail(f"the focal lengths K[0][0] and K[1][1] must be at least {MIN_FOCAL_PX:g} px",
                           mark_of(c, "K"), spec_path(path, f"{name}.K"))
        cams[name] = Camera(c["K"], c["dist"], c["R"], c["t"], (int(size[0]), int(size[1])), name)
    # the right camera to the right of the left one (rectified stereo and the head model assume it):
    # a rig with the cameras one above the other, swapped or at one place was a traceback of terrain
    b = cams["left"].R @ (cams["right"].centre_scs - cams["left"].centre_scs)
    if not (np.linalg.norm(b) >= MIN_BASELINE_M and b[0] >= math.cos(math.radians(45)) * np.linalg.norm(b)):
        spec.Spec.fail(f"the cameras are not side by side: the right camera's centre is at [{b[0]:.4g}, {b[1]:.4g}, "
                       f"{b[2]:.4g}] m from the left one's, in the left camera's frame (expected it to the right, "
                       f"along +x within 45 deg, at least {MIN_BASELINE_M * 1000:g} mm away)", mark, path)
    return StereoRig(cams["left"], cams["right"], Photometry(**dict(r["photometry"])))


def spec_path(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def read_rig(path: Path) -> StereoRig:
    """A rig file (SEQ_DIR rig.yaml format)."""
    doc = load_yaml(regular_file(path, "rig file"))
    return rig_from_mapping(doc, getattr(doc, "mark", None) or Mark(str(path), 1, 1))


def load_seqdir(path: str | Path) -> SeqData:
    """Read and check a SEQ_DIR; every problem is one line naming the file (with line:col in the
    YAML files)."""
    root = Path(path)
    if not root.is_dir():
        raise UserError(f"{path}: no such sequence directory")
    rig = read_rig(root / "rig.yaml")
    markers = np.array(read_checked(root / "markers.yaml", MARKERS_SPEC, "markers file")["markers"])
    fd = read_checked(root / "frames.yaml", FRAMES_SPEC, "frames file")
    frames = []
    for k, f in enumerate(fd["frames"]):
        leds = list(f["leds_on"] or [])
        bad = [i for i in leds if i >= len(markers)]
        if bad:
            spec.Spec.fail(f"LED id {bad[0]} has no marker (markers.yaml has {len(markers)}: "
                           f"ids 0..{len(markers) - 1})", mark_of(f, "leds_on"), f"frames[{k}].leds_on")
        img = read_grey_image(root / f["file"], rig.image_size, "rig.yaml")
        frames.append(Frame(f["camera"], tuple(leds), img, (0, 0), f["file"]))
    for cam in ("left", "right"):
        if not any(fr.camera == cam and not fr.leds_on for fr in frames):
            raise MissionError(f"no reference image (leds_on: []) for the {cam} camera",
                               mark_of(fd, "frames"))
    grav = fd["gravity"]
    if grav is not None:
        grav = {"up_scs": grav["up_scs"], "roll": grav["roll_deg"], "pitch": grav["pitch_deg"]}
    extra: dict[str, Any] = {}
    pred = fd["prediction"]
    if pred is not None:
        extra["v_pred"] = np.concatenate([np.radians(pred["euler_zxz_deg"]), pred["position_m"]])
    return SeqData(rig, markers, frames, grav, root, extra)


def _cam_dict(c: Camera) -> dict[str, Any]:
    return {"K": c.K.tolist(), "dist": c.dist.tolist(), "R": c.R.tolist(), "t": c.t.tolist()}


def save_seqdir(seq: SeqData, path: str | Path) -> Path:
    """Write a sequence (full-frame images as 16-bit PNG) in the SEQ_DIR format."""
    with replace_dir(path) as root:
        _write_seqdir(seq, root)
    return Path(path)


def _write_seqdir(seq: SeqData, root: Path) -> None:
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
        lit = "ref" if not fr.leds_on else "led" + "_".join(map(str, fr.leds_on))
        name = fr.file or f"{fr.camera}_{k:02d}_{lit}.png"
        if not cv2.imwrite(str(root / name), img):
            raise UserError(f"{Path(root) / name}: could not write the image")
        rows.append({"file": name, "camera": fr.camera, "leds_on": list(fr.leds_on)})
    doc: dict[str, Any] = {"frames": rows}
    if seq.gravity is not None:
        doc["gravity"] = {"up_scs": np.asarray(seq.gravity["up_scs"]).tolist(),
                          "roll_deg": math.degrees(seq.gravity["roll"]),
                          "pitch_deg": math.degrees(seq.gravity["pitch"])}
    if seq.extra.get("v_pred") is not None:
        v = np.asarray(seq.extra["v_pred"], float)
        doc["prediction"] = {"position_m": v[3:].tolist(), "euler_zxz_deg": np.degrees(v[:3]).tolist()}
    (root / "frames.yaml").write_text(yaml.safe_dump(doc, default_flow_style=None, sort_keys=False))
