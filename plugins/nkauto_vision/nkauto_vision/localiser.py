"""The ``stereo_pose`` localiser and the ``active_marker`` perception built on the pure
functions of :mod:`.detect` and :mod:`.pose`.

In a dry run the "cameras" are the renderer of :mod:`nkauto.camera`: the localiser flashes the
LEDs, reads the simulated scene (ground-truth pose, PTU angles, terrain, rocks) and renders a
region of interest around its *prediction* (last fix, or the deployment pose). Estimation
uses only the images, the rig model, the PTU angles and (optionally) the inclinometer.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from nkauto.api import Build, Fix, Mission
from nkauto.api import camera as cm
from nkauto.api import sim as sim_render
from nkauto_vision.detect import Constellation, Detection, detect_markers
from nkauto_vision.pose import PoseResult, estimate_pose, project_poses

OCS_HEIGHT_M = 0.09


def box_corners_ocs(length=0.25, width=0.16, height=0.085, ocs_h=OCS_HEIGHT_M) -> np.ndarray:
    L, W = length / 2, width / 2
    return np.array([[x, y, z - ocs_h] for x in (-L, L) for y in (-W, W) for z in (0.0, height)])


def predict_image(rig: Any, v_scs: np.ndarray, markers: np.ndarray, margin_px: float = 40.0, body: bool = True
                  ) -> tuple[dict[str, Constellation], dict[str, tuple[int, int, int, int]]]:
    """Predicted marker centroids and a region of interest per camera for a predicted SCS pose
    (around the markers and, with ``body``, the whole rover box)."""
    uv = project_poses(rig, v_scs, markers)[0]
    box = project_poses(rig, v_scs, box_corners_ocs())[0] if body else uv
    expected: dict[str, Constellation] = {}
    roi: dict[str, tuple[int, int, int, int]] = {}
    W, H = rig.image_size
    for ci, cam in enumerate(("left", "right")):
        expected[cam] = {i: (float(uv[ci, i, 0]), float(uv[ci, i, 1])) for i in range(len(markers))}
        pts = np.vstack([uv[ci], box[ci]])
        x0, y0 = np.floor(pts.min(axis=0) - margin_px).astype(int)
        x1, y1 = np.ceil(pts.max(axis=0) + margin_px).astype(int)
        x0, y0, x1, y1 = max(0, x0), max(0, y0), min(W, x1), min(H, y1)
        roi[cam] = (int(x0), int(y0), int(max(0, x1 - x0)), int(max(0, y1 - y0)))
    return expected, roi


class ActiveMarkerPerception:
    """Active markers: flashing-sequence DIA with quality monitoring (perception ``active_marker``)."""

    name = "active_marker"
    kind = "markers"

    def __init__(self, gate_px: float = 8.0, min_snr: float = 5.0, margin_px: float = 40.0,
                 heading_span_deg: float = 12.0, heading_step_deg: float = 3.0, gate_m: float = 0.03):
        self.gate_px, self.min_snr, self.margin_px, self.gate_m = gate_px, min_snr, margin_px, gate_m
        self.span, self.step = heading_span_deg, heading_step_deg

    def measure(self, frames, rig, markers, v_pred: np.ndarray | None = None, up_scs=None) -> Detection:
        expected: dict[str, list[Constellation]] | None = None
        roi: dict[str, tuple[int, int, int, int]] | None = None
        gate = self.gate_px
        if v_pred is not None:
            gate = max(self.gate_px, self.gate_m * rig.f_px / max(0.3, float(np.linalg.norm(v_pred[3:]))))
            margin = gate + 24.0
            centre, roi = predict_image(rig, v_pred, markers, margin, body=False)
            # the prediction's heading is the least certain: try a few headings about the vertical
            up = np.array([0.0, -1.0, 0.0]) if up_scs is None else np.asarray(up_scs, float)
            R0, p0 = cm.vector_to_pose(v_pred)
            K = np.array([[0, -up[2], up[1]], [up[2], 0, -up[0]], [-up[1], up[0], 0]])
            cands: dict[str, list[Constellation]] = {c: [] for c in centre}
            for d in np.radians(np.arange(-self.span, self.span + 1e-9, self.step)):
                Rz = np.eye(3) + math.sin(d) * K + (1 - math.cos(d)) * K @ K
                # rotate about the rover's own vertical axis through its OCS origin
                e, _ = predict_image(rig, cm.pose_to_vector(Rz @ R0, p0), markers, margin, body=False)
                for c in e:
                    cands[c].append(e[c])
            expected = cands
        ph = rig.photometry
        return detect_markers(frames, len(markers), roi, expected, noise_dn=ph.noise_dn,
                              saturation_dn=ph.saturation_dn, gate_px=gate, min_snr=self.min_snr)


@dataclass
class Localisation:
    """Everything one fix produced (SCS pose, world pose, diagnostics)."""

    status: str
    pose: PoseResult | None = None
    detection: Detection | None = None
    world: tuple[float, float, float] | None = None       # footprint x, y, yaw
    world_cov: np.ndarray | None = None                   # 3x3 (x, y, yaw)
    ms: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def as_json(self) -> dict[str, Any]:
        p = self.pose
        out: dict[str, Any] = {"status": self.status}
        if p is not None and p.R is not None and p.p is not None and p.v is not None:  # all set together
            out.update(position_m=[round(float(x), 6) for x in p.p], R=np.round(p.R, 8).tolist(),
                       euler_zxz_deg=[round(math.degrees(a), 5) for a in p.v[:3]],
                       markers_used=list(p.markers_used), residual_px=round(p.residual_px, 4),
                       covariance=None if p.cov is None else p.cov.tolist())
        else:
            out.update(position_m=None, R=None, euler_zxz_deg=None,
                       markers_used=[] if p is None else list(p.markers_used), residual_px=None, covariance=None)
        if self.detection is not None and self.detection.flags:
            out["flags"] = list(self.detection.flags)
        return out


def to_world(R_ws, P_h, v: np.ndarray, ocs_h: float = OCS_HEIGHT_M) -> np.ndarray:
    """SCS pose vector -> world footprint (x, y, yaw)."""
    R, p = cm.vector_to_pose(v)
    Rw = R_ws @ R
    o = R_ws @ p + P_h - Rw[:, 2] * ocs_h
    return np.array([o[0], o[1], math.atan2(Rw[1, 0], Rw[0, 0])])


def world_covariance(R_ws, P_h, v, cov6, ocs_h: float = OCS_HEIGHT_M) -> np.ndarray:
    G = np.zeros((3, 6))
    h = 1e-6
    for i in range(6):
        a, b = v.copy(), v.copy()
        a[i] += h
        b[i] -= h
        d = to_world(R_ws, P_h, a, ocs_h) - to_world(R_ws, P_h, b, ocs_h)
        d[2] = (d[2] + math.pi) % (2 * math.pi) - math.pi
        G[:, i] = d / (2 * h)
    return G @ cov6 @ G.T


class StereoPoseEstimator:
    """Localisation from one sequence: perception -> stereo pose -> plausibility."""

    def __init__(self, perception: Any = None, sigma_px: float = 0.3, use_inclinometer: bool = True,
                 inclinometer_sigma_deg: float = 0.2, jacobian: str = "numeric", max_jump_m: float = 0.3):
        self.perception: Any = perception or ActiveMarkerPerception()  # measures markers, or (kind "pose") localises
        self.sigma_px, self.use_incl = sigma_px, use_inclinometer
        self.incl_sigma = math.radians(inclinometer_sigma_deg)
        self.jacobian, self.max_jump_m = jacobian, max_jump_m

    def localise(self, frames, rig, markers, *, v_pred=None, gravity=None, R_ws=None, P_h=None) -> Localisation:
        """``gravity``: dict(up_scs, roll, pitch) from the inclinometer and the PTU, or None."""
        markers = np.asarray(markers, float)
        t0 = time.perf_counter()
        if getattr(self.perception, "kind", "markers") == "pose":
            return self.perception.localise(frames, rig, markers, v_pred=v_pred, gravity=gravity,
                                            R_ws=R_ws, P_h=P_h, sigma_px=self.sigma_px)
        det = self.perception.measure(frames, rig, markers, v_pred,
                                      None if gravity is None else gravity["up_scs"])
        t1 = time.perf_counter()
        prior = None
        up = None
        if gravity is not None:
            up = np.asarray(gravity["up_scs"], float)
            if self.use_incl:
                g = cm.rot_x(-gravity["roll"]) @ cm.rot_y(-gravity["pitch"]) @ np.array([0.0, 0.0, 1.0])
                prior = (up, g, self.sigma_px / self.incl_sigma)
        pose = estimate_pose(rig, markers, det.centroids, sigma_px=self.sigma_px, prior=prior,
                             jacobian=self.jacobian, up_world_scs=up)
        t2 = time.perf_counter()
        loc = Localisation(pose.status, pose, det, ms={"detect": (t1 - t0) * 1e3, "pose": (t2 - t1) * 1e3})
        if det.flags:
            loc.status = "flagged: " + "; ".join(det.flags) + ("" if pose.ok else f"; {pose.status}")
        elif pose.ok and v_pred is not None and np.linalg.norm(pose.p - v_pred[3:]) > self.max_jump_m:
            loc.status = f"implausible: {np.linalg.norm(pose.p - v_pred[3:]):.2f} m from the prediction"
        if R_ws is not None and pose.v is not None:
            loc.world = tuple(to_world(R_ws, P_h, pose.v))
            if pose.cov is not None:
                loc.world_cov = world_covariance(R_ws, P_h, pose.v, pose.cov)
        return loc


class StereoPoseLocaliser:
    """The ``stereo_pose`` localiser: ``fix(rover, t_s) -> Fix`` in missions (see the module doc),
    ``localise_sequence`` on a recorded sequence (``nkauto localise``, no mission needed)."""

    def __init__(self, build: Build):
        mission, options = build.mission, dict(build.options)
        self.mission, self.rng = mission, build.rng
        self.options = options
        self.rig = cm.stereo_rig()
        if options.get("noise_dn") is not None:
            self.rig = cm.with_noise(self.rig, options["noise_dn"])
        self.markers = cm.default_markers()
        perception = options.get("perception") or (mission.plugins.get("perception") if mission else None) \
            or "active_marker"
        from nkauto_vision import make_perception
        self.estimator = StereoPoseEstimator(make_perception(perception, options),
                                             use_inclinometer=options.get("inclinometer", True))
        self.fallback = None
        if options.get("fallback_passive", False) and self.estimator.perception.name != "passive_feature":
            self.fallback = StereoPoseEstimator(make_perception("passive_feature", options),
                                                use_inclinometer=options.get("inclinometer", True))
        self.ptu = cm.PTU()
        self.follow = options.get("follow_ptu", True)
        self.fixes = 0
        self.ms: list[float] = []
        if mission is None:
            return
        w = mission.world
        self.head_h = w.imaging_head_height_m
        self.lander = w.lander.position_m
        r = w.rover
        self.pred = [r.start_position_m[0], r.start_position_m[1], r.start_heading_rad]
        self.scene: sim_render.SceneRenderer | None = None
        self.max_range = self.rig.marker_range_m(options.get("min_snr", 2.0))

    def localise_sequence(self, seq: Any, perception: Any, *, inclinometer: bool = True) -> Localisation:
        """The pose (Imaging Head frame, SCS) from a recorded sequence (:class:`nkauto.api.camera.SeqData`)."""
        est = StereoPoseEstimator(perception, use_inclinometer=inclinometer)
        return est.localise(seq.frames, seq.rig, seq.markers, v_pred=seq.extra.get("v_pred"), gravity=seq.gravity)

    def _scene(self, rover: Any, mission: Mission) -> sim_render.SceneRenderer:
        if self.scene is None:
            world = getattr(rover, "world", None)
            if world is None:
                raise RuntimeError("stereo_pose renders its images from the simulated world; this rover has none")
            hm = world.heightmap
            rocks = [(r.polygon_m, r.height_m) for r in mission.world.rocks]
            self.scene = sim_render.SceneRenderer(hm.heights, hm.resolution_m, hm.origin_m, rocks, seed=mission.seed)
            self.P_h = np.array([self.lander[0], self.lander[1],
                                 self.scene.ground_height(*self.lander) + self.head_h])
        return self.scene

    def fix(self, rover: Any, t_s: float) -> Fix:
        if self.mission is None:
            raise RuntimeError("stereo_pose was made without a mission: it can only localise sequences")
        t0 = time.perf_counter()
        scene = self._scene(rover, self.mission)
        x, y, yaw = self.pred
        roll, pitch = rover.inclinometer()
        pred_body = cm.RoverBody(x, y, scene.ground_height(x, y), roll, pitch, yaw)
        dist = float(np.linalg.norm(pred_body.ocs_origin_world - self.P_h))
        estimator = self.estimator
        if dist > self.max_range and estimator.perception.name == "active_marker":
            if self.fallback is None:
                return Fix(t_s, ok=False, source="stereo_pose",
                           status=f"beyond the active-marker range ({dist:.1f} m > {self.max_range:.1f} m): "
                                  f"switch to passive features or reconfigure")
            estimator = self.fallback
        if self.follow:  # PTU follow-up: the predicted rover on the boresight, mid stereo range
            rover.set_ptu(*self.ptu.point_at(self.P_h, pred_body.ocs_origin_world))
        pan, tilt = rover.ptu
        R_ws = self.ptu.R_world_scs(pan, tilt)
        v_pred = cm.pose_to_vector(R_ws.T @ pred_body.R_world, R_ws.T @ (pred_body.ocs_origin_world - self.P_h))
        am = estimator.perception.name == "active_marker"
        gate = 0.03 * self.rig.f_px / max(0.3, float(np.linalg.norm(v_pred[3:])))
        _, roi = predict_image(self.rig, v_pred, self.markers, margin_px=gate + 40.0 if am else 60.0, body=not am)
        truth = rover.ground_truth()
        body = cm.RoverBody(truth.x, truth.y, truth.z, truth.roll, truth.pitch, truth.yaw)
        for i in range(len(self.markers)):  # the flashing sequence, as the hardware would run it
            rover.set_led(i, False)
        frames = sim_render.render_sequence(scene, self.rig, R_ws, self.P_h, body, self.rng, windows=roi)
        gravity = {"up_scs": R_ws.T @ np.array([0.0, 0.0, 1.0]), "roll": roll, "pitch": pitch}
        loc = estimator.localise(frames, self.rig, self.markers, v_pred=v_pred, gravity=gravity,
                                 R_ws=R_ws, P_h=self.P_h)
        if not loc.ok and self.fallback is not None and estimator is not self.fallback:
            first = loc.status
            if am:  # the AM ROI is too small for the silhouette: render the rover's
                _, roi = predict_image(self.rig, v_pred, self.markers, margin_px=60.0, body=True)
                frames = sim_render.render_sequence(scene, self.rig, R_ws, self.P_h, body, self.rng, windows=roi,
                                                    n_leds=0)
            estimator = self.fallback
            loc = estimator.localise(frames, self.rig, self.markers, v_pred=v_pred, gravity=gravity,
                                     R_ws=R_ws, P_h=self.P_h)
            if not loc.ok:
                loc.status = f"{first}; passive features: {loc.status}"
        self.fixes += 1
        self.ms.append((time.perf_counter() - t0) * 1e3)
        src = f"stereo_pose/{estimator.perception.name}"
        if not loc.ok or loc.world is None:
            return Fix(t_s, ok=False, status=loc.status, source=src)
        self.pred = list(loc.world)
        return Fix(t_s, loc.world[0], loc.world[1], loc.world[2], covariance=loc.world_cov, source=src)
