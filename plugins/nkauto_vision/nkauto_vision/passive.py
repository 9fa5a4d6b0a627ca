"""Passive features (seed §6.5, Table 1): the rover's silhouette in both cameras, no markers, so
it works where the LEDs fade (beyond ~7.5 m, seed §6.5.2) and with dead or occluded LEDs.

Two estimators:

- ``search=True`` (default): :mod:`.passive_search` searches yaw and position from a prediction
  that may be off by ``pred_error_m`` / ``pred_error_deg`` (0.3 m, 20 deg), fits the box's faces
  photometrically in both cameras with the inclinometer (:mod:`.silhouette`), returns a covariance
  and refuses implausible or ambiguous poses;
- ``search=False``: the older chamfer refinement of Canny edges (distance transform, soft-L1
  least squares) of a close prediction; kept as the benchmark's reference.
"""
from __future__ import annotations

import dataclasses
import math
import time

import cv2
import numpy as np
from scipy.ndimage import map_coordinates
from scipy.optimize import least_squares

from nkauto.api import camera as cm
from nkauto_vision.passive_search import SearchOptions, prediction_windows, search_pose
from nkauto_vision.pose import PoseResult, euler_zxz_batch

__all__ = ["PassiveFeaturePerception", "SearchOptions", "prediction_windows"]

EDGES = [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5), (2, 6), (3, 7)]
# box faces: (outward normal in OCS, corner ids); corners: x in (-L, L), y in (-W, W), z in (0, H)
FACES = [((-1, 0, 0), (0, 1, 2, 3)), ((1, 0, 0), (4, 5, 6, 7)), ((0, -1, 0), (0, 1, 4, 5)),
         ((0, 1, 0), (2, 3, 6, 7)), ((0, 0, -1), (0, 2, 4, 6)), ((0, 0, 1), (1, 3, 5, 7))]


class PassiveFeaturePerception:
    """Perception ``passive_feature``: returns a pose directly (``kind = 'pose'``)."""

    name = "passive_feature"
    kind = "pose"

    def __init__(self, samples_per_edge: int = 12, truncate_px: float = 25.0, margin_px: float = 40.0,
                 prior_m: float = 0.05, *, search: bool = True, pred_error_m: float = 0.3,
                 pred_error_deg: float = 20.0, options: SearchOptions | None = None):
        self.k, self.trunc, self.margin, self.prior_m = samples_per_edge, truncate_px, margin_px, prior_m
        self.search = search
        self.options = dataclasses.replace(options or SearchOptions(), pred_error_m=pred_error_m,
                                           pred_error_deg=pred_error_deg)

    def localise(self, frames, rig, markers, *, v_pred=None, gravity=None, R_ws=None, P_h=None, sigma_px=0.3,
                 search: bool | None = None, pred_error_m: float | None = None,
                 pred_error_deg: float | None = None, occluders: dict[str, list[np.ndarray]] | None = None,
                 prior: tuple[float | None, float | None] | None = None,
                 track: tuple[float, float] | None = None):
        """The rover's pose from the LED-off reference frames of both cameras (``localiser.Localisation``).

        ``v_pred``: the predicted SCS pose (z-x-z vector), required; ``gravity``: the inclinometer
        (``up_scs``, ``roll``, ``pitch``), strongly recommended (without it the tilt comes from the
        prediction, held to 3 deg); ``pred_error_m`` / ``pred_error_deg``: how far the prediction
        may be off (defaults from the constructor); ``occluders``: per camera, image polygons of
        known rocks in front of the rover (left out of the fits); ``prior``: (m, deg), 1 sigma of
        the prediction's horizontal position and yaw, a Gaussian prior when hypotheses are
        compared (:class:`SearchOptions`); ``track``: (m, deg), refine from a close prediction
        first and keep that fit when plausible and within this of it (``SearchOptions.track``);
        ``search=False``: the chamfer refinement."""
        if not (self.search if search is None else search):
            return self.localise_refine(frames, rig, markers, v_pred=v_pred, gravity=gravity, R_ws=R_ws, P_h=P_h,
                                        sigma_px=sigma_px)
        from nkauto_vision.localiser import Localisation, to_world, world_covariance

        t0 = time.perf_counter()
        if v_pred is None:
            return Localisation("passive features need a predicted pose (the search starts from it)")
        opts = self.options
        if pred_error_m is not None or pred_error_deg is not None:
            opts = dataclasses.replace(opts, pred_error_m=opts.pred_error_m if pred_error_m is None else pred_error_m,
                                       pred_error_deg=opts.pred_error_deg if pred_error_deg is None
                                       else pred_error_deg)
        if prior is not None:
            opts = dataclasses.replace(opts, prior_m=prior[0], prior_deg=prior[1])
        if track is not None:
            opts = dataclasses.replace(opts, track=track)
        out = search_pose(frames, rig, np.asarray(v_pred, float), gravity, R_ws, opts, occluders)
        pose = None
        if out.theta is not None and out.att is not None:
            R, p = out.att.R(out.theta), np.asarray(out.theta[3:6], float)
            v = cm.pose_to_vector(R, p)
            cov = None
            if out.cov_theta is not None:
                G = out.att.vector_jacobian(out.theta)
                cov = G @ out.cov_theta @ G.T
            fit = out.fit
            rms = math.sqrt(fit.chi2 / max(1, fit.n)) if fit is not None else float("nan")
            pose = PoseResult(out.status, R, p, v, cov, rms, [], fit.iterations if fit is not None else 0, out.info)
        loc = Localisation(out.status, pose, None, ms={"passive": (time.perf_counter() - t0) * 1e3})
        if R_ws is not None and pose is not None and pose.v is not None:
            loc.world = tuple(to_world(R_ws, P_h, pose.v))
            if pose.cov is not None:
                loc.world_cov = world_covariance(R_ws, P_h, pose.v, pose.cov)
        return loc

    def _edges(self, frames, cam, roi):
        ref = [f for f in frames if f.camera == cam and not f.leds_on][0]
        x0, y0, w, h = roi
        ox, oy = ref.origin
        sub = ref.image[max(0, y0 - oy):y0 - oy + h, max(0, x0 - ox):x0 - ox + w].astype(np.float32)
        org = (max(0, x0 - ox) + ox, max(0, y0 - oy) + oy)
        img8 = cv2.normalize(cv2.GaussianBlur(sub, (0, 0), 1.2), None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
        edges = cv2.Canny(img8, 50, 130, L2gradient=True)
        dt = cv2.distanceTransform(255 - edges, cv2.DIST_L2, 5)
        return np.minimum(dt, self.trunc).astype(np.float64), org

    def localise_refine(self, frames, rig, markers, *, v_pred=None, gravity=None, R_ws=None, P_h=None, sigma_px=0.3):
        """The chamfer refinement of a close prediction (the estimator before the search; kept
        as ``search=False`` and as the benchmark's reference for the computing time)."""
        from nkauto_vision.localiser import (
            Localisation,
            box_corners_ocs,
            predict_image,
            to_world,
            world_covariance,
        )

        t0 = time.perf_counter()
        if v_pred is None:
            return Localisation("passive features need a predicted pose (they refine, they do not search)")
        _, roi = predict_image(rig, v_pred, markers, self.margin)
        corners = box_corners_ocs()
        dts = {c: self._edges(frames, c, roi[c]) for c in ("left", "right")}
        s = np.linspace(0.1, 0.9, self.k)
        R0, p0 = cm.vector_to_pose(v_pred)
        # visible edges at the prediction: edges of faces turned to either camera (fixed while fitting)
        vis = {}
        for cname, cam in rig.cameras.items():
            C = cam.centre_scs
            keep = set()
            for n, ids in FACES:
                nn = R0 @ np.array(n, float)
                ctr = R0 @ corners[list(ids)].mean(axis=0) + p0
                if nn @ (C - ctr) > 0:
                    keep |= {e for e in EDGES if e[0] in ids and e[1] in ids}
            pts = np.array([corners[a] + t * (corners[b] - corners[a]) for a, b in sorted(keep) for t in s])
            vis[cname] = pts
        up = None if gravity is None else (
            np.asarray(gravity["up_scs"]),
            cm.rot_x(-gravity["roll"]) @ cm.rot_y(-gravity["pitch"]) @ np.array([0, 0, 1.0]))

        trunc = [self.trunc]

        def residuals(v):
            R = euler_zxz_batch(v[:1], v[1:2], v[2:3])[0]
            out = []
            for cname, cam in rig.cameras.items():
                dt, org = dts[cname]
                uv = cam.project(vis[cname] @ R.T + v[3:6]) - org
                # exact bilinear interpolation (cv2.remap quantises to 1/32 px: no numerical gradient)
                val = map_coordinates(dt, [uv[:, 1], uv[:, 0]], order=1, mode="constant", cval=self.trunc)
                out.append(np.minimum(val, trunc[0]))
            r = np.concatenate(out)
            if up is not None:
                r = np.concatenate([r, 100.0 * (R.T @ up[0] - up[1])])
            # weak prior on the predicted position (keeps the fit from running off along the view)
            return np.concatenate([r, (v[3:6] - v_pred[3:6]) / self.prior_m])

        def jacobian(v, *_):  # double-sided, absolute steps (scipy's relative steps vanish at tx = ty = 0)
            J = []
            for i, h in enumerate((2e-4, 2e-4, 2e-4, 2e-4, 2e-4, 2e-4)):
                a, b = v.copy(), v.copy()
                a[i] += h
                b[i] -= h
                J.append((residuals(a) - residuals(b)) / (2 * h))
            return np.array(J).T

        starts = [v_pred]
        if R_ws is not None or gravity is not None:  # a few headings around the prediction (local minima)
            zw = (np.asarray(gravity["up_scs"]) if gravity is not None else R_ws.T[:, 2])
            for dpsi in np.radians([-3.0, 3.0]):
                K = np.array([[0, -zw[2], zw[1]], [zw[2], 0, -zw[0]], [-zw[1], zw[0], 0]])
                Rz = np.eye(3) + math.sin(dpsi) * K + (1 - math.cos(dpsi)) * K @ K
                starts.append(cm.pose_to_vector(Rz @ R0, p0))
        best = None
        for v in starts:
            for t, fs in ((self.trunc, 4.0), (8.0, 1.5), (4.0, 1.0)):  # coarse to fine
                trunc[0] = t
                sol = least_squares(residuals, v, jac=jacobian, method="trf", loss="soft_l1", f_scale=fs,
                                    max_nfev=40)
                v = sol.x
            if best is None or sol.cost < best.cost:
                best = sol
        assert best is not None  # starts holds the prediction at least
        sol = best
        v = sol.x
        r = sol.fun
        n_img = sum(len(p) for p in vis.values())
        rms = float(np.sqrt(np.mean(r[:n_img] ** 2)))
        inlier = float(np.mean(r[:n_img] < 2.0))
        J = sol.jac
        JtJ = J.T @ J
        cov = max(rms, 0.5) ** 2 * np.linalg.pinv(JtJ)
        R, p = cm.vector_to_pose(v)
        status = "ok"
        if inlier < 0.7:
            status = f"implausible: only {inlier * 100:.0f}% of the model edges on image edges"
        elif cov is None:
            status = "implausible: singular pose geometry"
        pose = PoseResult(status, R, p, v, cov, rms, [], int(sol.nfev), {"edge_inliers": inlier})
        loc = Localisation(status, pose, None, ms={"passive": (time.perf_counter() - t0) * 1e3})
        if R_ws is not None:
            loc.world = tuple(to_world(R_ws, P_h, v))
            if cov is not None:
                loc.world_cov = world_covariance(R_ws, P_h, v, cov)
        return loc
