"""Harris corners and normalised cross-correlation matching with a guided search (seed 3.3.1).

Corners are Harris corners (OpenCV ``goodFeaturesToTrack`` with the Harris measure) refined to
sub-pixel precision. A corner of image A is matched in image B by the peak of the normalised
cross-correlation of a small window, searched in a box around a predicted position. To keep the
windows comparable when the views differ by a rotation or a slanted ground plane, B is first
resampled into A's geometry through a homography ``H_ab`` (A pixels -> B pixels; e.g. the one the
nominal head induces through the ground plane); the match is mapped back through ``H_ab``, so
positions are always in B's own pixels. A match is kept when the correlation is high, the peak is
unambiguous and the match is mutual (searching back from B finds the same corner of A).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


def as_float(img: np.ndarray) -> np.ndarray:
    """float32 copy of an image (any integer or float type)."""
    return np.asarray(img, dtype=np.float32)


def harris_corners(img: np.ndarray, max_corners: int = 600, quality: float = 0.005, min_distance: float = 7.0,
                   block_size: int = 7, margin: int = 16, mask: np.ndarray | None = None) -> np.ndarray:
    """Sub-pixel Harris corners (n, 2) float64, at least ``margin`` pixels from the border."""
    f = as_float(img)
    lo, hi = np.percentile(f, (0.5, 99.5))
    g = np.clip((f - lo) / max(hi - lo, 1e-6), 0.0, 1.0).astype(np.float32)
    m = np.zeros(g.shape, np.uint8)
    m[margin:-margin, margin:-margin] = 255
    if mask is not None:
        m &= np.where(mask, 255, 0).astype(np.uint8)
    pts = cv2.goodFeaturesToTrack(g, max_corners, quality, min_distance, mask=m, blockSize=block_size,
                                  useHarrisDetector=True, k=0.04)
    if pts is None:
        return np.zeros((0, 2))
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)
    pts = cv2.cornerSubPix(g, pts.astype(np.float32), (4, 4), (-1, -1), crit)
    return pts.reshape(-1, 2).astype(np.float64)


def apply_h(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    p = np.asarray(pts, float).reshape(-1, 2)
    q = np.hstack([p, np.ones((len(p), 1))]) @ np.asarray(H, float).T
    return q[:, :2] / q[:, 2:3]


def _peak(res: np.ndarray) -> tuple[float, float, float, float]:
    """Peak of a correlation map with a parabolic sub-pixel fit; also the best value at least
    3 pixels away (for the ambiguity test)."""
    _, best, _, (px, py) = cv2.minMaxLoc(res)
    h, w = res.shape
    dx = dy = 0.0
    if 0 < px < w - 1:
        a, b, c = res[py, px - 1], res[py, px], res[py, px + 1]
        den = a - 2 * b + c
        dx = 0.5 * (a - c) / den if den < 0 else 0.0
    if 0 < py < h - 1:
        a, b, c = res[py - 1, px], res[py, px], res[py + 1, px]
        den = a - 2 * b + c
        dy = 0.5 * (a - c) / den if den < 0 else 0.0
    masked = res.copy()
    masked[max(0, py - 3):py + 4, max(0, px - 3):px + 4] = -1.0
    second = float(masked.max()) if masked.size else -1.0
    return px + float(np.clip(dx, -0.5, 0.5)), py + float(np.clip(dy, -0.5, 0.5)), float(best), second


@dataclass
class Matches:
    """Matches of A's corners: ``index`` into the corners given, ``uv_b`` in B's pixels, NCC score."""

    index: np.ndarray
    uv_b: np.ndarray
    score: np.ndarray

    def __len__(self) -> int:
        return len(self.index)


def match_ncc(img_a: np.ndarray, img_b: np.ndarray, pts_a: np.ndarray, H_ab: np.ndarray | None = None,
              pred_b: np.ndarray | None = None, radius: tuple[int, int] = (24, 24), window: int = 11,
              min_ncc: float = 0.8, max_ambiguity: float = 0.97, mutual: bool = True,
              mutual_tol_px: float = 1.0) -> Matches:
    """Match corners ``pts_a`` of A in B by NCC (see module doc).

    ``H_ab``: homography A -> B pixels used to resample B (identity if None); ``pred_b``: predicted
    positions in B (n, 2), default ``H_ab(pts_a)``; ``radius``: search half-size (x, y) in pixels.
    """
    A = as_float(img_a)
    H = np.eye(3) if H_ab is None else np.asarray(H_ab, float)
    h, w = A.shape
    Bw = cv2.warpPerspective(as_float(img_b), H, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                             borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    valid = cv2.warpPerspective(np.ones(img_b.shape, np.uint8), H, (w, h),
                                flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP) > 0
    pts_a = np.asarray(pts_a, float).reshape(-1, 2)
    Hinv = np.linalg.inv(H)
    centre = pts_a if pred_b is None else apply_h(Hinv, pred_b)
    rx, ry = int(radius[0]), int(radius[1])
    win = (window, window)
    idx, out, score = [], [], []
    for i, (pa, c) in enumerate(zip(pts_a, centre)):
        c = np.round(c).astype(int)
        x0, y0 = c[0] - rx - window // 2, c[1] - ry - window // 2
        x1, y1 = c[0] + rx + window // 2 + 1, c[1] + ry + window // 2 + 1
        if x0 < 0 or y0 < 0 or x1 > w or y1 > h or not valid[c[1], c[0]]:
            continue
        region = Bw[y0:y1, x0:x1]
        if not valid[y0, x0] or not valid[y1 - 1, x1 - 1] or not valid[y0, x1 - 1] or not valid[y1 - 1, x0]:
            continue
        tpl = cv2.getRectSubPix(A, win, (float(pa[0]), float(pa[1])))
        res = cv2.matchTemplate(region, tpl, cv2.TM_CCOEFF_NORMED)
        px, py, best, second = _peak(res)
        if best < min_ncc or second > max_ambiguity * best:
            continue
        qw = np.array([x0 + window // 2 + px, y0 + window // 2 + py])  # match in warped-B pixels
        if mutual:  # search back in A, around the corner, with B's window at the match
            tpl_b = cv2.getRectSubPix(Bw, win, (float(qw[0]), float(qw[1])))
            ca = np.round(pa).astype(int)
            ax0, ay0 = ca[0] - rx - window // 2, ca[1] - ry - window // 2
            ax1, ay1 = ca[0] + rx + window // 2 + 1, ca[1] + ry + window // 2 + 1
            ax0c, ay0c, ax1c, ay1c = max(ax0, 0), max(ay0, 0), min(ax1, w), min(ay1, h)
            res_b = cv2.matchTemplate(A[ay0c:ay1c, ax0c:ax1c], tpl_b, cv2.TM_CCOEFF_NORMED)
            bx, by, _, _ = _peak(res_b)
            back = np.array([ax0c + window // 2 + bx, ay0c + window // 2 + by])
            if np.hypot(*(back - pa)) > mutual_tol_px:
                continue
        idx.append(i)
        out.append(qw)
        score.append(best)
    if not idx:
        return Matches(np.zeros(0, int), np.zeros((0, 2)), np.zeros(0))
    return Matches(np.asarray(idx), apply_h(H, np.asarray(out)), np.asarray(score))


def plane_homography(K_a: np.ndarray, R_wa: np.ndarray, C_a: np.ndarray, K_b: np.ndarray, R_wb: np.ndarray,
                     C_b: np.ndarray, normal_w: np.ndarray, d_w: float) -> np.ndarray:
    """Homography (A pixels -> B pixels) induced by the world plane ``n . X = d`` between two
    pinhole cameras given by their camera-to-world rotations and centres (no distortion)."""
    n = np.asarray(normal_w, float)
    # X = C_a + s R_wa K_a^-1 x ; plane: n.(C_a + s r) = d -> s = (d - n.C_a) / (n.r)
    # x_b ~ K_b R_wb^T (X - C_b) = K_b R_wb^T [ (C_a - C_b) (n^T R_wa K_a^-1 x) / (d - n.C_a) + R_wa K_a^-1 x ]
    Ka_inv = np.linalg.inv(K_a)
    dist = float(d_w) - float(n @ C_a)
    M = R_wb.T @ (R_wa + np.outer(np.asarray(C_a, float) - np.asarray(C_b, float), n @ R_wa) / dist)
    H = K_b @ M @ Ka_inv
    return H / H[2, 2]
