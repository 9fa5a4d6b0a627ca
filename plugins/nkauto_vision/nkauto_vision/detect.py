"""Active-marker detection (seed §6.5.1) and motion fragment analysis, with OpenCV.

:func:`detect_markers` takes one flashing sequence (per camera a reference image and one image
per LED), a region of interest (from the predicted pose) and returns sub-pixel centroids per
camera and LED, plus quality flags: illumination change, image shift (vibration), saturation
(overexposure/blooming), markers not found.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

#: marker centroids in one camera, {led: (u, v)} (full-image pixels)
Constellation = dict[int, tuple[float, float]]


@dataclass
class Detection:
    centroids: dict[str, Constellation] = field(default_factory=dict)
    snr: dict[str, dict[int, float]] = field(default_factory=dict)
    flags: list[str] = field(default_factory=list)
    quality: dict[str, Any] = field(default_factory=dict)
    roi: dict[str, tuple[int, int, int, int]] = field(default_factory=dict)

    def flag(self, text: str) -> None:
        if text not in self.flags:
            self.flags.append(text)


def _clip_roi(roi, origin, shape):
    """ROI (x0, y0, w, h, full-image pixels) -> slices into a frame read out at ``origin``."""
    h, w = shape
    if roi is None:
        return slice(0, h), slice(0, w), origin
    x0, y0 = int(roi[0]) - origin[0], int(roi[1]) - origin[1]
    xa, ya = max(0, x0), max(0, y0)
    xb, yb = min(w, x0 + int(roi[2])), min(h, y0 + int(roi[3]))
    if xb - xa < 8 or yb - ya < 8:
        return None
    return slice(ya, yb), slice(xa, xb), (origin[0] + xa, origin[1] + ya)


class ShiftEstimator:
    """Global translation of an image against a reference (pixels): one Lucas-Kanade step on
    smoothed images over a central crop, with the brightest differences (lit markers) left out."""

    def __init__(self, r: np.ndarray, sigma: float = 1.5, crop: int = 128):
        h, w = r.shape
        self.ys = slice(max(0, h // 2 - crop // 2), min(h, h // 2 + crop // 2))
        self.xs = slice(max(0, w // 2 - crop // 2), min(w, w // 2 + crop // 2))
        self.sigma = sigma
        self.rs = cv2.GaussianBlur(r[self.ys, self.xs], (0, 0), sigma)
        b = 3
        self.gx = (cv2.Sobel(self.rs, cv2.CV_32F, 1, 0, ksize=3) / 8.0)[b:-b, b:-b]
        self.gy = (cv2.Sobel(self.rs, cv2.CV_32F, 0, 1, ksize=3) / 8.0)[b:-b, b:-b]
        self.b = b

    def __call__(self, a: np.ndarray) -> tuple[float, float]:
        b = self.b
        d = (cv2.GaussianBlur(a[self.ys, self.xs], (0, 0), self.sigma) - self.rs)[b:-b, b:-b]
        ad = np.abs(d)
        w = (ad < 4.0 * 1.4826 * (float(np.median(ad[::3, ::3])) + 1e-3)).astype(np.float32)
        gx, gy = self.gx, self.gy
        wgx, wgy = w * gx, w * gy
        A = np.array([[np.sum(wgx * gx), np.sum(wgx * gy)], [np.sum(wgx * gy), np.sum(wgy * gy)]])
        if np.linalg.cond(A) > 1e6:
            return 0.0, 0.0
        sx, sy = np.linalg.solve(A, [np.sum(wgx * d), np.sum(wgy * d)])
        return -float(sx), -float(sy)


def image_shift(r: np.ndarray, a: np.ndarray, sigma: float = 1.5) -> tuple[float, float]:
    return ShiftEstimator(r, sigma)(a)


def _stack(frames: list[Any], sy: slice, sx: slice) -> np.ndarray:
    """The mean of the frames' crops (float32): one frame, or several of a standing rover."""
    if len(frames) == 1:
        return frames[0].image[sy, sx].astype(np.float32)
    acc = np.zeros((sy.stop - sy.start, sx.stop - sx.start), np.float32)
    for f in frames:
        acc += f.image[sy, sx]
    return acc / np.float32(len(frames))


def _robust_sigma(a: np.ndarray) -> float:
    step = max(1, int(math.sqrt(a.size / 4000)))
    sub = a[::step, ::step]
    med = np.median(sub)
    return float(1.4826 * np.median(np.abs(sub - med))) + 1e-6


def _subpixel(s: np.ndarray, y: int, x: int) -> tuple[float, float]:
    """Three-point Gaussian (log) interpolation of a peak; parabola where values are not positive."""
    def one(a, b, c):
        if a > 0 and b > 0 and c > 0:
            la, lb, lc = math.log(a), math.log(b), math.log(c)
            den = la - 2 * lb + lc
            if den < 0:
                return 0.5 * (la - lc) / den
        den = a - 2 * b + c
        return 0.5 * (a - c) / den if den < 0 else 0.0
    h, w = s.shape
    if not (0 < x < w - 1 and 0 < y < h - 1):
        return float(x), float(y)
    dx = one(s[y, x - 1], s[y, x], s[y, x + 1])
    dy = one(s[y - 1, x], s[y, x], s[y + 1, x])
    return x + max(-0.5, min(0.5, dx)), y + max(-0.5, min(0.5, dy))


def detect_markers(frames: list[Any], n_leds: int, roi: dict[str, Any] | None = None,
                   expected: Mapping[str, Constellation | list[Constellation]] | None = None, *,
                   noise_dn: float = 8.0, saturation_dn: float = 4095.0, spot_sigma_px: float = 1.0,
                   min_snr: float = 5.0, gate_px: float = 6.0, gain_tol: float = 0.02,
                   shift_tol_px: float = 0.25, n_required: int | None = None) -> Detection:
    """Difference image analysis per LED in each camera (see module doc).

    ``expected[camera][led]``: predicted centroid (full-image pixels); when given, a marker is
    searched within ``gate_px`` of it (model-based) with a lower threshold; otherwise anywhere
    in the ROI. ``expected[camera]`` may also be a list of such constellations: the best fit wins.

    ``frames`` may hold several flashing sequences taken while the rover stood still (the
    off-line maximum-precision mode): the images of each kind (reference, LED i) are averaged
    before the difference, so the marker SNR grows with the square root of their number."""
    det = Detection()
    for cam in ("left", "right"):
        cf = [f for f in frames if f.camera == cam]
        refs = [f for f in cf if not f.leds_on]
        if not refs:
            det.flag(f"no reference image for the {cam} camera")
            continue
        ref = refs[0]
        cam_roi = (roi or {}).get(cam)
        if cam_roi is None and not (expected or {}).get(cam) and max(ref.image.shape) > 400:
            cam_roi = coarse_roi(cf, ref)
            det.quality.setdefault("coarse_roi", {})[cam] = cam_roi
        cl = _clip_roi(cam_roi, ref.origin, ref.image.shape)
        if cl is None:
            det.flag(f"region of interest outside the {cam} image")
            continue
        sy, sx, org = cl
        det.roi[cam] = (org[0], org[1], sx.stop - sx.start, sy.stop - sy.start)
        r = _stack(refs, sy, sx)
        if len(refs) > 1:
            det.quality.setdefault("stacked", {})[cam] = len(refs)
        med_r = float(np.median(r[::4, ::4]))
        det.centroids[cam], det.snr[cam] = {}, {}
        maps = {}
        shifter = None
        for led in range(n_leds):
            fl = [f for f in cf if f.leds_on == (led,)]
            if not fl:
                continue
            f = fl[0]
            if any(g.origin != ref.origin or g.image.shape != ref.image.shape for g in fl):
                det.flag(f"{cam} frames of different windows")
                continue
            a = _stack(fl, sy, sx)
            # image quality and similarity across the sequence
            gain = float(np.median(a[::4, ::4])) / max(med_r, 1e-6)
            det.quality.setdefault("gain", {}).setdefault(cam, {})[led] = gain
            if abs(gain - 1.0) > gain_tol:
                det.flag(f"illumination change in the sequence ({(gain - 1) * 100:+.0f}% in {cam} LED {led} image)")
                a = a / np.float32(gain)
            if shifter is None:
                shifter = ShiftEstimator(r)
            dx, dy = shifter(a)
            shift = math.hypot(dx, dy)
            det.quality.setdefault("shift_px", {}).setdefault(cam, {})[led] = shift
            if shift > shift_tol_px:
                det.flag(f"images not aligned: Imaging Head vibration? ({shift:.2f} px shift in {cam} LED {led} image)")
            d = a - r
            s = cv2.GaussianBlur(d, (0, 0), spot_sigma_px)
            ss = _robust_sigma(s)
            sig = ss * 2.0 * math.sqrt(math.pi) * spot_sigma_px  # white noise: sigma_s = sigma_d / (2 sqrt(pi) sigma_f)
            det.quality.setdefault("diff_sigma_dn", {}).setdefault(cam, {})[led] = sig
            if sig > 2.0 * math.sqrt(2.0) * noise_dn:
                det.flag(f"images dissimilar: difference noise {sig:.1f} DN in {cam} LED {led} image")
            maps[led] = (s, ss, f)
        exp = (expected or {}).get(cam)
        if exp:
            _constellation(det, cam, maps, exp, org, gate_px, min_snr, saturation_dn, sy, sx)
            continue
        for led, (s, ss, f) in maps.items():
            _, peak, _, (px, py) = cv2.minMaxLoc(s)
            snr = peak / ss
            det.snr[cam][led] = float(snr)
            if snr < min_snr:
                continue
            # a second, comparable peak away from the first: a reflection or noise
            tmp = s.copy()
            cv2.circle(tmp, (px, py), 4, float(tmp.min()), -1)
            second = float(tmp.max()) / ss
            if second > max(min_snr, 0.7 * snr):
                det.flag(f"ambiguous spot for LED {led} in {cam} (second peak SNR {second:.1f})")
                continue
            _accept(det, cam, led, s, f, py, px, org, saturation_dn, sy, sx)
    need = n_leds if n_required is None else n_required
    for cam in ("left", "right"):
        missing = [i for i in range(n_leds) if i not in det.centroids.get(cam, {})]
        if missing and len(det.centroids.get(cam, {})) < need:
            det.flag(f"marker(s) {', '.join(map(str, missing))} not found in {cam} "
                     f"(dead LED, occlusion or beyond the marker range)")
    return det


def motion_fragments(img_a: np.ndarray, img_b: np.ndarray, noise_dn: float = 8.0, min_area_px: int = 30,
                     margin_px: int = 30) -> tuple[int, int, int, int] | None:
    """Motion fragment analysis: where the rover moved between two images of the same view.

    Difference image, threshold at 5 sigma, morphological opening (noise) and closing (fragments),
    blob analysis (largest connected component). Returns (x0, y0, w, h) or None."""
    d = cv2.absdiff(img_a.astype(np.float32), img_b.astype(np.float32))
    d = cv2.GaussianBlur(d, (0, 0), 1.0)
    mask: np.ndarray = (d > 5.0 * noise_dn * 0.8).astype(np.uint8)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((9, 9), np.uint8))
    n, _, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n <= 1:
        return None
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    x, y, w, h, area = stats[k]
    if area < min_area_px:
        return None
    H, W = mask.shape
    x0, y0 = max(0, x - margin_px), max(0, y - margin_px)
    return (int(x0), int(y0), int(min(W, x + w + margin_px) - x0), int(min(H, y + h + margin_px) - y0))


def _accept(det, cam, led, s, f, y, x, org, saturation_dn, sy, sx) -> None:
    raw = f.image[sy, sx]
    win = raw[max(0, y - 8):y + 9, max(0, x - 3):x + 4]
    if win.size and int(win.max()) >= saturation_dn - 1:
        det.flag(f"overexposure: saturated/blooming pixels at LED {led} in {cam}")
    u, v = _subpixel(s, y, x)
    det.centroids[cam][led] = (u + org[0], v + org[1])


def _constellation(det, cam, maps, exp, org, gate_px, min_snr, saturation_dn, sy, sx, local_px=4, local_snr=3.5):
    """Model-based search: shift the predicted marker constellation (or the best of several
    predicted constellations, e.g. for a few headings) over the difference images to maximise
    the summed matched-filter response, then refine each marker locally."""
    g = int(math.ceil(gate_px))
    pads = {led: cv2.copyMakeBorder(s / ss, g, g, g, g, cv2.BORDER_CONSTANT, value=0.0)
            for led, (s, ss, f) in maps.items()}
    best = None
    for cand in (exp if isinstance(exp, list) else [exp]):
        acc, used = None, 0
        for led, (s, _ss, _f) in maps.items():
            if led not in cand:
                continue
            cx, cy = int(round(cand[led][0] - org[0])), int(round(cand[led][1] - org[1]))
            if not (0 <= cx < s.shape[1] and 0 <= cy < s.shape[0]):
                continue
            patch = pads[led][cy:cy + 2 * g + 1, cx:cx + 2 * g + 1]
            acc = patch.copy() if acc is None else acc + patch
            used += 1
        if acc is None:
            continue
        _, peak, _, (du, dv) = cv2.minMaxLoc(acc)
        joint = peak / math.sqrt(used)
        if best is None or joint > best[0]:
            best = (joint, du, dv, cand)
    if best is None:
        det.flag(f"predicted markers outside the {cam} image")
        return
    joint, du, dv, exp = best
    det.quality.setdefault("constellation_snr", {})[cam] = float(joint)
    if joint < min_snr - 1.0:
        det.flag(f"marker constellation not found in {cam} (joint SNR {joint:.1f})")
        return
    du -= g
    dv -= g
    det.quality.setdefault("constellation_shift_px", {})[cam] = (int(du), int(dv))
    for led, (s, ss, f) in maps.items():
        if led not in exp:
            continue
        cx, cy = int(round(exp[led][0] - org[0])) + du, int(round(exp[led][1] - org[1])) + dv
        xa, xb = max(0, cx - local_px), min(s.shape[1], cx + local_px + 1)
        ya, yb = max(0, cy - local_px), min(s.shape[0], cy + local_px + 1)
        if xb <= xa or yb <= ya:
            continue
        _, pk, _, (px, py) = cv2.minMaxLoc(s[ya:yb, xa:xb])
        snr = pk / ss
        det.snr[cam][led] = float(snr)
        if snr < local_snr:
            continue
        _accept(det, cam, led, s, f, py + ya, px + xa, org, saturation_dn, sy, sx)


def coarse_roi(frames: list[Any], ref: Any, half_px: int = 128) -> tuple[int, int, int, int]:
    """Where the markers are when nothing predicts them: each LED difference image binned 4x4
    (its spot then falls in one bin) gives a candidate; the median of the candidates is the rover."""
    r = ref.image.astype(np.float32)
    pts = []
    for f in frames:
        if f.leds_on and f.image.shape == r.shape:
            d = f.image.astype(np.float32) - r
            small = cv2.resize(d, (r.shape[1] // 4, r.shape[0] // 4), interpolation=cv2.INTER_AREA)
            small = cv2.GaussianBlur(small, (0, 0), 0.7)
            _, _, _, (x, y) = cv2.minMaxLoc(small)
            pts.append((4 * x + 2, 4 * y + 2))
    cx, cy = np.median(np.array(pts), axis=0) if pts else (r.shape[1] / 2, r.shape[0] / 2)
    return (int(cx) - half_px + ref.origin[0], int(cy) - half_px + ref.origin[1], 2 * half_px, 2 * half_px)
