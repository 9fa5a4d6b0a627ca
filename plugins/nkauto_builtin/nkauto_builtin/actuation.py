"""Actuation level: one device command each (tracks, PTU, LEDs, cameras, payload-cab levers)."""
from __future__ import annotations

from nkauto.api import IMAGE_KEY, Leaf, Registrar, Status, spec


class SetTracks(Leaf):
    """Command both track speeds (m/s); SUCCESS at once, the tracks keep running."""

    level = "actuation"

    def step(self) -> Status:
        self.ctx.drive(self.args["left_m_s"], self.args["right_m_s"])
        return Status.SUCCESS


class StopTracks(Leaf):
    """Stop both tracks."""

    level = "actuation"

    def step(self) -> Status:
        self.ctx.rover.stop()
        return Status.SUCCESS


class SetPtu(Leaf):
    """Point the Imaging Head's pan-tilt unit (angles in the lander frame)."""

    level = "actuation"

    def step(self) -> Status:
        self.ctx.rover.set_ptu(self.args["pan_deg"], self.args["tilt_deg"])
        return Status.SUCCESS


class SetLed(Leaf):
    """Switch one active-marker LED on the payload cab on or off."""

    level = "actuation"

    def step(self) -> Status:
        self.ctx.rover.set_led(self.args["led"], self.args["on"])
        return Status.SUCCESS


class CaptureImage(Leaf):
    """Take one image with the left or right camera; writes it to ``sensors/image``."""

    level = "actuation"
    writes = (IMAGE_KEY,)

    def step(self) -> Status:
        self.bb.set(IMAGE_KEY, self.ctx.rover.capture_image(self.args["camera"]))
        return Status.SUCCESS


class SetCabLevers(Leaf):
    """Set the payload-cab lever angle (lowers an instrument, or lifts the cab)."""

    level = "actuation"

    def step(self) -> Status:
        self.ctx.rover.set_cab_levers(self.args["angle_deg"])
        return Status.SUCCESS


class Wait(Leaf):
    """RUNNING for ``seconds`` of simulated time, then SUCCESS; commands stay as they are."""

    level = "actuation"

    def initialise(self) -> None:
        self._until = self.ctx.t_s + self.args["seconds"]

    def step(self) -> Status:
        return Status.SUCCESS if self.ctx.t_s >= self._until - 1e-9 else Status.RUNNING


def register(registry: Registrar) -> None:
    speed = spec.Num(unit="m/s", doc="track speed, positive forwards")
    registry.add("set_tracks", SetTracks, level="actuation",
                 params={"left_m_s": speed, "right_m_s": speed})
    registry.add("stop_tracks", StopTracks, level="actuation")
    registry.add("set_ptu", SetPtu, level="actuation",
                 params={"pan_deg": spec.Num(unit="deg"), "tilt_deg": spec.Num(unit="deg")})
    registry.add("set_led", SetLed, level="actuation",
                 params={"led": spec.Int(min=0, max=3), "on": spec.Bool()})
    registry.add("capture_image", CaptureImage, level="actuation",
                 params={"camera": spec.Enum(["left", "right"])})
    registry.add("set_cab_levers", SetCabLevers, level="actuation",
                 params={"angle_deg": spec.Num(unit="deg", min=-90, max=90)})
    registry.add("wait", Wait, level="actuation", params={"seconds": spec.Num(unit="s", min=0)})
