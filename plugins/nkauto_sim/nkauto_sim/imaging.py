"""The simulated Imaging Head: the frames both cameras take when a localiser asks for a capture
(:class:`nkauto.api.ImagingHead`), rendered from the simulated world.

It is an honest sensor, not a window on the truth:

- **time**: every exposure takes ``exposure_s`` and its readout ``readout_s``; the world is
  stepped through the capture with the tracks keeping their command, and each frame shows the
  rover where it truly is at mid-exposure (linear between physics steps) and carries that time;
- **the true head** is the nominal 1024 x 1024, f = 2500 px rig and PTU perturbed "after
  landing" (seeded, :class:`~nkauto.api.WorldModel` ``imaging_head_perturbation``); only
  benchmarks and tests may ask for it (:meth:`SimImagingHead.truth`);
- **noise** comes from the run's generator for the rover interface (``build.rng``); the image
  faults draw from a sibling generator, so a fault changes the noise of no frame;
- **image faults** (the rover interface's ``image_faults``, filled by the fault types of
  ``nkauto_builtin``) act in the renderer: see :meth:`SimImagingHead.faults_for`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from nkauto.api import CapturedSequence, CaptureRequest, PointingReference, WorldModel
from nkauto.api import camera as cm
from nkauto.api import sim as nksim

CAMERAS = ("left", "right")

#: occluding_rock: how far from the marker (along its line of sight) the rock may stand, tried in
#: this order (outside the rover's footprint first), and its margins (m)
OCCLUDER_DISTANCES_M = (0.2, 0.25, 0.15, 0.3, 0.1, 0.06)
OCCLUDER_MARGIN_M = 0.006   # radius beyond the two cameras' lines of sight
OCCLUDER_ABOVE_M = 0.012    # top above the line of sight at the rock's centre
#: illumination_change: the background gain never falls below this
MIN_GAIN = 0.05
#: the pointing reference looks at the ground this far from the head, this far round from the
#: rover's start (so that the rover is out of the reference at the start)
REFERENCE_RANGE_M = 3.0
REFERENCE_TURN_RAD = math.radians(40.0)


@dataclass
class CaptureFaults:
    """What the image faults make of one capture: the static part for the renderer, and per
    exposure a background gain and an image shift (pixels)."""

    image: nksim.ImageFaults
    gains: list[float]
    shifts: list[tuple[float, float]]


class SimImagingHead:
    """The lander's Imaging Head in the simulation: a stereo rig on a PTU at the lander,
    ``imaging_head_height_m`` above the ground there, rendering the pymunk world."""

    def __init__(self, world: Any, model: WorldModel, seed: int, rng: np.random.Generator):
        self.world, self.model, self.seed = world, model, int(seed)
        self.noise_rng, self.fault_rng = rng.spawn(2)
        rig, ptu = nksim.true_head_of(model.imaging_head_perturbation, model.imaging_head_noise_dn)
        self.rig, self.ptu = rig, ptu
        self._scene: Any = None
        self._position: np.ndarray | None = None
        self._carry_s = 0.0  # capture time not yet stepped (the world steps in whole dt)
        self.frames_taken = 0
        self._start_pose = world.pose3d()  # the scene of the pointing reference
        self._reference: PointingReference | None = None

    # -- the head ------------------------------------------------------------------------------
    def truth(self) -> tuple[Any, Any]:
        """The true rig and PTU (benchmarks and tests only: flight code knows the nominal or
        calibrated head, never this one)."""
        return self.rig, self.ptu

    @property
    def scene(self) -> Any:
        """The renderer of the world: built on the first capture (heightmap, the mission's rocks,
        texture seeded with the mission seed)."""
        if self._scene is None:
            hm = self.world.heightmap
            rocks = [(r.polygon_m, r.height_m) for r in self.model.rocks]
            self._scene = nksim.SceneRenderer(hm.heights, hm.resolution_m, hm.origin_m, rocks, seed=self.seed)
        return self._scene

    @property
    def position_m(self) -> np.ndarray:
        """The SCS origin in the world: above the lander centre, ``imaging_head_height_m`` over
        the ground there."""
        if self._position is None:
            lx, ly = self.model.lander.position_m
            self._position = np.array([lx, ly, self.scene.ground_height(lx, ly) + self.model.imaging_head_height_m])
        return self._position

    def body(self, pose: Any) -> Any:
        """The rover as the cameras see it at a true 3-D pose."""
        r = self.model.rover
        return cm.RoverBody(pose.x, pose.y, pose.z, pose.roll, pose.pitch, pose.yaw,
                            length_m=r.length_m, width_m=r.width_m)

    # -- a capture -----------------------------------------------------------------------------
    def capture(self, rover: Any, request: CaptureRequest, cameras: tuple[str, ...] = CAMERAS) -> CapturedSequence:
        """Take ``request`` (see :class:`nkauto.api.CaptureRequest`) with ``cameras``: the clock
        runs through it."""
        _check(request)
        for cam in cameras:
            if cam not in CAMERAS:
                raise ValueError(f"capture: no camera {cam!r} (left, right)")
        scene, P_h = self.scene, self.position_m
        pan, tilt = rover.ptu
        R_ws = self.pointing_ptu(rover).R_world_scs(pan, tilt)
        world = self.world
        t0 = world.time_s
        period = request.exposure_s + request.readout_s
        n = request.repeats * len(request.leds)
        mids = [t0 + k * period + 0.5 * request.exposure_s for k in range(n)]
        # the world runs through the capture, the tracks keeping their command
        times, poses = [t0], [tuple(world.pose3d())]
        budget = request.duration_s + self._carry_s
        steps = max(0, int(round(budget / world.dt)))
        self._carry_s = budget - steps * world.dt
        for _ in range(steps):
            world.step(1)
            times.append(world.time_s)
            poses.append(tuple(world.pose3d()))
        bodies = [self.body(p) for p in _interpolate(times, poses, mids)]
        faults = self.faults_for(rover, request, mids, bodies[0], R_ws)
        exposures = [nksim.Exposure(tuple(request.leds[k % len(request.leds)]), bodies[k], mids[k],
                                  faults.gains[k], faults.shifts[k]) for k in range(n)]
        frames = nksim.render_exposures(scene, self.rig, R_ws, P_h, exposures, self.noise_rng, faults.image,
                                      request.windows, cameras)
        self.frames_taken += len(frames)
        return CapturedSequence(frames, t0, world.time_s, (pan, tilt))

    def pointing_ptu(self, rover: Any) -> Any:
        """The PTU as it points now: the true one, its pan slipped by the ``ptu_offset`` image
        fault while that is active (the head looks ``offset_deg`` further round than it reads)."""
        slip = (getattr(rover, "image_faults", {}) or {}).get("ptu_offset")
        if slip is None or not slip["offset_deg"]:
            return self.ptu
        return self.ptu.slipped(float(slip["offset_deg"]))

    def pointing_reference(self) -> PointingReference:
        """The stereo pair of the terrain the lander took with the calibration, before the run
        (:class:`nkauto.api.PointingReference`): the head as calibrated, no image fault, the
        rover at its start pose, looking at the ground :data:`REFERENCE_RANGE_M` from the head and
        :data:`REFERENCE_TURN_RAD` round from the rover's start. Rendered when first asked for,
        from that state, with noise of its own (seeded by the mission seed), so asking for it
        changes no other frame."""
        if self._reference is None:
            P_h, start = self.position_m, self._start_pose
            bearing = math.atan2(start.y - P_h[1], start.x - P_h[0]) + REFERENCE_TURN_RAD
            target = P_h[:2] + REFERENCE_RANGE_M * np.array([math.cos(bearing), math.sin(bearing)])
            ground = self.scene.ground_height(float(target[0]), float(target[1]))
            pan, tilt = self.ptu.point_at(P_h, np.array([target[0], target[1], ground]))
            exposure = nksim.Exposure((), self.body(start), 0.0, 1.0, (0.0, 0.0))
            frames = nksim.render_exposures(self.scene, self.rig, self.ptu.R_world_scs(pan, tilt), P_h, [exposure],
                                            np.random.default_rng((self.seed, 0x5EF)), None, None, CAMERAS)
            by_camera = {f.camera: f.image for f in frames}
            self._reference = PointingReference(pan, tilt, by_camera["left"], by_camera["right"])
        return self._reference

    # -- image faults --------------------------------------------------------------------------
    def faults_for(self, rover: Any, request: CaptureRequest, mids: list[float], body: Any,
                   R_ws: np.ndarray) -> CaptureFaults:
        """The rover interface's ``image_faults`` as the renderer's, for one capture:

        - ``dead_led``: LED ``led`` never lights;
        - ``blooming``: the LED signal x ``gain`` (saturation, blooming along the columns);
        - ``lever_shadow``: the spots of ``leds`` x ``attenuation`` while the cab levers are
          raised above ``min_angle_deg``;
        - ``occluding_rock``: a rock (visual only, not in the physics) on the line of sight of
          marker ``led``, placed for this capture (:meth:`occluder`);
        - ``ih_vibration``: in a share ``rate`` of the sequences, every frame after the
          sequence's first is shifted by a random vector of rms length ``vibration_px``, the
          same in both cameras (one head);
        - ``illumination_change``: in the first ``dark_s`` of every ``period_s`` (from the fault's
          start) the light changes during a sequence: exposure j of a sequence has the
          background gain 1 - j * ``depth`` (at least 0.05).
        """
        f: dict[str, dict[str, Any]] = getattr(rover, "image_faults", {}) or {}
        n = len(mids)
        image = nksim.ImageFaults()
        if "dead_led" in f:
            image.dead_leds = (int(f["dead_led"]["led"]),)
        if "blooming" in f:
            image.overexposure = float(f["blooming"]["gain"])
        shadow = f.get("lever_shadow")
        if shadow is not None and rover.cab_levers_rad > shadow["min_angle_deg"]:
            image.led_gain = {int(i): float(shadow["attenuation"]) for i in shadow["leds"]}
        rock = f.get("occluding_rock")
        if rock is not None:
            image.occluders = [self.occluder(body, int(rock["led"]), R_ws)]
        gains, shifts = [1.0] * n, [(0.0, 0.0)] * n
        per_seq = len(request.leds)
        light = f.get("illumination_change")
        if light is not None:
            for k, t in enumerate(mids):
                if (t - light["t_start_s"]) % light["period_s"] < light["dark_s"]:
                    gains[k] = max(MIN_GAIN, 1.0 - light["depth"] * (k % per_seq))
        shake = f.get("ih_vibration")
        if shake is not None and shake.get("vibration_px", 0.0) > 0.0:
            sigma = float(shake["vibration_px"]) / math.sqrt(2.0)  # per axis: the vector's rms is vibration_px
            for r in range(request.repeats):
                if self.fault_rng.random() < shake["rate"]:
                    for k in range(r * per_seq + 1, (r + 1) * per_seq):
                        d = self.fault_rng.normal(0.0, sigma, 2)
                        shifts[k] = (float(d[0]), float(d[1]))
        return CaptureFaults(image, gains, shifts)

    def occluder(self, body: Any, led: int, R_ws: np.ndarray) -> tuple[np.ndarray, float]:
        """A rock (polygon, height) on marker ``led``'s line of sight to the head, wide enough for
        both cameras' lines and just above them, that hides no other marker where that can be had
        (the first of :data:`OCCLUDER_DISTANCES_M` that does; else the first)."""
        scene, P_h = self.scene, self.position_m
        markers = body.markers_world()
        centres = [self.rig.cameras[c].centre_scs for c in CAMERAS]
        eyes = [R_ws @ c + P_h for c in centres]  # the optical centres in the world
        m = markers[led]
        v = P_h - m
        horiz = float(np.hypot(v[0], v[1]))
        u = v[:2] / max(horiz, 1e-9)
        slope = v[2] / max(horiz, 1e-9)
        baseline = self.rig.baseline_m
        ang = np.linspace(0.0, 2.0 * math.pi, 13)[:-1]
        lift = 0.003 * body.R_world[:, 2]  # as the renderer tests a marker's rays
        before = [any(scene.occluded(x + lift, e) for e in eyes) for x in markers]  # hidden already
        first: tuple[np.ndarray, float] | None = None
        for s in OCCLUDER_DISTANCES_M:
            c = m[:2] + s * u
            radius = 0.5 * baseline * s / max(horiz, 1e-9) + OCCLUDER_MARGIN_M
            poly = c + radius * np.column_stack([np.cos(ang), np.sin(ang)])
            top = m[2] + s * slope + OCCLUDER_ABOVE_M
            rock = (poly, float(top - scene.ground_height(*c)))
            first = first or rock
            hides = [all(scene.occluded(x + lift, e, [rock]) for e in eyes) for x in markers]
            if hides[led] and not any(h and not b for i, (h, b) in enumerate(zip(hides, before, strict=True))
                                      if i != led):
                return rock
        assert first is not None
        return first


def _check(request: CaptureRequest) -> None:
    if not request.leds:
        raise ValueError("capture: request.leds is empty (one entry per exposure, () for a reference)")
    if request.repeats < 1:
        raise ValueError(f"capture: repeats must be at least 1, got {request.repeats}")
    if not (request.exposure_s >= 0.0 and request.readout_s >= 0.0):
        raise ValueError(f"capture: exposure_s and readout_s must be >= 0, got {request.exposure_s}, "
                         f"{request.readout_s}")
    for cam in request.windows or {}:
        if cam not in CAMERAS:
            raise ValueError(f"capture: windows has an unknown camera {cam!r} (left, right)")
    for leds in request.leds:
        for i in leds:
            if not 0 <= int(i) < 4:
                raise ValueError(f"capture: no LED {i} (0..3)")


def _interpolate(times: list[float], poses: list[tuple[float, ...]], at: list[float]) -> list[nksim.Pose3D]:
    """The poses (x, y, z, roll, pitch, yaw) at times ``at``, linear between the samples (the
    yaw unwrapped), held beyond them."""
    P = np.asarray(poses, float)
    P[:, 5] = np.unwrap(P[:, 5])
    T = np.asarray(times, float)
    cols = [np.interp(at, T, P[:, j]) for j in range(6)]
    return [nksim.Pose3D(*(float(c[k]) for c in cols)) for k in range(len(at))]
