"""The ``stereo_pose`` localiser and the ``active_marker`` perception built on the pure
functions of :mod:`.detect`, :mod:`.pose`, :mod:`.passive` and :mod:`.policy`.

The localiser works like the seed's lander software: it predicts where the rover is, chooses a
localisation mode for that range (:class:`~.policy.RangePolicy`), points the PTU at the prediction
with the head model it believes in (the calibration ``nkauto calibrate`` made, or the nominal head),
asks the Imaging Head for the frames (``ImagingHead.capture_sequence`` of the rover interface: the
simulated head renders them, taking their time), and estimates the pose from the pixels, the head
model, the PTU angles and the inclinometer. It never reads the simulator's truth.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from nkauto.api import Build, CaptureRequest, Fix, HeadModel, ImagingHead, Mission, RoverInterface, UserError
from nkauto.api import camera as cm
from nkauto_vision.accuracy import StereoAccuracy
from nkauto_vision.baseline import estimate_baseline_scale, with_baseline_scale
from nkauto_vision.detect import Constellation, Detection, detect_markers
from nkauto_vision.policy import RangePolicy
from nkauto_vision.pose import PoseResult, estimate_pose, project_poses

OCS_HEIGHT_M = 0.09
#: 1 sigma of a calibrated head's vergence error, rad: calibrations from 1024 px panoramas came
#: out 0.058-0.099 mrad off the true heads (docs/calibration.md); the option vergence_sigma_mrad
VERGENCE_SIGMA_RAD = 1e-4
#: how far round the dead-reckoned prediction the markers are searched for: a base, plus a share
#: of the distance driven and of the turn commanded since the last good fix (skid on turns makes
#: the real turn differ from the commanded one by up to half, slip the distance by ~10 %)
SEARCH_BASE_M, SEARCH_PER_M, SEARCH_LEVER_M = 0.03, 0.1, 0.15
SEARCH_BASE_RAD, SEARCH_PER_RAD = math.radians(12.0), 0.5
#: how long the rover drives on dead reckoning after a stacked fix (which it stood for), s
STACKED_INTERVAL_S = 10.0
#: a search window wider than this (m) is searched with the rover standing
STAND_TO_SEARCH_M = 0.06
#: the baseline measurement (docs/vision.md): only this near (m), from this many stacked
#: sequences of the standing rover; refused when less certain or larger than these
BASELINE_MAX_RANGE_M, BASELINE_SEQUENCES = 3.0, 4
BASELINE_MAX_SIGMA, BASELINE_MAX_CHANGE = 0.002, 0.03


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


#: a heading this uncertain (deg either way) is no longer searched as shifted constellations
MAX_HEADING_SPAN_DEG = 45.0


def gate_m_px(rig: Any, v_pred: np.ndarray, gate_m: float) -> float:
    """``gate_m`` (m) in pixels at the predicted range."""
    return gate_m * rig.f_px / max(0.3, float(np.linalg.norm(v_pred[3:])))


class ActiveMarkerPerception:
    """Active markers: flashing-sequence DIA with quality monitoring (perception ``active_marker``)."""

    name = "active_marker"
    kind = "markers"

    def __init__(self, gate_px: float = 8.0, min_snr: float = 5.0, margin_px: float = 40.0,
                 heading_span_deg: float = 12.0, heading_step_deg: float = 3.0, gate_m: float = 0.03):
        self.gate_px, self.min_snr, self.margin_px, self.gate_m = gate_px, min_snr, margin_px, gate_m
        self.span, self.step = heading_span_deg, heading_step_deg

    def measure(self, frames, rig, markers, v_pred: np.ndarray | None = None, up_scs=None, *,
                gate_m: float | None = None, heading_span_deg: float | None = None) -> Detection:
        """Marker centroids; ``gate_m`` and ``heading_span_deg`` widen the search round the
        prediction when it is less certain than usual (the localiser's dead reckoning)."""
        expected: dict[str, list[Constellation]] | None = None
        roi: dict[str, tuple[int, int, int, int]] | None = None
        gate = self.gate_px
        span = max(self.span, heading_span_deg or 0.0)
        if v_pred is not None and span > MAX_HEADING_SPAN_DEG:
            # the heading is unknown (a long turn without fixes): no constellation to shift; each
            # LED's spot is searched on its own in a window round the predicted place that holds
            # the rover at any heading
            _, roi = predict_image(rig, v_pred, markers, self.margin_px + gate_m_px(rig, v_pred, gate_m or 0.0),
                                   body=True)
            ph = rig.photometry
            spot = rig.spot_sigma_px(float(np.linalg.norm(v_pred[3:])))
            return detect_markers(frames, len(markers), roi, None, noise_dn=ph.noise_dn,
                                  saturation_dn=ph.saturation_dn, min_snr=self.min_snr, spot_sigma_px=spot)
        if v_pred is not None:
            gate_m = max(self.gate_m, gate_m or 0.0)
            gate = max(self.gate_px, gate_m_px(rig, v_pred, gate_m))
            margin = gate + 24.0
            centre, roi = predict_image(rig, v_pred, markers, margin, body=False)
            # the prediction's heading is the least certain: try a few headings about the vertical
            up = np.array([0.0, -1.0, 0.0]) if up_scs is None else np.asarray(up_scs, float)
            R0, p0 = cm.vector_to_pose(v_pred)
            K = np.array([[0, -up[2], up[1]], [up[2], 0, -up[0]], [-up[1], up[0], 0]])
            step = self.step * max(1.0, span / self.span / 2.0)  # a wide search: coarser headings, wider gate
            # rotate about the rover's own vertical axis through its OCS origin; all headings at once
            V = np.array([cm.pose_to_vector((np.eye(3) + math.sin(d) * K + (1 - math.cos(d)) * K @ K) @ R0, p0)
                          for d in np.radians(np.arange(-span, span + 1e-9, step))])
            uv = project_poses(rig, V, markers)                      # (headings, 2 cameras, LEDs, 2)
            expected = {cam: [{i: (float(u), float(v)) for i, (u, v) in enumerate(h[ci].tolist())} for h in uv]
                        for ci, cam in enumerate(centre)}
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
        if p is not None and p.detail:
            out["detail"] = p.detail
        if self.detection is not None and self.detection.flags:
            out["flags"] = list(self.detection.flags)
        if self.detection is not None and self.detection.notes:
            out["notes"] = list(self.detection.notes)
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

    def localise(self, frames, rig, markers, *, v_pred=None, gravity=None, R_ws=None, P_h=None,
                 search: dict[str, float] | None = None,
                 occluders: dict[str, list[np.ndarray]] | None = None,
                 track: tuple[float, float] | None = None) -> Localisation:
        """``gravity``: dict(up_scs, roll, pitch) from the inclinometer and the PTU, or None;
        ``search``: a wider search round the prediction (``gate_m``, ``heading_span_deg``);
        ``occluders``: image polygons of known rocks in front of the rover (passive features);
        ``track``: (m, deg), the passive search may refine from a close prediction first
        (:class:`.passive_search.SearchOptions`)."""
        markers = np.asarray(markers, float)
        t0 = time.perf_counter()
        if getattr(self.perception, "kind", "markers") == "pose":
            err = passive_prediction_error(search)
            return self.perception.localise(frames, rig, markers, v_pred=v_pred, gravity=gravity,
                                            R_ws=R_ws, P_h=P_h, sigma_px=self.sigma_px,
                                            pred_error_m=err[0], pred_error_deg=err[1], occluders=occluders,
                                            prior=passive_prior(search), track=track)
        widen = search if search and isinstance(self.perception, ActiveMarkerPerception) else {}
        det = self.perception.measure(frames, rig, markers, v_pred,
                                      None if gravity is None else gravity["up_scs"], **widen)
        t1 = time.perf_counter()
        prior = None
        up = None
        if gravity is not None:
            up = np.asarray(gravity["up_scs"], float)
            if self.use_incl:
                g = cm.rot_x(-gravity["roll"]) @ cm.rot_y(-gravity["pitch"]) @ np.array([0.0, 0.0, 1.0])
                prior = (up, g, self.sigma_px / self.incl_sigma)
        pose = estimate_pose(rig, markers, det.centroids, sigma_px=self.sigma_px, prior=prior,
                             jacobian=self.jacobian, up_world_scs=up, v_pred=v_pred)
        t2 = time.perf_counter()
        loc = Localisation(pose.status, pose, det, ms={"detect": (t1 - t0) * 1e3, "pose": (t2 - t1) * 1e3})
        if det.flags:
            loc.status = "flagged: " + "; ".join(det.flags) + ("" if pose.ok else f"; {pose.status}")
        elif pose.ok and v_pred is not None and np.linalg.norm(pose.p - v_pred[3:]) > max(
                self.max_jump_m, 3.0 * (search or {}).get("gate_m", 0.0)):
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
        self.markers = cm.default_markers()
        self.rig, self.ptu, head_note = believed_head(options, mission)
        self.notes: list[str] = [head_note]   # the run records each as a "localisation" event
        # the baseline from the markers: once, at the first active-marker fix near enough
        self.baseline_pending = bool(options.get("baseline_from_markers", True))
        perception = options.get("perception") or (mission.plugins.get("perception") if mission else None) \
            or "active_marker"
        from nkauto_vision import make_perception
        incl = options.get("inclinometer", True)
        self.estimator = StereoPoseEstimator(make_perception(perception, options), use_inclinometer=incl)
        self.passive = (self.estimator if self.estimator.perception.name == "passive_feature"
                        else StereoPoseEstimator(make_perception("passive_feature", options), use_inclinometer=incl))
        self.policy = RangePolicy(self.rig, min_snr=options.get("min_snr") or 3.0,
                                  max_sequences=options.get("max_sequences") or 16,
                                  passive_only=self.estimator.perception.name == "passive_feature")
        self.follow = options.get("follow_ptu", True)
        deadband = options.get("ptu_deadband_deg")   # (the option's spec gives it in SI: radians)
        self.ptu_deadband_rad = PTU_DEADBAND_RAD if deadband is None else float(deadband)
        self.exposure_s = options.get("exposure_s") or CaptureRequest.exposure_s
        self.readout_s = options.get("readout_s") or CaptureRequest.readout_s
        self.stacked_interval_s = float(options.get("stacked_interval_s", STACKED_INTERVAL_S))
        # (the option's spec gives it in SI: radians)
        vergence = options.get("vergence_sigma_mrad")
        self.vergence_sigma_rad = VERGENCE_SIGMA_RAD if vergence is None else float(vergence)
        self.fixes = 0
        self.ms: list[float] = []
        self.modes: list[str] = []
        # passive tracking: refine from the last fix when it is close (``passive_tracking``)
        self.tracking = bool(options.get("passive_tracking", True))
        self.last_fix_confirmed = False   # the last fix was good and agreed with its own prediction
        self.tracked_in_row = 0   # passive fixes in a row that came from the tracking refinement
        if mission is None:
            return
        w = mission.world
        lx, ly = w.lander.position_m
        self.P_h = np.array([lx, ly, w.terrain.height_at(lx, ly) + w.imaging_head_height_m])
        r = w.rover
        self.pred = [r.start_position_m[0], r.start_position_m[1], r.start_heading_rad]
        self.t_pred = 0.0
        self.travel_m = self.turn_rad = 0.0   # dead-reckoned since the last good fix
        self.odometry_at_pred: Any = None     # the rover's odometry when ``pred`` was made
        self.search: dict[str, float] = {}
        self.track_separation_m = r.width_m - r.track_width_m
        self.rocks = rock_prisms(w)   # the mission's rocks, for the passive fit's occluders
        #: their outlines, kept for one pointing and head (:meth:`_occluders`)
        self._rock_outlines: tuple[bytes, dict[int, list[tuple[str, np.ndarray]]]] = (b"", {})
        self.yaw_var = YAW_START_SIGMA_RAD ** 2   # of the prediction's yaw (the fused yaw, below)
        self.yaw_outliers = 0                     # fixes in a row whose yaw the gate refused

    def head_model(self) -> HeadModel:
        """The head the fixes are made through (:class:`nkauto.api.KnowsHeadModel`): the rig (its
        baseline as measured from the markers, once that is done), the PTU, the SCS origin."""
        if getattr(self, "P_h", None) is None:
            raise UserError("stereo_pose: no head model without a mission (the head's position)")
        return HeadModel(self.rig, self.ptu, self.P_h)

    def localisation_model(self) -> StereoAccuracy:
        """The expected fix error by range (:mod:`.accuracy`), for the ground's cost map."""
        return StereoAccuracy.of(self.rig, self.policy)

    def localise_sequence(self, seq: Any, perception: Any, *, inclinometer: bool = True) -> Localisation:
        """The pose (Imaging Head frame, SCS) from a recorded sequence (:class:`nkauto.api.camera.SeqData`)."""
        est = StereoPoseEstimator(perception, use_inclinometer=inclinometer)
        return est.localise(seq.frames, seq.rig, seq.markers, v_pred=seq.extra.get("v_pred"), gravity=seq.gravity)

    def _predict(self, rover: Any, t_s: float) -> tuple[float, float, float]:
        """The last good fix carried forward by the rover's track odometry since (dead reckoning,
        for the PTU and the search window), or by its present track command where it reports
        no odometry; grows :attr:`search` with the distance and the turn dead-reckoned, since
        tracks slip and skid."""
        x, y, yaw = self.pred
        odometry = rover.odometry() if callable(getattr(rover, "odometry", None)) else None
        if odometry is not None:
            # (the odometry starts at zero with the rover interface, at the mission's start pose)
            before = self.odometry_at_pred or type(odometry)()
            dx, dy, dyaw = odometry.moved_since(before, yaw)
            x, y, yaw = x + dx, y + dy, yaw + dyaw
            d_travel, d_turn = odometry.distance_m - before.distance_m, odometry.turn_rad - before.turn_rad
        else:
            dt = max(0.0, t_s - self.t_pred)
            left, right = getattr(rover, "command", (0.0, 0.0))
            v, w = 0.5 * (left + right), (right - left) / max(self.track_separation_m, 1e-3)
            if dt > 0 and abs(v) + abs(w) > 0:
                yaw_mid = yaw + 0.5 * w * dt
                x, y, yaw = x + v * dt * math.cos(yaw_mid), y + v * dt * math.sin(yaw_mid), yaw + w * dt
            d_travel, d_turn = abs(v) * dt, abs(w) * dt
        self.travel_m += d_travel
        self.turn_rad += d_turn
        self.yaw_var += YAW_DR_VAR_PER_M * abs(d_travel) + (YAW_DR_PER_RAD * d_turn) ** 2
        self.odometry_at_pred = odometry
        self.t_pred, self.pred = t_s, [x, y, yaw]
        self.search = {"gate_m": SEARCH_BASE_M + SEARCH_PER_M * self.travel_m + SEARCH_LEVER_M * self.turn_rad,
                       "heading_span_deg": math.degrees(SEARCH_BASE_RAD + SEARCH_PER_RAD * self.turn_rad)}
        return x, y, yaw

    def fix(self, rover: RoverInterface, t_s: float) -> Fix:
        if self.mission is None:
            raise RuntimeError("stereo_pose was made without a mission: it can only localise sequences")
        if not isinstance(rover, ImagingHead):
            return Fix(t_s, ok=False, source="stereo_pose",
                       status="this rover interface has no Imaging Head to capture images with")
        t0 = time.perf_counter()
        x, y, yaw = self._predict(rover, t_s)
        roll, pitch = rover.inclinometer()
        ground = self.mission.world.terrain.height_at(x, y)
        pred_body = cm.RoverBody(x, y, ground, roll, pitch, yaw)
        dist = float(np.linalg.norm(pred_body.ocs_origin_world - self.P_h))
        mode = self.policy.choose(dist)
        if self.follow:  # PTU follow-up with the head model: the predicted rover mid stereo range
            want = self.ptu.point_at(self.P_h, pred_body.ocs_origin_world)
            if self.repoint(getattr(rover, "ptu", None), want):
                rover.set_ptu(*want)
        R_ws = self.ptu.R_world_scs(*rover.ptu)
        v_pred = cm.pose_to_vector(R_ws.T @ pred_body.R_world, R_ws.T @ (pred_body.ocs_origin_world - self.P_h))
        passive = mode.name == "passive"
        estimator = self.passive if passive else self.estimator
        if passive:
            # the silhouette search needs the whole rover and the prediction's uncertainty around it
            _, roi = predict_image(self.rig, v_pred, self.markers, margin_px=self._search_margin_px(dist), body=True)
            request = CaptureRequest(leds=((),), windows=roi, exposure_s=self.exposure_s, readout_s=self.readout_s)
        else:
            gate = gate_m_px(self.rig, v_pred, self.search["gate_m"])
            # a stacked capture reads out the whole rover too: its reference frames are the
            # passive fallback's images should the markers fail
            stacked = mode.name == "am_stacked"
            _, roi = predict_image(self.rig, v_pred, self.markers, body=stacked,
                                   margin_px=max(gate + 40.0, self._search_margin_px(dist)) if stacked else gate + 40.0)
            measure_baseline = self.baseline_pending and dist <= BASELINE_MAX_RANGE_M
            repeats = max(mode.sequences, BASELINE_SEQUENCES) if measure_baseline else mode.sequences
            if mode.name == "am_stacked" or measure_baseline or self.search["gate_m"] > STAND_TO_SEARCH_M:
                # the off-line maximum-precision fix, or a wide search for a rover not seen for a
                # while: the rover stands while the images are taken (a driving rover's edges
                # light up the difference images, and a wide gate would take them for markers)
                rover.stop()
            request = CaptureRequest(repeats=repeats, windows=roi, exposure_s=self.exposure_s,
                                     readout_s=self.readout_s)
        seq = rover.capture_sequence(request)
        R_ws = self.ptu.R_world_scs(*seq.ptu_rad)
        gravity = {"up_scs": R_ws.T @ np.array([0.0, 0.0, 1.0]), "roll": roll, "pitch": pitch}
        track = self._track_bound()
        if passive:
            loc = self._passive_fix(seq.frames, v_pred, gravity, R_ws, pred_body, track)
        else:
            loc = estimator.localise(seq.frames, self.rig, self.markers, v_pred=v_pred, gravity=gravity,
                                     R_ws=R_ws, P_h=self.P_h, search=self.search)
        if not passive and self.baseline_pending and dist <= BASELINE_MAX_RANGE_M and self._measure_baseline(loc):
            loc = estimator.localise(seq.frames, self.rig, self.markers, v_pred=v_pred, gravity=gravity,
                                     R_ws=R_ws, P_h=self.P_h, search=self.search)
        self.policy.report(mode, loc.ok and loc.world is not None)
        used, status = mode.name, "ok"
        if mode.name == "am_stacked" and not (loc.ok and loc.world is not None):
            # the markers failed on a standing rover: passive features on the same capture's
            # reference frames, at no extra capture time
            alt = self._passive_fix([f for f in seq.frames if not f.leds_on], v_pred, gravity, R_ws, pred_body, track)
            if alt.ok and alt.world is not None:
                status = f"ok (passive features on the stacked capture; markers: {loc.status})"
                used, estimator, loc = "passive", self.passive, alt
        self.fixes += 1
        self.modes.append(used)
        was_tracked = bool(loc.pose is not None and loc.pose.info.get("tracked"))
        self.tracked_in_row = self.tracked_in_row + 1 if was_tracked else 0
        self.last_fix_confirmed = loc.ok and loc.world is not None and self._agrees(loc.world, (x, y, yaw))
        self.ms.append((time.perf_counter() - t0) * 1e3)
        t_fix = 0.5 * (seq.t_start_s + seq.t_end_s)  # the images' mid time: a driving rover's average pose
        src = f"stereo_pose/{estimator.perception.name}"
        if not loc.ok or loc.world is None or loc.pose is None or loc.pose.v is None:
            return Fix(t_fix, ok=False, status=f"{mode.name}: {loc.status}", source=src, mode=mode.name)
        self.pred, self.t_pred = [loc.world[0], loc.world[1], self._fused_yaw(loc, yaw)], t_fix
        self.travel_m = self.turn_rad = 0.0
        z, fix_roll, fix_pitch = attitude_in_world(R_ws, self.P_h, loc.pose.v)
        # a stacked fix stops the rover: it then drives a while on dead reckoning (the run's)
        wait = self.stacked_interval_s if mode.name == "am_stacked" else 0.0
        return Fix(t_fix, loc.world[0], loc.world[1], loc.world[2], covariance=loc.world_cov, source=src,
                   z=z, roll=fix_roll, pitch=fix_pitch, mode=used, next_fix_s=wait, status=status,
                   systematic_m=self.calibration_error_m(dist))

    def _fused_yaw(self, loc: Localisation, yaw_dr: float) -> float:
        """The yaw the next prediction starts from: the fix's yaw weighed against the dead-reckoned
        one by their variances (the fix's inflated by :data:`YAW_FIX_VAR_INFLATION`), a fix whose yaw
        is more than 3 sigma off refused (a half-hidden rover, a silhouette's near-mirror yaw),
        until :data:`YAW_OUTLIERS_TO_RESET` in a row say otherwise (a turn the odometry missed).
        The passive silhouette's yaw is weak at range: without this, each fix's yaw became the next
        search's centre, and the yaw walked tens of degrees while the rover reversed straight. The
        fix itself reports its own yaw; only the search and the PTU start from this."""
        assert loc.world is not None
        var_f = (float(loc.world_cov[2, 2]) if loc.world_cov is not None else math.radians(5.0) ** 2) \
            * YAW_FIX_VAR_INFLATION
        innovation = math.remainder(loc.world[2] - yaw_dr, 2 * math.pi)
        if innovation ** 2 > 9.0 * (self.yaw_var + var_f):
            self.yaw_outliers += 1
            if self.yaw_outliers < YAW_OUTLIERS_TO_RESET:
                return yaw_dr
            self.yaw_outliers, self.yaw_var = 0, var_f
            return float(loc.world[2])
        self.yaw_outliers = 0
        gain = self.yaw_var / (self.yaw_var + var_f)
        self.yaw_var *= 1.0 - gain
        return yaw_dr + gain * innovation

    def repoint(self, now: tuple[float, float] | None, want: tuple[float, float]) -> bool:
        """Whether the PTU moves from its pointing ``now`` (pan, tilt; None: unknown) to ``want``:
        only when one axis is off by more than the dead band (``ptu_deadband_deg``)."""
        if now is None:
            return True
        return max(abs(math.remainder(want[0] - now[0], 2 * math.pi)), abs(want[1] - now[1])) > self.ptu_deadband_rad

    def _agrees(self, fix: tuple[float, float, float], pred: tuple[float, float, float]) -> bool:
        """Whether a fix lies where its prediction said, within what tracking would keep (half
        its yaw): a fix that moved the estimate further (a jump, a turn the odometry did not see,
        a half-hidden rover) is no prediction to track from."""
        bound = passive_track_bound(self.search)
        if bound is None:
            return False
        dyaw = abs(math.remainder(fix[2] - pred[2], 2 * math.pi))
        return math.hypot(fix[0] - pred[0], fix[1] - pred[1]) <= bound[0] and dyaw <= math.radians(bound[1]) / 2

    def _track_bound(self) -> tuple[float, float] | None:
        """:func:`passive_track_bound` of the present search window, after a good fix that agreed
        with its prediction (:meth:`_agrees`) and with a full search at least every
        :data:`TRACK_FULL_EVERY` passive fixes (a fit that locked onto a wrong basin does not stay
        there); None: the full search."""
        if not (self.tracking and self.last_fix_confirmed) or self.tracked_in_row >= TRACK_FULL_EVERY:
            return None
        return passive_track_bound(self.search)

    def calibration_error_m(self, range_m: float) -> float:
        """1 sigma of the error along the line of sight that every fix at ``range_m`` shares:
        the believed head's vergence error (``vergence_sigma_mrad``; terrain images fix the
        vergence least well, docs/calibration.md) moves a triangulated point by r^2 sigma / b."""
        b = float(np.linalg.norm(self.rig.left.centre_scs - self.rig.right.centre_scs))
        return range_m * range_m * self.vergence_sigma_rad / max(b, 1e-6)

    def _measure_baseline(self, loc: Localisation) -> bool:
        """Scale the believed head's baseline to what the markers of a standing, near rover
        say (:mod:`.baseline`); True when the head changed. Tried once: a poor measurement
        leaves the head as it was and says so."""
        self.baseline_pending = False
        if loc.detection is None or loc.pose is None or loc.pose.v is None or not loc.ok:
            self.notes.append(f"baseline not measured from the markers: the first near fix failed ({loc.status})")
            return False
        res = estimate_baseline_scale(self.rig, self.markers, loc.detection.centroids, loc.pose.v)
        if res is None or res.sigma > BASELINE_MAX_SIGMA or abs(res.scale - 1.0) > BASELINE_MAX_CHANGE:
            why = "too few markers in both cameras" if res is None else \
                f"scale {res.scale:.5f} +- {res.sigma:.5f} is not credible"
            self.notes.append(f"baseline not measured from the markers: {why}; the head is left as it was")
            return False
        self.rig = with_baseline_scale(self.rig, res.scale)
        self.policy.rig = self.rig
        b = float(np.linalg.norm(self.rig.left.centre_scs - self.rig.right.centre_scs))
        self.notes.append(f"baseline measured from the markers: x{res.scale:.5f} (+- {res.sigma:.5f}), "
                          f"now {b * 1e3:.2f} mm, from {res.markers} markers in both cameras")
        return True

    def _passive_fix(self, frames: list[Any], v_pred: np.ndarray, gravity: dict, R_ws: np.ndarray, pred_body: Any,
                     track: tuple[float, float] | None) -> Localisation:
        """Passive features on ``frames``, the known rocks in front of the rover left out of the
        fit; refused without a fit when they hide more than :data:`MAX_HIDDEN_SHARE` of the
        predicted rover in both cameras (what is left of it does not fix a pose: at 13 m a rock
        hiding four fifths of the rover gave a fit 12 cm and 27 deg off that passed every check)."""
        occluders = self._occluders(R_ws, pred_body)
        hidden = hidden_share(self.rig, v_pred, occluders)
        if hidden and min(hidden.values()) > MAX_HIDDEN_SHARE:
            return Localisation("hidden: " + ", ".join(f"{100 * v:.0f} % of the rover behind known rocks in the {c}"
                                                       f" image" for c, v in hidden.items()))
        return self.passive.localise(frames, self.rig, self.markers, v_pred=v_pred, gravity=gravity, R_ws=R_ws,
                                     P_h=self.P_h, search=self.search, occluders=occluders, track=track)

    def _occluders(self, R_ws: np.ndarray, body: Any) -> dict[str, list[np.ndarray]]:
        """Per camera, the image outlines of the mission's rocks that stand between the Imaging
        Head and the predicted rover (within the search's reach of the line of sight): the
        passive fit leaves their pixels out. The rocks are the terrain model's, not the images'."""
        out: dict[str, list[np.ndarray]] = {"left": [], "right": []}
        centres, radii, prisms = self.rocks
        los = (body.ocs_origin_world - self.P_h)[:2]
        reach = passive_prediction_error(self.search)[0] + 0.5
        rel = centres - self.P_h[:2]
        along = rel @ los / max(float(los @ los), 1e-9)
        off = np.linalg.norm(rel - along[:, None] * los[None, :], axis=1)
        # the outlines depend on the pointing and the head only: kept while both hold (the PTU's dead band)
        key = b"".join(np.ascontiguousarray(a, float).tobytes() for a in (
            R_ws, self.P_h, *(getattr(c, f) for c in (self.rig.left, self.rig.right) for f in ("K", "dist", "R", "t"))))
        if self._rock_outlines[0] != key:
            self._rock_outlines = (key, {})
        kept = self._rock_outlines[1]
        # in front of the rover (not behind the head, not beyond it) and near the line of sight
        for k in np.flatnonzero((along > 0.0) & (along < 1.0) & (off <= reach + radii)).tolist():
            if k not in kept:
                kept[k] = self._rock_outline(R_ws, prisms[k])
            for name, image_outline in kept[k]:
                out[name].append(image_outline)
        return out

    def _rock_outline(self, R_ws: np.ndarray, prism: np.ndarray) -> list[tuple[str, np.ndarray]]:
        """(camera, image outline) of a rock prism in each camera it stands wholly in front of."""
        scs = (prism - self.P_h) @ R_ws   # world -> SCS (R_ws maps SCS to world)
        out = []
        for name, cam in (("left", self.rig.left), ("right", self.rig.right)):
            Xc = cam.to_camera(scs)
            if np.any(Xc[:, 2] <= 0.05):
                continue   # (partly) behind the camera: not in front of the rover
            image_outline = cam.project_outline(Xc)
            if image_outline is not None:
                out.append((name, image_outline))
        return out

    def _search_margin_px(self, dist: float) -> float:
        """How far round the predicted silhouette the passive search looks: the prediction's
        position error (:func:`passive_prediction_error`) at this range, at least 40 px."""
        err_m = passive_prediction_error(self.search)[0]
        return max(40.0, 1.5 * err_m * self.rig.f_px / max(dist, 0.5))


#: the prediction's yaw (:meth:`StereoPoseLocaliser._fused_yaw`): 1 sigma at the start (the mission's
#: start heading), its growth by dead reckoning (variance per metre driven, sigma per radian
#: turned: track slip and skid), the factor on a fix's own yaw variance (the passive fit's is
#: over-confident, bench localisation's |yaw|/sigma), and the refused fixes in a row that reset it
YAW_START_SIGMA_RAD = math.radians(2.0)
YAW_DR_VAR_PER_M = math.radians(1.0) ** 2
YAW_DR_PER_RAD = 0.1
YAW_FIX_VAR_INFLATION = 2.5
YAW_OUTLIERS_TO_RESET = 3

#: the PTU follows the predicted rover only when it is further than this off the pointing (pan or
#: tilt): a held pointing keeps the head's pose, and the simulator's terrain tiles, for many fixes
PTU_DEADBAND_RAD = math.radians(2.0)

#: a passive fix is refused without a fit when known rocks hide more than this share of the
#: predicted rover in both cameras (:meth:`StereoPoseLocaliser._passive_fix`)
MAX_HIDDEN_SHARE = 0.5

#: passive tracking (:func:`passive_track_bound`): the largest dead-reckoned search gate (m) it
#: refines from (20 cm of straight driving since the last fix), the least horizontal offset (m)
#: and the yaw (deg) from the prediction it keeps a fit within, and the most tracked passive fixes
#: in a row before a full search. Measured by ``nkauto bench localisation`` table (f): from 2-4 cm
#: off the tracked fits are as accurate as the full search; from 8 cm / 6 deg a tracked fit can
#: lock onto a wrong basin that far away, which the bound refuses (docs/vision.md)
TRACK_MAX_GATE_M = 0.05
TRACK_MIN_M = 0.05
TRACK_MAX_DEG = 6.0
TRACK_FULL_EVERY = 10

#: the smallest prediction error the passive search assumes (m, deg): what it is qualified for on
#: the bench (table (e)); a wider dead-reckoned gate widens it
PASSIVE_MIN_ERROR = (0.3, 20.0)


def passive_prediction_error(search: dict[str, float] | None) -> tuple[float, float]:
    """(m, deg) the passive search must allow the prediction to be off: the dead-reckoned
    search window, at least :data:`PASSIVE_MIN_ERROR`."""
    search = search or {}
    return (max(PASSIVE_MIN_ERROR[0], float(search.get("gate_m", 0.0))),
            max(PASSIVE_MIN_ERROR[1], float(search.get("heading_span_deg", 0.0))))


def rock_prisms(world: Any) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """The world's rocks: footprint centres (n, 2), radii round them (n,) and prisms (world points
    of the footprint 2 cm below the ground and at the top)."""
    centres, radii, prisms = [], [], []
    for rock in world.rocks:
        footprint = np.asarray(rock.polygon_m, float)
        c = footprint.mean(axis=0)
        base = world.terrain.height_at(float(c[0]), float(c[1]))
        centres.append(c)
        radii.append(float(np.max(np.linalg.norm(footprint - c, axis=1))))
        prisms.append(np.vstack([np.column_stack([footprint, np.full(len(footprint), z)])
                                 for z in (base - 0.02, base + float(rock.height_m))]))
    return np.array(centres, float).reshape(-1, 2), np.array(radii, float), prisms


def hidden_share(rig: Any, v_scs: np.ndarray, occluders: dict[str, list[np.ndarray]]) -> dict[str, float]:
    """Per camera, the share of the rover's predicted silhouette (the box at the SCS pose
    ``v_scs``) that the ``occluders`` (convex image polygons, full-resolution pixels) cover;
    rasterised at 1/4 px."""
    box = project_poses(rig, v_scs, box_corners_ocs())[0]
    out: dict[str, float] = {}
    for ci, cam in enumerate(("left", "right")):
        hull = cv2.convexHull(box[ci].astype(np.float32)).reshape(-1, 2)
        lo = np.floor(hull.min(axis=0)) - 1
        w, h = (np.ceil(hull.max(axis=0)) - lo + 2).astype(int)
        if w <= 0 or h <= 0 or w * h > 4_000_000:
            continue
        rover = np.zeros((h, w), np.uint8)
        cv2.fillConvexPoly(rover, np.round((hull - lo) * 4).astype(np.int32), 255, cv2.LINE_8, 2)
        area = int(np.count_nonzero(rover))
        if not area:
            continue
        covered = np.zeros_like(rover)
        for poly in occluders.get(cam, []):
            q = cv2.convexHull(np.asarray(poly, np.float32)).reshape(-1, 2)
            cv2.fillConvexPoly(covered, np.round((q - lo) * 4).astype(np.int32), 255, cv2.LINE_8, 2)
        out[cam] = int(np.count_nonzero(rover & covered)) / area
    return out


def passive_track_bound(search: dict[str, float] | None) -> tuple[float, float] | None:
    """(m, deg) within which a passive fit refined straight from the prediction is kept, the full
    search skipped (``SearchOptions.track``): only from a dead-reckoned gate of at most
    :data:`TRACK_MAX_GATE_M`; 1.5 gates (at least :data:`TRACK_MIN_M`) and :data:`TRACK_MAX_DEG`.
    None: the full search."""
    gate = float((search or {}).get("gate_m", math.inf))
    if gate > TRACK_MAX_GATE_M:
        return None
    return (max(TRACK_MIN_M, 1.5 * gate), TRACK_MAX_DEG)


def passive_prior(search: dict[str, float] | None) -> tuple[float | None, float | None] | None:
    """(m, deg): 1 sigma of the prediction for the passive search's prior, half the dead-reckoned
    search window (which bounds the error); None without a window (nothing known of the prediction)."""
    if not search:
        return None
    return 0.5 * float(search.get("gate_m", 0.0)) or None, 0.5 * float(search.get("heading_span_deg", 0.0)) or None


def attitude_in_world(R_ws: np.ndarray, P_h: np.ndarray, v: np.ndarray, ocs_h: float = OCS_HEIGHT_M
                      ) -> tuple[float, float, float]:
    """(footprint z, roll, pitch) in the world from an SCS pose vector."""
    R, p = cm.vector_to_pose(v)
    Rw = R_ws @ R
    o = R_ws @ p + P_h - Rw[:, 2] * ocs_h
    roll, pitch, _ = cm.R_to_rpy(Rw)
    return float(o[2]), float(roll), float(pitch)


def believed_head(options: dict[str, Any], mission: Mission | None) -> tuple[Any, Any, str]:
    """(rig, ptu, note): the head model the localiser uses - the calibration file named by the
    ``calibration`` option (relative to the mission file; made by ``nkauto calibrate``, at any
    image size), else the nominal head. ``noise_dn`` sets the believed camera noise."""
    rig = cm.stereo_rig()
    ptu = cm.PTU()
    note = "nominal Imaging Head (no calibration)"
    if mission is not None and getattr(mission.world, "imaging_head_perturbation", None) is not None:
        note = ("warning: stereo_pose has no calibration, so it believes the nominal Imaging Head, but this "
                "mission's simulated head is disturbed (world.imaging_head.perturbation): fixes will be "
                "implausible or off. Give it one: nkauto panorama --mission MISSION PANO_DIR; nkauto calibrate "
                "PANO_DIR -o CAL.yaml; plugins: {options: {stereo_pose: {calibration: CAL.yaml}}} "
                "(docs/vision.md)")
    name = options.get("calibration")
    if name and name != "nominal":
        from pathlib import Path

        path = Path(name)
        if not path.is_absolute() and mission is not None and mission.path is not None:
            path = Path(mission.path).parent / path
        calibrated, ptu = cm.load_calibration(path)
        rig = cm.StereoRig(cm.at_image_size(calibrated, rig.image_size).left,
                           cm.at_image_size(calibrated, rig.image_size).right, rig.photometry)
        note = f"calibrated Imaging Head ({name})"
    if options.get("noise_dn") is not None:
        rig = cm.with_noise(rig, options["noise_dn"])
    return rig, ptu, note
