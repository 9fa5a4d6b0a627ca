"""The rover interface implemented on the pymunk world: what a hardware adapter would mirror."""
from __future__ import annotations

from typing import Any

import numpy as np

from nkauto.api import CapturedSequence, CaptureRequest, Odometry, PointingReference, WorldModel
from nkauto.api.sim import World
from nkauto_sim.imaging import SimImagingHead


class SimRover:
    """Devices of the rover and lander, simulated: tracks, PTU, LEDs, cameras, cab levers.

    ``advance`` lets simulated time pass by stepping the physics. ``ground_truth`` exists
    only here (a hardware adapter returns None). The Imaging Head takes images on request
    (:class:`nkauto.api.ImagingHead`: ``capture_sequence``), rendered from the world by
    :class:`~nkauto_sim.imaging.SimImagingHead`; the capture takes simulated time. ``image_faults``
    holds the image faults injected into it (:class:`nkauto.api.SimulatesImageFaults`).

    ``rng`` (the factory's ``build.rng``) seeds the image noise; ``seed`` (the mission's) the
    terrain texture. ``head_truth()`` is for benchmarks and tests only.
    """

    def __init__(self, world_model: WorldModel, *, rng: np.random.Generator | None = None, seed: int = 0):
        self.world = World(world_model)
        rover = world_model.rover
        self.max_speed_m_s = rover.max_speed_m_s
        self.track_separation_m = rover.width_m - rover.track_width_m
        self._dt = world_model.dt_s
        self.ptu = (0.0, 0.0)
        self.leds = [False] * 4
        self.cab_levers_rad = 0.0
        self.images_taken = 0
        self.command = (0.0, 0.0)
        self._odometry, self._odometry_t = Odometry(), 0.0
        self.image_faults: dict[str, dict[str, Any]] = {}
        self._head = SimImagingHead(self.world, world_model, seed,
                                    rng if rng is not None else np.random.default_rng(seed))

    @property
    def time_s(self) -> float:
        return self.world.time_s

    def set_track_speeds(self, left_m_s: float, right_m_s: float) -> None:
        self.odometry()   # the old command up to now
        self.command = (left_m_s, right_m_s)
        self.world.set_track_speeds(left_m_s, right_m_s)

    def stop(self) -> None:
        self.set_track_speeds(0.0, 0.0)

    def set_ptu(self, pan_rad: float, tilt_rad: float) -> None:
        self.ptu = (pan_rad, tilt_rad)

    def set_led(self, led: int, on: bool) -> None:
        self.leds[led] = bool(on)

    def capture_image(self, camera: str) -> Any:
        """One full frame of ``camera`` with the LEDs as set (``set_led``); it takes one
        exposure and its readout (:class:`nkauto.api.CaptureRequest`'s defaults)."""
        lit = tuple(i for i, on in enumerate(self.leds) if on)
        seq = self._head.capture(self, CaptureRequest(leds=(lit,)), cameras=(camera,))
        self.images_taken += 1
        return seq.frames[0]

    def capture_sequence(self, request: CaptureRequest) -> CapturedSequence:
        """The frames of both cameras for ``request`` (:class:`nkauto.api.ImagingHead`): the
        clock advances by ``request.duration_s`` (in whole physics steps, the remainder carried
        to the next capture) while the tracks keep their command."""
        seq = self._head.capture(self, request)
        self.images_taken += len(seq.frames)
        return seq

    def pointing_reference(self) -> PointingReference:
        """The lander's reference pair of the terrain, taken with the calibration
        (:class:`nkauto.api.KeepsPointingReference`; see
        :meth:`~nkauto_sim.imaging.SimImagingHead.pointing_reference`)."""
        return self._head.pointing_reference()

    def head_truth(self) -> tuple[Any, Any]:
        """The true (perturbed) rig and PTU of the simulated Imaging Head. For benchmarks and
        tests only: flight code knows the nominal or calibrated head, never this one."""
        return self._head.truth()

    def set_cab_levers(self, angle_rad: float) -> None:
        self.cab_levers_rad = angle_rad
        self.world.set_cab_levers(angle_rad)

    def advance(self, duration_s: float) -> None:
        self.world.step(max(1, int(round(duration_s / self._dt))))

    def odometry(self) -> Odometry:
        """The track odometry: the commanded track speeds integrated over time (what the motor
        controllers report; slip and skid make it drift from the truth)."""
        now = self.time_s
        self._odometry = self._odometry.advanced(*self.command, now - self._odometry_t, self.track_separation_m)
        self._odometry_t = now
        return self._odometry

    def inclinometer(self) -> tuple[float, float]:
        pose = self.world.pose3d()
        return pose.roll, pose.pitch

    def ground_truth(self):
        return self.world.pose3d()

    def status(self) -> dict[str, Any]:
        w = self.world
        return {"cmd_left": self.command[0], "cmd_right": self.command[1], "sinkage_m": w.sinkage_m, "stuck": w.stuck,
                "tipped": w.tipped, "cab_contact": w.cab_contact,
                "tether_m": w.tether_laid_m, "tether_budget_exceeded": w.tether_budget_exceeded,
                "tether_crossings": w.tether_crossings, "path_length_m": w.path_length_m}


