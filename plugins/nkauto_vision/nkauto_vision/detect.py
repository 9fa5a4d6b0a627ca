"""Active-marker detection (seed §6.5.1) and motion fragment analysis, with OpenCV.

:func:`detect_markers` takes one flashing sequence (per camera a reference image and one image
per LED), a region of interest (from the predicted pose) and returns sub-pixel centroids per
camera and LED, plus quality flags: illumination change, image shift (vibration), saturation
(overexposure/blooming). A marker that is not found (dead LED, occlusion) is not a flag: the
detection keeps the markers it found (a partial constellation), records the missing ones
(``Detection.missing``, ``Detection.notes``) and the pose estimator decides whether what is
left is enough.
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

_LOCAL_PX = 4   # the model-based search refines each marker within this many pixels


@dataclass
class Detection:
    centroids: dict[str, Constellation] = field(default_factory=dict)
    snr: dict[str, dict[int, float]] = field(default_factory=dict)
    flags: list[str] = field(default_factory=list)   # image-quality problems: the fix is not ok
    quality: dict[str, Any] = field(default_factory=dict)
    roi: dict[str, tuple[int, int, int, int]] = field(default_factory=dict)
    missing: dict[str, list[int]] = field(default_factory=dict)  # markers not found, per camera
    notes: list[str] = field(default_factory=list)   # what is missing, in words (not a flag)

    def flag(self, text: str) -> None:
        if text not in self.flags:
            self.flags.append(text)


def _median(a: np.ndarray) -> Any:
    """``np.median`` (the same value and dtype) by one partial sort, without its NaN pass."""
    x = np.ravel(a)
    n = x.size
    if n == 0:
        return x.dtype.type(np.nan)
    h = n // 2
    p = np.partition(x, h)
    if n % 2:
        return p[h]
    return (p[:h].max() + p[h]) / x.dtype.type(2)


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

    def __init__(self, r: np.ndarray | None, sigma: float = 1.5, crop: int = 128, *,
                 shape: tuple[int, int] | None = None, r_crop: np.ndarray | None = None):
        """``r``: the reference image; or its ``shape`` and only the central crop ``r_crop``
        (what :meth:`central` gives for that shape)."""
        self.ys, self.xs = self.central(r.shape if r is not None else shape, crop)
        self.sigma = sigma
        rc = r[self.ys, self.xs] if r is not None else r_crop
        assert rc is not None, "ShiftEstimator needs r, or shape and r_crop"
        self.rs = cv2.GaussianBlur(rc, (0, 0), sigma)
        b = self.b = 3
        # gradients (Sobel / 8) inside a b-pixel frame, zero on it: the frame drops out of the sums
        gx = np.zeros_like(self.rs)
        gy = np.zeros_like(self.rs)
        gx[b:-b, b:-b] = (cv2.Sobel(self.rs, cv2.CV_32F, 1, 0, ksize=3) / 8.0)[b:-b, b:-b]
        gy[b:-b, b:-b] = (cv2.Sobel(self.rs, cv2.CV_32F, 0, 1, ksize=3) / 8.0)[b:-b, b:-b]
        # flat vectors, one per product (kept apart: stacked they are large temporaries)
        self.gx, self.gy = gx.ravel(), gy.ravel()
        self.gxx, self.gxy, self.gyy = self.gx * self.gx, self.gx * self.gy, self.gy * self.gy

    @staticmethod
    def central(shape: Any, crop: int = 128) -> tuple[slice, slice]:
        """The central crop (at most ``crop`` square) of an image of ``shape``."""
        h, w = shape
        return (slice(max(0, h // 2 - crop // 2), min(h, h // 2 + crop // 2)),
                slice(max(0, w // 2 - crop // 2), min(w, w // 2 + crop // 2)))

    def crop(self, sy: slice, sx: slice) -> tuple[slice, slice]:
        """The frame slices of the central crop, for an image whose ROI is ``sy, sx``."""
        return (slice(sy.start + self.ys.start, sy.start + self.ys.stop),
                slice(sx.start + self.xs.start, sx.start + self.xs.stop))

    def __call__(self, a: np.ndarray) -> tuple[float, float]:
        return self.shift(a[self.ys, self.xs])

    def shift(self, a_crop: np.ndarray) -> tuple[float, float]:
        """The shift from the central crop alone (what :meth:`crop` cuts out). One image at a
        time: batching the LED images costs more here than it saves (large temporaries)."""
        b = self.b
        d: np.ndarray = cv2.GaussianBlur(a_crop, (0, 0), self.sigma)
        d -= self.rs
        ad = np.abs(d)
        w = (ad < np.float32(4.0 * 1.4826 * (float(_median(ad[b:-b:3, b:-b:3])) + 1e-3))).astype(np.float32).ravel()
        sxx, sxy, syy = float(self.gxx @ w), float(self.gxy @ w), float(self.gyy @ w)
        w *= d.ravel()
        bx, by = float(self.gx @ w), float(self.gy @ w)
        # closed-form 2 x 2: the condition number (2-norm) and the solution
        half_tr, det = 0.5 * (sxx + syy), sxx * syy - sxy * sxy
        disc = math.sqrt(max(0.0, half_tr * half_tr - det))
        lo, hi = half_tr - disc, half_tr + disc
        if lo <= 0.0 or hi / lo > 1e6:
            return 0.0, 0.0
        sx, sy = (syy * bx - sxy * by) / det, (sxx * by - sxy * bx) / det
        return -float(sx), -float(sy)


def image_shift(r: np.ndarray, a: np.ndarray, sigma: float = 1.5) -> tuple[float, float]:
    return ShiftEstimator(r, sigma)(a)


def _stack(frames: list[Any], sy: slice, sx: slice, step: int = 1) -> np.ndarray:
    """The mean of the frames' crops (float32): one frame, or several of a standing rover;
    ``step`` subsamples the crop (the same numbers as subsampling the mean)."""
    if len(frames) == 1:
        return frames[0].image[sy, sx][::step, ::step].astype(np.float32)
    acc = np.zeros(frames[0].image[sy, sx][::step, ::step].shape, np.float32)
    for f in frames:
        acc += f.image[sy, sx][::step, ::step]
    return acc / np.float32(len(frames))


def _blur_radius(sigma: float) -> int:
    """Half the kernel OpenCV's GaussianBlur takes for a float image."""
    return (int(round(sigma * 8 + 1)) | 1) // 2


def _centres(cands: list[Constellation], n_leds: int, org: tuple[int, int], shape: tuple[int, int]
             ) -> tuple[np.ndarray, np.ndarray]:
    """The candidates' predicted centres in ROI pixels, rounded half to even as ``round`` does,
    (candidates, LEDs, 2) ints, and which of them lie inside the ROI of ``shape``."""
    nan = (math.nan, math.nan)
    uv = np.rint(np.array([[c.get(led, nan) for led in range(n_leds)] for c in cands], float).reshape(-1, n_leds, 2)
                 - np.array(org, float))
    h, w = shape
    inside = (uv[..., 0] >= 0) & (uv[..., 0] < w) & (uv[..., 1] >= 0) & (uv[..., 1] < h)  # NaN: False
    return np.where(inside[..., None], uv, 0.0).astype(int), inside


def _search_boxes(ctr: np.ndarray, inside: np.ndarray, shape: tuple[int, int], margin: int
                  ) -> dict[int, tuple[int, int, int, int]]:
    """Per LED, the part of the ROI that the model-based search reads: its predicted centres
    (those inside the ROI) plus ``margin``, clipped to the ROI; (y0, y1, x0, x1) ROI pixels."""
    h, w = shape
    big = np.iinfo(int).max
    lo = np.where(inside[..., None], ctr, big).min(axis=0)
    hi = np.where(inside[..., None], ctr, -big).max(axis=0)
    return {led: (max(0, int(lo[led, 1]) - margin), min(h, int(hi[led, 1]) + margin + 1),
                  max(0, int(lo[led, 0]) - margin), min(w, int(hi[led, 0]) + margin + 1))
            for led in np.nonzero(inside.any(axis=0))[0].tolist()}


def _medians(M: np.ndarray) -> np.ndarray:
    """Row medians of (n, N): each exactly ``np.median`` of the row (value and dtype)."""
    n = M.shape[1]
    h = n // 2
    p = np.partition(M, h, axis=1)
    if n % 2:
        return p[:, h]
    return (p[:, :h].max(axis=1) + p[:, h]) / M.dtype.type(2)


def _robust_sigma(a: np.ndarray) -> float:
    return float(_robust_sigmas(a[None])[0])


def _robust_sigmas(S: np.ndarray) -> list[float]:
    """Robust noise (1.4826 MAD) of each image of a stack (n, h, w) on a subsampled grid."""
    step = max(1, int(math.sqrt(S[0].size / 4000)))
    sub = S[:, ::step, ::step].reshape(len(S), -1)
    med = _medians(sub)
    return [float(x) + 1e-6 for x in 1.4826 * _medians(np.abs(sub - med[:, None]))]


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

    Markers not found are kept out of ``centroids`` and listed in ``missing`` and ``notes``;
    with ``n_required``, a camera with fewer markers is also flagged (the old all-or-nothing).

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
        shape = (sy.stop - sy.start, sx.stop - sx.start)
        if len(refs) > 1:
            det.quality.setdefault("stacked", {})[cam] = len(refs)
        med_r = float(_median(_stack(refs, sy, sx, 4)))
        det.centroids[cam], det.snr[cam] = {}, {}
        lit: list[tuple[int, list[Any]]] = []
        for led in range(n_leds):
            fl = [f for f in cf if f.leds_on == (led,)]
            if not fl:
                continue
            if any(g.origin != ref.origin or g.image.shape != ref.image.shape for g in fl):
                det.flag(f"{cam} frames of different windows")
                continue
            lit.append((led, fl))
        if not lit:
            continue
        exp = (expected or {}).get(cam)
        cands = (exp if isinstance(exp, list) else [exp]) if exp else []
        g = int(math.ceil(gate_px))
        # with a prediction only the search boxes are differenced and filtered (the gate, the
        # local search, the sub-pixel step and the filter's reach around the predicted markers)
        boxes: dict[int, tuple[int, int, int, int]] = {}
        if cands:
            ctr, inside = _centres(cands, n_leds, (org[0], org[1]), shape)
            boxes = _search_boxes(ctr, inside, shape, g + _LOCAL_PX + 1 + 2 * _blur_radius(spot_sigma_px))
        # image quality and similarity across the sequence
        gains = [float(x) / max(med_r, 1e-6)
                 for x in _medians(np.stack([_stack(fl, sy, sx, 4) for _, fl in lit]).reshape(len(lit), -1))]
        ys, xs = ShiftEstimator.central(shape)
        sy_c, sx_c = slice(sy.start + ys.start, sy.start + ys.stop), slice(sx.start + xs.start, sx.start + xs.stop)
        shifter = ShiftEstimator(None, shape=shape, r_crop=_stack(refs, sy_c, sx_c))
        r_full = None if all(led in boxes for led, _ in lit) else _stack(refs, sy, sx)
        maps = {}
        for k, (led, fl) in enumerate(lit):
            gain = gains[k]
            det.quality.setdefault("gain", {}).setdefault(cam, {})[led] = gain
            y0, y1, x0, x1 = boxes.get(led, (0, shape[0], 0, shape[1]))
            by, bx = slice(sy.start + y0, sy.start + y1), slice(sx.start + x0, sx.start + x1)
            a = _stack(fl, by, bx)
            a_c = _stack(fl, sy_c, sx_c)
            if abs(gain - 1.0) > gain_tol:
                det.flag(f"illumination change in the sequence ({(gain - 1) * 100:+.0f}% in {cam} LED {led} image)")
                a_c /= np.float32(gain)
                a /= np.float32(gain)
            dx, dy = shifter.shift(a_c)
            shift = math.hypot(dx, dy)
            det.quality.setdefault("shift_px", {}).setdefault(cam, {})[led] = shift
            if shift > shift_tol_px:
                det.flag(f"images not aligned: Imaging Head vibration? ({shift:.2f} px shift in {cam} LED {led} image)")
            a -= _stack(refs, by, bx) if r_full is None else r_full[y0:y1, x0:x1]
            s = cv2.GaussianBlur(a, (0, 0), spot_sigma_px)
            ss = _robust_sigma(s)
            sig = ss * 2.0 * math.sqrt(math.pi) * spot_sigma_px  # white noise: sigma_s = sigma_d / (2 sqrt(pi) sigma_f)
            det.quality.setdefault("diff_sigma_dn", {}).setdefault(cam, {})[led] = sig
            if sig > 2.0 * math.sqrt(2.0) * noise_dn:
                det.flag(f"images dissimilar: difference noise {sig:.1f} DN in {cam} LED {led} image")
            maps[led] = (s, ss, fl[0], (x0, y0))
        if cands:
            _constellation(det, cam, maps, cands, ctr, inside, org, g, min_snr, saturation_dn, sy, sx)
            continue
        for led, (s, ss, f, off) in maps.items():
            _, peak, _, (px, py) = cv2.minMaxLoc(s)
            snr = peak / ss
            det.snr[cam][led] = float(snr)
            if snr < min_snr:
                continue
            # a second, comparable peak away from the first: a reflection or noise
            tmp = s.copy()   # (the spot itself blanked: 3 sigma of the filtered spot round the peak)
            spot = math.hypot(spot_sigma_px, spot_sigma_px)
            cv2.circle(tmp, (px, py), max(4, int(math.ceil(3.0 * spot))), float(tmp.min()), -1)
            second = float(tmp.max()) / ss
            if second > max(min_snr, 0.7 * snr):
                det.flag(f"ambiguous spot for LED {led} in {cam} (second peak SNR {second:.1f})")
                continue
            _accept(det, cam, led, s, f, py, px, org, saturation_dn, sy, sx, off)
    for cam in ("left", "right"):
        found = det.centroids.get(cam, {})
        missing = [i for i in range(n_leds) if i not in found]
        if not missing:
            continue
        det.missing[cam] = missing
        text = (f"marker(s) {', '.join(map(str, missing))} not found in {cam} "
                f"(dead LED, occlusion or beyond the marker range)")
        if n_required is not None and len(found) < n_required:
            det.flag(text)
        else:  # a partial constellation: the pose estimator judges what is left
            det.notes.append(text)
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


def _accept(det, cam, led, s, f, y, x, org, saturation_dn, sy, sx, off=(0, 0)) -> None:
    """Peak (y, x) of ``s``, whose pixel (0, 0) is ``off`` in the ROI ``sy, sx`` (origin ``org``)."""
    raw = f.image[sy, sx]
    yr, xr = y + off[1], x + off[0]
    win = raw[max(0, yr - 8):yr + 9, max(0, xr - 3):xr + 4]
    if win.size and int(win.max()) >= saturation_dn - 1:
        det.flag(f"overexposure: saturated/blooming pixels at LED {led} in {cam}")
    u, v = _subpixel(s, y, x)
    det.centroids[cam][led] = (u + off[0] + org[0], v + off[1] + org[1])


def _constellation(det, cam, maps, cands, ctr, inside, org, g, min_snr, saturation_dn, sy, sx,
                   local_px=_LOCAL_PX, local_snr=3.5):
    """Model-based search: shift the predicted marker constellation (or the best of several
    predicted constellations, e.g. for a few headings) over the difference images to maximise
    the summed matched-filter response, then refine each marker locally. ``maps[led]`` is the
    filtered difference of that LED's search box at ``off`` in the ROI; ``ctr``, ``inside``
    the candidates' centres (:func:`_centres`)."""
    k = 2 * g + 1
    nc = len(cands)
    big = np.iinfo(int).max
    lo = np.where(inside[..., None], ctr, big).min(axis=0).tolist()
    hi = np.where(inside[..., None], ctr, -big).max(axis=0).tolist()
    bounds = list(zip(lo, hi))
    # each candidate's windows (+-g about its centres) summed over the LEDs, of s/ss with zeros
    # outside the ROI (what a g-pixel zero border around the whole ROI gave). Each LED's SNR is
    # capped (plus a hundredth of it, to find the peak on the plateau): the score counts the
    # markers a candidate lines up, so that one bright marker alone, lined up by a wrong heading
    # and a wide gate, does not beat the whole constellation
    cap = np.float32(max(2.0 * min_snr, 10.0))
    acc = np.zeros((nc, k, k), np.float32)
    used = np.zeros(nc, int)
    for led, (s, ss, _f, (ox, oy)) in maps.items():
        ok = inside[:, led]
        if not ok.any():
            continue
        used += ok
        (lx, ly), (hx, hy) = bounds[led]                        # of the valid centres, in the ROI
        x0, y0, x1, y1 = lx - ox - g, ly - oy - g, hx - ox + g + 1, hy - oy + g + 1   # in the box
        xa, ya, xb, yb = max(0, x0), max(0, y0), min(s.shape[1], x1), min(s.shape[0], y1)
        buf = np.zeros((y1 - y0, x1 - x0), np.float32)
        snr_map = s[ya:yb, xa:xb] / ss
        buf[ya - y0:yb - y0, xa - x0:xb - x0] = np.minimum(snr_map, cap) + np.float32(0.01) * snr_map
        # all (k, k) windows of buf as a view (4-byte float32 strides); the candidates' ones
        # gathered (indices in range: buf spans every valid centre +- g)
        w4 = 4 * buf.shape[1]
        views = np.ndarray((buf.shape[0] - k + 1, buf.shape[1] - k + 1, k, k), np.float32, buf,
                           strides=(w4, 4, w4, 4))
        win = views[np.where(ok, ctr[:, led, 1] - oy - g - y0, 0), np.where(ok, ctr[:, led, 0] - ox - g - x0, 0)]
        win[~ok] = 0.0
        acc += win
    flat = acc.reshape(nc, -1)
    at = flat.argmax(axis=1)                                 # the first maximum, as minMaxLoc
    joints = np.where(used > 0, flat[np.arange(nc), at].astype(float) / np.sqrt(np.maximum(used, 1)), -np.inf)
    best = None
    if (used > 0).any():
        ic = int(np.argmax(joints))
        best = (float(joints[ic]), int(at[ic] % k), int(at[ic] // k), cands[ic])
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
    for led, (s, ss, f, (ox, oy)) in maps.items():
        if led not in exp:
            continue
        cx, cy = int(round(exp[led][0] - org[0])) + du - ox, int(round(exp[led][1] - org[1])) + dv - oy
        xa, xb = max(0, cx - local_px), min(s.shape[1], cx + local_px + 1)
        ya, yb = max(0, cy - local_px), min(s.shape[0], cy + local_px + 1)
        if xb <= xa or yb <= ya:
            continue
        _, pk, _, (px, py) = cv2.minMaxLoc(s[ya:yb, xa:xb])
        snr = pk / ss
        det.snr[cam][led] = float(snr)
        if snr < local_snr:
            continue
        _accept(det, cam, led, s, f, py + ya, px + xa, org, saturation_dn, sy, sx, (ox, oy))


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
