"""The rover interface implemented on the pymunk world: what a hardware adapter would mirror."""
from __future__ import annotations

from typing import Any

from nkauto.api import WorldModel
from nkauto.api.sim import World


class SimRover:
    """Devices of the rover and lander, simulated: tracks, PTU, LEDs, cameras, cab levers.

    ``advance`` lets simulated time pass by stepping the physics. ``ground_truth`` exists
    only here (a hardware adapter returns None). Image capture records what the camera
    would see (PTU, LEDs, time). ``image_faults`` holds the image faults injected into the
    simulated Imaging Head (:class:`nkauto.api.SimulatesImageFaults`).
    """

    def __init__(self, world_model: WorldModel):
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
        self.image_faults: dict[str, dict[str, Any]] = {}

    @property
    def time_s(self) -> float:
        return self.world.time_s

    def set_track_speeds(self, left_m_s: float, right_m_s: float) -> None:
        self.command = (left_m_s, right_m_s)
        self.world.set_track_speeds(left_m_s, right_m_s)

    def stop(self) -> None:
        self.set_track_speeds(0.0, 0.0)

    def set_ptu(self, pan_rad: float, tilt_rad: float) -> None:
        self.ptu = (pan_rad, tilt_rad)

    def set_led(self, led: int, on: bool) -> None:
        self.leds[led] = bool(on)

    def capture_image(self, camera: str) -> dict[str, Any]:
        self.images_taken += 1
        return {"camera": camera, "t_s": self.time_s, "ptu_rad": self.ptu, "leds": list(self.leds),
                "pose": self.world.pose3d()}

    def set_cab_levers(self, angle_rad: float) -> None:
        self.cab_levers_rad = angle_rad
        self.world.set_cab_levers(angle_rad)

    def advance(self, duration_s: float) -> None:
        self.world.step(max(1, int(round(duration_s / self._dt))))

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


