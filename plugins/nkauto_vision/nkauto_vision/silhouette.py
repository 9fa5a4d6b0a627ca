"""The rover's appearance model for passive features: a box of uniformly shaded faces (dark
tracks on the sides, bright cab top) over a locally constant terrain, seen by both cameras.

Pure numpy/OpenCV, no plugin wiring (that is :mod:`.passive`):

- :class:`Attitude`: the inclinometer's roll and pitch fix the rover's tilt; what is left is
  ``theta = (yaw, ex, ey, px, py, pz)``: the heading about the measured vertical, two small
  tilt corrections (held by the inclinometer prior) and the OCS origin in the SCS (metres).
- :class:`Level`: a region of interest of a reference image, block-averaged by ``2**k``.
- :func:`face_lines` / :func:`design`: the visible faces projected as convex quads, each pixel's
  anti-aliased coverage (a linear ramp across every edge, products at the corners) and the
  painter's composite ``I = b prod(1 - c_g) + sum_f a_f c_f prod_{g after f}(1 - c_g)``, whose
  columns are linear in the unknown intensities (``b`` terrain, ``a_f`` per face), with the
  analytic derivative of every column with respect to ``theta``.
- :func:`fit`: photometric Levenberg-Marquardt over both cameras (variable projection: the
  intensities are solved in closed form at every step), per-pixel weights from the read noise
  and the terrain texture, Huber loss, inclinometer prior; it returns the covariance.
- :func:`region_score_maps`: the same model as templates shifted over the image (region
  contrast R^2 for every translation, one correlation per face), for the coarse search.
"""
from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from nkauto.api import camera as cm
from nkauto.api import jit
from nkauto_vision import silhouette_kernels as kern

# corners k = 4 ix + 2 iy + iz of localiser.box_corners_ocs; faces in painting order (the
# renderer draws the end faces, then the long sides, then the cab top over them)
FACES: tuple[tuple[str, tuple[int, int, int, int], tuple[float, float, float]], ...] = (
    ("+x", (4, 6, 7, 5), (1.0, 0.0, 0.0)), ("-x", (0, 1, 3, 2), (-1.0, 0.0, 0.0)),
    ("+y", (2, 3, 7, 6), (0.0, 1.0, 0.0)), ("-y", (0, 4, 5, 1), (0.0, -1.0, 0.0)),
    ("top", (1, 5, 7, 3), (0.0, 0.0, 1.0)))
TOP = 4
# absolute steps of the numerical derivative of the projected corners (rad, rad, rad, m, m, m)
STEPS = np.array([1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4])


def box_points(length=0.25, width=0.16, height=0.085, ocs_h=0.09) -> np.ndarray:
    """The box's 8 corners in the OCS (as ``localiser.box_corners_ocs``) and its centre (9th)."""
    L, W = length / 2, width / 2
    c = np.array([[x, y, z - ocs_h] for x in (-L, L) for y in (-W, W) for z in (0.0, height)])
    return np.vstack([c, c.mean(axis=0)])


class Attitude:
    """Rover attitude in the SCS from the measured vertical: ``R = A Rz(yaw) Ry(ey) Rx(ex) T``,
    ``A`` a frame whose z is world up (x: the head's boresight projected on the ground), ``T``
    the inclinometer's roll and pitch (``Ry(pitch) Rx(roll)``)."""

    def __init__(self, up_scs, roll: float, pitch: float):
        up = np.asarray(up_scs, float)
        up = up / np.linalg.norm(up)
        fwd = np.array([0.0, 0.0, 1.0]) - up[2] * up
        if np.linalg.norm(fwd) < 1e-6:  # looking straight down
            fwd = np.array([1.0, 0.0, 0.0]) - up[0] * up
        fwd /= np.linalg.norm(fwd)
        self.A = np.column_stack([fwd, np.cross(up, fwd), up])
        self.T = cm.rot_y(pitch) @ cm.rot_x(roll)
        self.up = up

    def R(self, th) -> np.ndarray:
        return self.A @ cm.rot_z(th[0]) @ cm.rot_y(th[2]) @ cm.rot_x(th[1]) @ self.T

    def R_batch(self, TH: np.ndarray) -> np.ndarray:
        """(m, >=3) -> (m, 3, 3)."""
        TH = np.atleast_2d(TH)
        m = len(TH)
        c, s = np.cos(TH[:, :3].T), np.sin(TH[:, :3].T)
        z, o = np.zeros(m), np.ones(m)
        Rz = np.stack([c[0], -s[0], z, s[0], c[0], z, z, z, o], axis=-1).reshape(m, 3, 3)
        Rx = np.stack([o, z, z, z, c[1], -s[1], z, s[1], c[1]], axis=-1).reshape(m, 3, 3)
        Ry = np.stack([c[2], z, s[2], z, o, z, -s[2], z, c[2]], axis=-1).reshape(m, 3, 3)
        return self.A @ Rz @ Ry @ Rx @ self.T

    def yaw_of(self, R: np.ndarray) -> float:
        M = self.A.T @ R @ self.T.T
        return math.atan2(M[1, 0], M[0, 0])

    def theta_of(self, R: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The parameters of an arbitrary pose, tilt corrections projected away."""
        return np.array([self.yaw_of(R), 0.0, 0.0, *np.asarray(p, float)])

    def vector(self, th) -> np.ndarray:
        """The z-x-z pose vector of ``theta``."""
        return cm.pose_to_vector(self.R(th), np.asarray(th[3:6], float))

    def vector_jacobian(self, th) -> np.ndarray:
        """d(z-x-z pose vector) / d theta (6 x 6), for the covariance."""
        G = np.zeros((6, 6))
        for i in range(6):
            a, b = np.array(th, float), np.array(th, float)
            a[i] += 1e-6
            b[i] -= 1e-6
            d = self.vector(a) - self.vector(b)
            d[:3] = (d[:3] + math.pi) % (2 * math.pi) - math.pi
            G[:, i] = d / 2e-6
        return G


@dataclass
class Level:
    """A block-averaged region of interest: level pixel (i, j) is the mean of full-resolution
    pixels ``x0 + s j .. x0 + s j + s - 1`` (and the same in y)."""

    img: np.ndarray   # float32 (h, w)
    x0: int
    y0: int
    s: int

    def to_level(self, uv: np.ndarray) -> np.ndarray:
        return (np.asarray(uv, float) - [self.x0 + (self.s - 1) / 2, self.y0 + (self.s - 1) / 2]) / self.s

    def to_full(self, uv: np.ndarray) -> np.ndarray:
        return np.asarray(uv, float) * self.s + [self.x0 + (self.s - 1) / 2, self.y0 + (self.s - 1) / 2]

    @property
    def shape(self) -> tuple[int, int]:
        return self.img.shape[0], self.img.shape[1]


def make_level(image: np.ndarray, origin: tuple[int, int], window: tuple[int, int, int, int], s: int) -> Level | None:
    """Crop ``window`` (full-resolution x0, y0, w, h) from an image whose top-left pixel is at
    ``origin`` and block-average it by ``s``; None when nothing of it is in the image."""
    ox, oy = origin
    H, W = image.shape
    x0, y0, w, h = window
    xa, ya = max(x0, ox), max(y0, oy)
    xb, yb = min(x0 + w, ox + W), min(y0 + h, oy + H)
    nw, nh = (xb - xa) // s, (yb - ya) // s
    if nw < 4 or nh < 4:
        return None
    sub: np.ndarray = image[ya - oy:ya - oy + nh * s, xa - ox:xa - ox + nw * s].astype(np.float32)
    if s > 1:
        sub = np.asarray(cv2.resize(sub, (nw, nh), interpolation=cv2.INTER_AREA), np.float32)
    return Level(np.ascontiguousarray(sub), int(xa), int(ya), int(s))


def project_corners(att: Attitude, cam, TH: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """(m, 6) parameters -> (m, n, 2) full-resolution pixels."""
    TH = np.atleast_2d(TH)
    R = att.R_batch(TH)
    X = np.einsum("mij,nj->mni", R, corners) + TH[:, None, 3:6]
    return cam.project(X)


_FACE_IDX = np.array([f[1] for f in FACES])             # (5, 4) corner ids
_FACE_NEXT = np.roll(_FACE_IDX, -1, axis=1)
_FACE_N = np.array([f[2] for f in FACES])               # (5, 3) outward normals (OCS)


def visible_faces(att: Attitude, cam, th, corners: np.ndarray, uv: np.ndarray, min_area_px: float = 0.3,
                  R: np.ndarray | None = None) -> list[int]:
    """Faces turned to the camera whose image is not degenerate (painting order; never the bottom);
    ``R``: the rotation at ``th``, when known."""
    R = att.R(th) if R is None else R
    ctr = corners[_FACE_IDX].mean(axis=1) @ R.T + th[3:6]          # (5, 3)
    facing = np.einsum("ij,ij->i", _FACE_N @ R.T, cam.centre_scs - ctr) > 0
    q, qn = uv[_FACE_IDX], uv[_FACE_NEXT]
    area = 0.5 * np.abs(np.sum(q[..., 0] * qn[..., 1] - qn[..., 0] * q[..., 1], axis=1))
    return [int(k) for k in np.flatnonzero(facing & (area >= min_area_px))]


def _lines(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Convex quads, corners ``a`` and the next corners ``b`` (..., 4, 2) -> edge lines
    (..., 4, 3): ``(nx, ny, c)``, ``nx x + ny y + c`` the signed distance, positive inside."""
    d = b - a
    L = np.maximum(np.hypot(d[..., 0], d[..., 1]), 1e-9)
    sgn = np.where(np.sum(a[..., 0] * b[..., 1] - b[..., 0] * a[..., 1], axis=-1) < 0, -1.0, 1.0)
    k = sgn[..., None] / L
    nx, ny = -d[..., 1] * k, d[..., 0] * k
    return np.stack([nx, ny, -(nx * a[..., 0] + ny * a[..., 1])], axis=-1)


@dataclass
class FaceGeometry:
    """Edge lines of the visible faces in level pixels, and their derivatives by ``theta``."""

    faces: list[int]
    lines: np.ndarray                  # (nf, 4, 3)
    dlines: np.ndarray | None = None   # (nf, 4, 3, 6)
    uv: np.ndarray = field(default_factory=lambda: np.zeros((9, 2)))  # model points, level pixels
    uv_full: np.ndarray | None = None  # the same, full-resolution pixels


_STEP_POSES = np.vstack([np.zeros(6), np.diag(STEPS)])    # the pose, then one forward step per parameter


def pose_points(att: Attitude, TH: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(m, 6) parameters -> (m, n, 3) SCS points."""
    TH = np.atleast_2d(TH)
    return np.einsum("mij,nj->mni", att.R_batch(TH), points) + TH[:, None, 3:6]


def face_geometry(att: Attitude, cam, level: Level, th, corners: np.ndarray, jac: bool = True,
                  faces: list[int] | None = None, X3: np.ndarray | None = None) -> FaceGeometry:
    """``X3``: the model points at ``th`` (and its forward steps, with ``jac``), when known."""
    th = np.asarray(th, float)
    R = None
    if X3 is None:
        Rs = att.R_batch(th[None] + _STEP_POSES if jac else th[None])
        R = Rs[0]
        X3 = np.einsum("mij,nj->mni", Rs, corners) + th[None, None, 3:6]
    uv_full = cam.project(X3)
    if faces is None:
        faces = visible_faces(att, cam, th, corners, uv_full[0], R=R)
    uv = level.to_level(uv_full)
    if not faces:
        return FaceGeometry([], np.zeros((0, 4, 3)), np.zeros((0, 4, 3, 6)) if jac else None, uv[0], uv_full[0])
    lines = _lines(uv[:, _FACE_IDX[faces]], uv[:, _FACE_NEXT[faces]])   # (m, nf, 4, 3)
    dl = None
    if jac:
        dl = np.moveaxis((lines[1:] - lines[:1]) / STEPS[:, None, None, None], 0, -1)
    return FaceGeometry(list(faces), lines[0], dl, uv[0], uv_full[0])


def coverage(geo: FaceGeometry, X: np.ndarray, delta: float, omega: float = 1.0):
    """Per-face coverage (nf, N) of pixels ``X`` (N, 2) and the ramp arguments (4 nf, N).

    The pixel-sized arrays keep the pixels on their last axis here and in the model below:
    numpy broadcasts a short axis over a long contiguous one several times faster than the
    other way round."""
    nf = len(geo.faces)
    ln = geo.lines.reshape(nf * 4, 3)
    S = X[:, 0] * (ln[:, :1] / omega) + X[:, 1] * (ln[:, 1:2] / omega) + ((ln[:, 2:] + delta) / omega + 0.5)
    r = np.clip(S, 0.0, 1.0)
    return r.reshape(nf, 4, len(X)).prod(axis=1), S, r


def composite(cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Painter's composite columns (1 + nf, N): terrain, then each face; and the suffix
    products ``after[f] = prod_{g >= f} (1 - c_g)`` (nf + 1, N)."""
    nf, N = cov.shape
    one_m = 1.0 - cov
    after = np.ones((nf + 1, N), cov.dtype)
    for f in range(nf - 1, -1, -1):
        np.multiply(after[f + 1], one_m[f], out=after[f])
    D = np.empty((nf + 1, N), cov.dtype)
    D[0] = after[0]
    np.multiply(cov, after[1:], out=D[1:])
    return D, after


def design_jacobian(dl: np.ndarray, X: np.ndarray, cov: np.ndarray, S: np.ndarray, r: np.ndarray,
                    after: np.ndarray, omega: float = 1.0, start: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """d(composite columns)/d theta on the pixels where some edge ramp is partial: returns
    ``rows`` (nb,) and ``dD`` (1 + nf, np, nb); all other pixels do not move with theta.

    ``X`` (2, N): the pixels; ``dl`` (nv, 4 nf, 3, np): the edge lines' derivatives of each view,
    whose pixels are ``start[v]:start[v + 1]`` (``start`` None: one view)."""
    nf, N = cov.shape
    npar = dl.shape[-1]
    # partial ramps of faces whose other ramps are not 0 (elsewhere the coverage stays 0)
    part = (S > 0.0) & (S < 1.0) & np.repeat(cov > 0.0, 4, axis=0)
    rows = np.flatnonzero(part.any(axis=0))
    nb = len(rows)
    if nb == 0:
        return rows, np.zeros((nf + 1, npar, 0))
    p = part[:, rows]
    c = cov[:, rows]
    # product of the face's other ramps, 0 where the ramp is not partial
    loo = np.repeat(c, 4, axis=0) / np.where(p, r[:, rows], 1.0) * (p * (1.0 / omega))
    # d cov_f = sum over its edges e of loo_e (x dl_e,x + y dl_e,y + dl_e,c): per view one
    # (nf, np, 12) @ (nf, 12, nb) product over (edge, line coefficient)
    xr = X[:, rows]
    Z = np.stack([loo * xr[0], loo * xr[1], loo], axis=1).reshape(nf, 12, nb)
    bounds = [0, nb] if start is None else np.searchsorted(rows, start)
    dcov = np.empty((nf, npar, nb))
    for v in range(len(bounds) - 1):
        a, b = bounds[v], bounds[v + 1]
        dcov[:, :, a:b] = dl[v].reshape(nf, 12, npar).transpose(0, 2, 1) @ Z[:, :, a:b]
    om = 1.0 - c
    aft = after[:, rows]
    dD = np.zeros((nf + 1, npar, nb))
    for h in range(nf):
        dh = dcov[h]
        not_h = np.ones(nb)
        for g in range(nf):
            if g != h:
                not_h = not_h * om[g]
        dD[0] -= not_h * dh
        dD[h + 1] += aft[h + 1] * dh
        for f in range(h):
            q = c[f]
            for g in range(f + 1, nf):
                if g != h:
                    q = q * om[g]
            dD[f + 1] -= q * dh
    return rows, dD


# -- the photometric fit ------------------------------------------------------------------------
@dataclass
class View:
    """One camera's share of a fit: its level image and the pixels used."""

    name: str
    cam: Any
    level: Level
    X: np.ndarray          # (N, 2) level pixel coordinates
    I: np.ndarray          # (N,) grey values
    noise: float           # read noise at this level (DN)
    img: np.ndarray | None = None   # the (filtered) level image the grey values come from
    xc: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # centred coordinates (terrain plane)
    #: the model's geometry (no derivatives) at the pose ``geo_at`` (its bytes) the pixels were chosen
    #: around, when known: a model built at that pose reuses it instead of working it out again
    geo: FaceGeometry | None = None
    geo_at: bytes = b""

    def __post_init__(self):
        self.xc = (self.X - self.X.mean(axis=0)) / max(1.0, float(np.ptp(self.X[:, 0])))


def window_pixels(level: Level, box: tuple[float, float, float, float], img: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray] | None:
    """Coordinates (N, 2) and grey values (N,) of the pixels of ``level`` (or of ``img``, a filtered
    copy) inside ``box`` (level x0, y0, x1, y1); None when fewer than 3 x 3."""
    h, w = level.shape
    x0, y0 = max(0, int(math.floor(box[0]))), max(0, int(math.floor(box[1])))
    x1, y1 = min(w, int(math.ceil(box[2])) + 1), min(h, int(math.ceil(box[3])) + 1)
    if x1 - x0 < 3 or y1 - y0 < 3:
        return None
    X = np.empty(((y1 - y0) * (x1 - x0), 2))
    X[:, 0] = np.tile(np.arange(x0, x1, dtype=float), y1 - y0)
    X[:, 1] = np.repeat(np.arange(y0, y1, dtype=float), x1 - x0)
    src = level.img if img is None else img
    return X, src[y0:y1, x0:x1].ravel().astype(float)


def window_view(name: str, cam, level: Level, box: tuple[float, float, float, float], noise_dn: float,
                img: np.ndarray | None = None) -> View | None:
    """The pixels of ``level`` (or of ``img``, a filtered copy) inside ``box`` (level x0, y0, x1, y1)."""
    px = window_pixels(level, box, img)
    if px is None:
        return None
    return View(name, cam, level, px[0], px[1], noise_dn / level.s, img=level.img if img is None else img)


@dataclass
class FitResult:
    theta: np.ndarray
    cost: float                    # half the sum of squared weighted residuals, prior included
    chi2: float                    # sum of squared weighted residuals of the pixels
    n: int                         # pixels
    cov: np.ndarray | None         # over theta (unscaled: inverse of the Gauss-Newton matrix)
    iterations: int
    converged: bool = False
    textures: list[float] = field(default_factory=list)
    diagnose: Callable[[], dict[str, dict]] | None = field(default=None, repr=False)

    @functools.cached_property
    def per_view(self) -> dict[str, dict]:
        """Per camera what the plausibility checks need (:meth:`StereoModel.diagnostics`): worked
        out when asked, as only the final fit of a search is checked."""
        return self.diagnose() if self.diagnose is not None else {}


def texture_sigma(I: np.ndarray, xc: np.ndarray, noise: float, mask: np.ndarray | None = None) -> float:
    """Robust spread (DN) of terrain pixels around a plane (read noise included)."""
    if mask is not None:
        I, xc = I[mask], xc[mask]
    if len(I) < 8:
        return max(float(np.std(I)) if len(I) else 1.0, 2.0 * noise)
    P = np.column_stack([np.ones(len(I)), xc])
    cf = np.linalg.solve(P.T @ P + 1e-9 * np.eye(3), P.T @ I)
    res = I - P @ cf
    return max(1.4826 * _median(np.abs(res - _median(res))), 2.0 * noise)


def _median(a: np.ndarray) -> float:
    """``np.median`` of a 1-D float array, the same value (the middle order statistic, or the
    mean of the two, NaN when one is NaN) without its generic machinery (a passive fix takes
    some 300 of them)."""
    n = len(a)
    if n == 0:
        return float(np.median(a))
    h = n // 2
    kth = [h - 1, h, n - 1] if n % 2 == 0 else [h, n - 1]
    part = np.partition(a, kth)
    if np.isnan(part[-1]):
        return math.nan
    return float((part[h - 1] + part[h]) / 2.0) if n % 2 == 0 else float(part[h])


def _known(v: View, at: bytes) -> FaceGeometry | None:
    """The geometry ``v`` carries, if it is of the pose whose bytes are ``at``."""
    return v.geo if v.geo is not None and v.geo_at == at else None


class StereoModel:
    """The photometric model of both cameras' pixels at once (one set of array operations per
    pose, whatever the number of views): per view a terrain plane and one intensity per visible
    face, solved in closed form.

    Noise model: a pixel's sigma^2 is ``s_in^2 + t^2 (share of terrain)^2`` (the terrain's texture
    ``t`` behind the rover's edge, the read noise floored at ``inner * t`` on the faces, which are
    uniform but not exactly as modelled); the cost is the negative log-likelihood (the log sigma
    term keeps a smaller silhouette from looking better merely by turning pixels into terrain).
    ``inner >= 1``: every pixel weighs ``1 / t``."""

    def __init__(self, att: Attitude, views: list[View], points: np.ndarray, th0, delta_full: float,
                 omega: float = 1.0, textures: list[float] | None = None, faces: list[list[int]] | None = None,
                 inner: float = 1.0, tie_cam_dn: float = 20.0, tie_side_dn: float = 400.0,
                 free: tuple[int, ...] = (0, 1, 2, 3, 4, 5)):
        self.att, self.views, self.P, self.omega = att, views, points, omega
        # derivatives only by the parameters fitted: the pose and one forward step for each
        self.free = np.array(free)
        self.steps = _STEP_POSES[np.concatenate([[0], self.free + 1])]
        th0 = np.asarray(th0, float)
        X3 = pose_points(att, th0[None], points)     # the model at th0, for every view
        known = [_known(v, th0.tobytes()) for v in views]   # the geometry band_view worked out at th0
        if faces is None:
            R0 = att.R_batch(th0[None])[0]
            faces = [visible_faces(att, v.cam, th0, points, g.uv_full if g is not None and g.uv_full is not None
                                   else v.cam.project(X3)[0], R=R0) for v, g in zip(views, known)]
        self.faces = faces
        self.nf = nf = max(1, max(len(f) for f in faces))
        nv = len(views)
        self.fidx = np.zeros((nv, nf), int)
        self.fmask = np.zeros((nv, nf), bool)
        for i, f in enumerate(faces):
            self.fidx[i, :len(f)] = f
            self.fmask[i, :len(f)] = True
        # each view's faces' corner ids, then the next corners' (2, nv, nf, 4), for one gather
        self.corner_ids = np.stack([_FACE_IDX[self.fidx], _FACE_NEXT[self.fidx]])
        self.vix = np.arange(nv)[None, :, None, None]
        self.Rc = np.stack([v.cam.R for v in views])
        self.tc = np.stack([v.cam.t for v in views])
        self.K = np.stack([v.cam.K for v in views])
        self.dist = np.stack([v.cam.dist for v in views])
        self.off = np.array([[v.level.x0 + (v.level.s - 1) / 2, v.level.y0 + (v.level.s - 1) / 2] for v in views])
        self.scale = np.array([float(v.level.s) for v in views])
        self.delta = np.array([delta_full / v.level.s for v in views])
        self.n = np.array([len(v.I) for v in views])
        self.start = np.concatenate([[0], np.cumsum(self.n)])
        self.X = np.ascontiguousarray(np.vstack([v.X for v in views]).T)   # (2, N): pixels last (see coverage)
        self.X32 = self.X.astype(np.float32)
        self.I = np.concatenate([v.I for v in views])
        self.vid = np.repeat(np.arange(nv), self.n)
        if textures is None:
            textures = []
            for v, f, g in zip(views, faces, known):
                m = self._outside(v, f, th0, X3, g)
                textures.append(texture_sigma(v.I, v.xc, v.noise, m))
        self.textures = list(textures)
        self.t2 = np.repeat(np.array(self.textures) ** 2, self.n)
        s_in = np.array([max(v.noise, inner * t) for v, t in zip(views, self.textures)])
        self.weighted = inner < 1.0
        self.s_in2 = np.repeat(s_in ** 2, self.n) if self.weighted else self.t2
        # linear columns: per view [terrain, terrain x, terrain y, faces ...] in its own block
        self.k = 3 + nf
        self.xc = np.ascontiguousarray(np.vstack([v.xc for v in views]).T)   # (2, N)
        # priors on the intensities: a face looks the same in both cameras (Lambertian, the same
        # gain: sigma tie_cam_dn), the dark sides alike (sigma tie_side_dn); they keep a face seen
        # edge-on from taking the terrain's grey
        rows = []
        for i in range(nv):
            for fi, fa in enumerate(faces[i]):
                for j in range(i + 1, nv):
                    if fa in faces[j]:
                        r = np.zeros(nv * self.k)
                        r[i * self.k + 3 + fi] = 1.0 / tie_cam_dn
                        r[j * self.k + 3 + faces[j].index(fa)] = -1.0 / tie_cam_dn
                        rows.append(r)
                for gi in range(fi + 1, len(faces[i])):
                    if fa != TOP and faces[i][gi] != TOP:
                        r = np.zeros(nv * self.k)
                        r[i * self.k + 3 + fi] = 1.0 / tie_side_dn
                        r[i * self.k + 3 + gi] = -1.0 / tie_side_dn
                        rows.append(r)
        T = np.array(rows) if rows else np.zeros((0, nv * self.k))
        self.TT = T.T @ T

    def _outside(self, v: View, faces: list[int], th, X3: np.ndarray, known: FaceGeometry | None = None
                 ) -> np.ndarray:
        """The pixels of ``v`` the model at ``th`` leaves to the terrain (``known``: its geometry
        at ``th``, used when it has the same faces)."""
        if not faces:
            return np.ones(len(v.I), bool)
        if known is not None and known.faces == list(faces):
            geo = known
        else:
            geo = face_geometry(self.att, v.cam, v.level, th, self.P, jac=False, faces=faces, X3=X3)
        if kern.OUTSIDE is not None and jit.enabled():
            try:   # the same pixels in one pass
                lines = np.ascontiguousarray(geo.lines, float)
                return np.asarray(kern.OUTSIDE(np.ascontiguousarray(v.X, float), lines))
            except jit.KernelError:  # numba could not compile it: the numpy code
                pass
        cov, _, _ = coverage(geo, v.X, 0.0)
        return cov.sum(axis=0) < 0.01

    def _project(self, X3: np.ndarray) -> np.ndarray:
        """SCS points (m, n, 3) -> level pixels of every view (nv, m, n, 2)."""
        Xc = np.einsum("vij,mnj->vmni", self.Rc, X3) + self.tc[:, None, None, :]
        x, y = Xc[..., 0] / Xc[..., 2], Xc[..., 1] / Xc[..., 2]
        k1, k2, p1, p2, k3 = (self.dist[:, i, None, None] for i in range(5))
        r2 = x * x + y * y
        rad = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xy = x * y
        xd = x * rad + 2.0 * p1 * xy + p2 * (r2 + 2.0 * x * x)
        yd = y * rad + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * xy
        K = self.K
        u = K[:, 0, 0, None, None] * xd + K[:, 0, 1, None, None] * yd + K[:, 0, 2, None, None]
        w = K[:, 1, 1, None, None] * yd + K[:, 1, 2, None, None]
        return np.stack([(u - self.off[:, 0, None, None]) / self.scale[:, None, None],
                         (w - self.off[:, 1, None, None]) / self.scale[:, None, None]], axis=-1)

    def evaluate(self, th, jac: bool = True) -> dict:
        th = np.asarray(th, float)
        TH = th[None] + self.steps if jac else th[None]
        compiled, (dl, S, r, cov, after, D, sig2, w, Bw) = self._front(TH)
        G = Bw @ Bw.T + self.TT
        G.flat[::len(G) + 1] += 1e-9 * np.trace(G) + 1e-12
        coef = np.linalg.solve(G, Bw @ (self.I * w))
        res = self.I * w - coef @ Bw
        logs = 0.5 * float(np.sum(np.log(sig2 / self.t2)))          # the likelihood's normalisation
        tie = float(coef @ self.TT @ coef)
        out = {"res": res, "cost": 0.5 * float(res @ res) + 0.5 * tie + logs, "coef": coef, "D": D, "w": w}
        if jac:
            cf = coef.reshape(len(self.views), self.k)
            rows, Jb, dls = self._derivatives(compiled, dl, cov, S, r, after, cf, w, D[0], sig2)
            C = Bw[:, rows] @ Jb.T
            rr = res[rows]
            H = Jb @ Jb.T - C.T @ np.linalg.solve(G, C)
            g = Jb @ rr
            if self.weighted:
                # d log sigma / d theta, its gradient term (1 - r^2) and its Fisher information 2 dl dl^T
                g = g + dls @ (1.0 - rr * rr)
                H = H + 2.0 * dls @ dls.T
            if len(self.free) < 6:   # zero rows and columns for the parameters held
                out["H"], out["g"] = np.zeros((6, 6)), np.zeros(6)
                out["H"][np.ix_(self.free, self.free)], out["g"][self.free] = H, g
            else:
                out["H"], out["g"] = H, g
        return out

    def _front(self, TH: np.ndarray) -> tuple[bool, tuple[np.ndarray, ...]]:
        """The edge lines' derivatives and the pixel pass (:meth:`_pixels`) at ``TH``, compiled
        where the kernels run (then True), else by the numpy twins."""
        if kern.GEOMETRY is not None and kern.PIXELS is not None and jit.enabled():
            try:
                L32, dl = kern.GEOMETRY(TH, self.att.A, self.att.T, self.P, self.Rc, self.tc, self.K, self.dist,
                                        self.off, self.scale, self.corner_ids[0], self.corner_ids[1], self.fmask,
                                        STEPS[self.free], self.omega, self.delta)
                return True, (dl, *kern.PIXELS(L32, self.X32, self.start, self.xc, self.s_in2, self.t2, self.k))
            except jit.KernelError:  # numba could not compile it: the numpy twins
                pass
        L32, dl = self._geometry(TH)
        return False, (dl, *self._pixels(L32))

    def _derivatives(self, compiled: bool, dl: np.ndarray, cov: np.ndarray, S: np.ndarray, r: np.ndarray,
                     after: np.ndarray, cf: np.ndarray, w: np.ndarray, d0: np.ndarray,
                     sig2: np.ndarray) -> tuple[np.ndarray, ...]:
        """The boundary pass (:meth:`_boundary`), compiled when the front pass was."""
        if compiled and kern.BOUNDARY is not None:
            try:
                return kern.BOUNDARY(dl, self.X, cov, S, r, after, 1.0 / self.omega, self.start, cf, self.xc, w, d0,
                                     self.s_in2, self.t2, sig2, self.weighted)
            except jit.KernelError:  # numba could not compile it: the numpy twin
                pass
        return self._boundary(dl, cov, S, r, after, cf, w, d0, sig2)

    def _geometry(self, TH: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """numpy twin of :func:`.silhouette_kernels.geometry`: the faces' edge lines at ``TH[0]``
        scaled for the ramps, (nv, 4 nf, 3) float32, and their derivatives (nv, 4 nf, 3, npar)."""
        uv = self._project(pose_points(self.att, TH, self.P))            # (nv, m, 9, 2)
        nv, nf = len(self.views), self.nf
        # per view its own faces: the corners and the next corners (2, nv, m, nf, 4, 2)
        ab = np.moveaxis(uv[self.vix, :, self.corner_ids], -2, 2)
        lines = _lines(ab[0], ab[1])                                     # (nv, m, nf, 4, 3)
        if not self.fmask.all():                                         # padding faces: never covered
            pad = np.broadcast_to(~self.fmask[:, None, :], lines.shape[:3])
            lines[pad] = np.array([0.0, 0.0, -1e6])
        # the ramp arguments in float32 (the pixel-sized arrays dominate the time; 1e-5 px is plenty)
        L = lines[:, 0].reshape(nv, 4 * nf, 3) * (1.0 / self.omega)
        L[:, :, 2] += self.delta[:, None] / self.omega + 0.5
        npar = len(TH) - 1
        dl = np.moveaxis((lines[:, 1:] - lines[:, :1]) / STEPS[self.free[:npar]][None, :, None, None, None], 1, -1)
        return np.ascontiguousarray(L, dtype=np.float32), np.ascontiguousarray(dl.reshape(nv, nf * 4, 3, npar))

    def _pixels(self, L32: np.ndarray) -> tuple[np.ndarray, ...]:
        """numpy twin of :func:`.silhouette_kernels.pixels`: ramps, coverage, composite, weights
        and the weighted design of every pixel."""
        nv, nf, N = len(self.views), self.nf, len(self.I)
        S = np.empty((4 * nf, N), np.float32)
        for v in range(nv):
            sl = slice(self.start[v], self.start[v + 1])
            S[:, sl] = self.X32[0, sl] * L32[v, :, 0, None] + self.X32[1, sl] * L32[v, :, 1, None] + L32[v, :, 2, None]
        r = np.clip(S, 0.0, 1.0)
        cov = r[0::4] * r[1::4] * r[2::4] * r[3::4]                     # (nf, N)
        D, after = composite(cov)
        # the linear columns, transposed: (nv k, N)
        B = np.zeros((nv * self.k, N))
        d0 = D[0]
        for v in range(nv):
            sl = slice(self.start[v], self.start[v + 1])
            c = v * self.k
            B[c, sl] = d0[sl]
            B[c + 1, sl] = d0[sl] * self.xc[0, sl]
            B[c + 2, sl] = d0[sl] * self.xc[1, sl]
            B[c + 3:c + 3 + nf, sl] = D[1:, sl]
        # per-pixel sigma: read noise (floored at inner * texture) on the rover, texture on the terrain
        sig2 = self.s_in2 + d0 * d0 * (self.t2 - self.s_in2)
        w = 1.0 / np.sqrt(sig2)
        return S, r, cov, after, D, sig2, w, B * w

    def _boundary(self, dl: np.ndarray, cov: np.ndarray, S: np.ndarray, r: np.ndarray, after: np.ndarray,
                  cf: np.ndarray, w: np.ndarray, d0: np.ndarray, sig2: np.ndarray) -> tuple[np.ndarray, ...]:
        """numpy twin of :func:`.silhouette_kernels.boundary`: the pixels that move with theta, and
        there the derivatives of the weighted model and of log sigma."""
        rows, dD = design_jacobian(dl, self.X, cov, S, r, after, self.omega, self.start)
        cfr = cf[self.vid[rows]].T                                         # each row's own view's intensities
        xr = self.xc[:, rows]
        dM = dD[0] * (cfr[0] + cfr[1] * xr[0] + cfr[2] * xr[1]) + np.einsum("fkn,fn->kn", dD[1:], cfr[3:])
        Jb = -w[rows] * dM                                               # (np, nb)
        dls = np.zeros_like(Jb)
        if self.weighted:
            dls = (d0[rows] * (self.t2[rows] - self.s_in2[rows]) / sig2[rows]) * dD[0]
        return rows, Jb, dls

    def diagnostics(self, ev: dict) -> dict[str, dict]:
        per = {}
        coef = ev["coef"].reshape(len(self.views), self.k)
        for i, v in enumerate(self.views):
            sl = slice(self.start[i], self.start[i + 1])
            D = ev["D"][:, sl]
            inside = D[0] < 0.01
            resid = ev["res"][sl] / ev["w"][sl]
            ss_tot = float(np.sum((v.I - v.I.mean()) ** 2))
            nfv = len(self.faces[i])
            sides = [f + 1 for f, k in enumerate(self.faces[i]) if k != TOP]
            per[v.name] = {"r2": 1.0 - float(np.sum(resid ** 2)) / max(ss_tot, 1e-9), "texture": self.textures[i],
                           "side_px": float(D[sides].sum()) if sides else 0.0,
                           "face_std": _robust_std(resid[inside]) if inside.sum() > 4 else float("nan"),
                           "terrain": float(coef[i, 0]), "faces": [float(c) for c in coef[i, 3:3 + nfv]],
                           "face_ids": list(self.faces[i]),
                           "chi2_per_px": float(np.mean((resid / self.textures[i]) ** 2)),
                           "n": len(v.I)}
        return per


def _robust_std(x: np.ndarray) -> float:
    """Spread of the residuals on the rover's faces that a quarter of them may exceed: a rock
    or the terrain hiding a corner of the rover from one camera leaves the rest uniform (the
    75th percentile of |x - median| is 1.15 sigma for Gaussian residuals)."""
    return float(np.percentile(np.abs(x - np.median(x)), 75) / 1.15)


def fit(att: Attitude, views: list[View], th0, corners: np.ndarray, *, delta_full: float, incl_sigma: float,
        max_iter: int = 15, free: tuple[int, ...] = (0, 1, 2, 3, 4, 5), omega: float = 1.0,
        textures: list[float] | None = None, tol: float = 0.05, inner: float = 1.0,
        want_cov: bool = True, stop: Callable[[np.ndarray], bool] | None = None,
        yaw_prior: tuple[float, float] | None = None) -> FitResult:
    """Levenberg-Marquardt on the photometric residuals of ``views``; ``free``: the parameters
    fitted (the others stay); ``omega``: the width of the edge ramps (level pixels; > 1 on
    blurred images, for a wider basin). The visible faces are those at ``th0``. Without
    ``want_cov`` the result has no covariance (the last step's derivatives are not worked out);
    ``stop(theta)`` true after a step ends the fit there (not converged); ``yaw_prior``: (yaw,
    weight), a Gaussian prior on the yaw in the cost's units (weight = 1 / sigma^2, times the
    cost's own over-confidence where the residuals are correlated)."""
    th = np.array(th0, float)
    free_idx = np.array(free)
    lam = 1e-3
    Hp = np.zeros((6, 6))
    Hp[1, 1] = Hp[2, 2] = 1.0 / incl_sigma ** 2
    model = StereoModel(att, views, corners, th, delta_full, omega, textures, inner=inner, free=free)
    if not any(model.faces):
        return FitResult(th, math.inf, math.inf, 0, None, 0)

    if yaw_prior is not None:
        Hp[0, 0] = yaw_prior[1]

    def evaluate(t, jac: bool = True):
        ev = model.evaluate(t, jac)
        dyaw = 0.0 if yaw_prior is None else math.remainder(float(t[0]) - yaw_prior[0], 2 * math.pi)
        ev["cost"] += 0.5 * float(t[1] ** 2 + t[2] ** 2) / incl_sigma ** 2 + 0.5 * Hp[0, 0] * dyaw ** 2
        if jac:
            gp = np.zeros(6)
            gp[1:3] = t[1:3] / incl_sigma ** 2
            gp[0] = Hp[0, 0] * dyaw
            ev["H"] = ev["H"] + Hp
            ev["g"] = ev["g"] + gp
        return ev

    ev = evaluate(th)
    it = 0
    converged = False
    while it < max_iter:
        it += 1
        Hf, gf = ev["H"][np.ix_(free_idx, free_idx)], ev["g"][free_idx]
        accepted = False
        step = np.zeros(len(free_idx))
        for _ in range(6):
            try:
                step = -np.linalg.solve(Hf + lam * np.diag(np.diag(Hf) + 1e-12), gf)
            except np.linalg.LinAlgError:
                lam *= 10
                continue
            t_new = th.copy()
            t_new[free_idx] += step
            ev_new = evaluate(t_new, want_cov or it < max_iter)
            if ev_new["cost"] < ev["cost"]:
                accepted = True
                break
            lam *= 4
        if not accepted:
            converged = True
            break
        th, ev = t_new, ev_new
        lam = max(lam / 3, 1e-7)
        if stop is not None and stop(th):
            break
        try:
            sd = np.sqrt(np.maximum(np.diag(np.linalg.inv(Hf)), 1e-30))
        except np.linalg.LinAlgError:
            continue
        if np.all(np.abs(step) < tol * sd):
            converged = True
            break
    cov = None
    if "H" in ev:
        try:
            cov = np.zeros((6, 6))
            cov[np.ix_(free_idx, free_idx)] = np.linalg.inv(ev["H"][np.ix_(free_idx, free_idx)])
        except np.linalg.LinAlgError:
            cov = None
    chi2 = float(ev["res"] @ ev["res"])
    return FitResult(th, ev["cost"], chi2, len(model.I), cov, it, converged, model.textures,
                     functools.partial(model.diagnostics, ev))


def cost_at(att: Attitude, views: list[View], th, corners: np.ndarray, delta_full: float,
            textures: list[float], inner: float = 1.0) -> float:
    """Cost of a hypothesis on given pixels (to compare hypotheses on the same pixels)."""
    model = StereoModel(att, views, corners, th, delta_full, 1.0, textures, inner=inner)
    if not any(model.faces):
        return math.inf
    return model.evaluate(th, jac=False)["cost"]


# -- coarse search: region contrast of templates shifted over the image ---------------------------
@dataclass
class ScoreMap:
    """Region contrast R^2 of one template at every shift; ``score[i, j]`` is for the template's
    reference point (the projected OCS origin) at level pixel ``(j + ref[0], i + ref[1])``."""

    score: np.ndarray
    ref: tuple[float, float]


def _integral_box(ii: np.ndarray, h: int, w: int) -> np.ndarray:
    return ii[h:, w:] - ii[:-h, w:] - ii[h:, :-w] + ii[:-h, :-w]


def region_score_maps(level: Level, integrals: tuple[np.ndarray, np.ndarray], geo: FaceGeometry, delta: float,
                      ring_px: float, dark_sides: bool = True) -> ScoreMap | None:
    """R^2 of the piecewise-constant model (terrain box ring, each face) for all shifts of the
    template ``geo`` (level pixels) over ``level``. With ``dark_sides`` the sides must be darker
    than the terrain around them and the top brighter than the sides (tracks dark, cab top
    bright); other shifts score 0."""
    if not geo.faces:
        return None
    pts = geo.uv[[i for k in geo.faces for i in FACES[k][1]]]
    lo = np.floor(pts.min(axis=0) - ring_px).astype(int)
    hi = np.ceil(pts.max(axis=0) + ring_px).astype(int)
    w, h = int(hi[0] - lo[0] + 1), int(hi[1] - lo[1] + 1)
    H, W = level.shape
    if w >= W or h >= H or w < 3 or h < 3:
        return None
    yy, xx = np.mgrid[lo[1]:lo[1] + h, lo[0]:lo[0] + w]
    X = np.column_stack([xx.ravel(), yy.ravel()]).astype(float)
    D, _ = composite(coverage(geo, X, delta)[0])
    ii, ii2 = integrals
    S = _integral_box(ii, h, w)
    Q = _integral_box(ii2, h, w)
    n_box = float(h * w)
    sums: list[np.ndarray | None] = []
    ns: list[float] = []
    for f in range(len(geo.faces)):
        t = D[f + 1].reshape(h, w).astype(np.float32)
        nf = float(t.sum())
        if nf < 0.5:
            sums.append(None)
            ns.append(nf)
            continue
        sums.append(cv2.matchTemplate(level.img, t, cv2.TM_CCORR).astype(np.float64))
        ns.append(nf)
    n_ring = n_box - sum(ns)
    if n_ring < 2:
        return None
    S_ring = S - sum(sm for sm in sums if sm is not None)
    expl = sum(sm * (sm / nf) for sm, nf in zip(sums, ns) if sm is not None)
    S2n = S * (S / n_box)
    score = (expl + S_ring * (S_ring / n_ring) - S2n) / np.maximum(Q - S2n, 1e-6 * n_box)
    if dark_sides:
        # the sides darker than the ring of terrain, the top brighter than the darkest side
        ring_mean = S_ring * (1.0 / n_ring)
        side_means = [sm * (1.0 / nf) for k, sm, nf in zip(geo.faces, sums, ns) if sm is not None and k != TOP]
        tops = [sm * (1.0 / nf) for k, sm, nf in zip(geo.faces, sums, ns) if sm is not None and k == TOP]
        if side_means:
            darkest = np.minimum.reduce(side_means) if len(side_means) > 1 else side_means[0]
            ok = np.maximum.reduce(side_means) < ring_mean if len(side_means) > 1 else darkest < ring_mean
            if tops:
                ok &= tops[0] > darkest
            score = np.where(ok, score, 0.0)
    ref = (float(geo_ref(geo)[0] - lo[0]), float(geo_ref(geo)[1] - lo[1]))
    return ScoreMap(score, ref)


def geo_ref(geo: FaceGeometry) -> np.ndarray:
    """The template's reference point: the image of the box centre (the 9th model point)."""
    return geo.uv[8] if len(geo.uv) > 8 else geo.uv.mean(axis=0)
