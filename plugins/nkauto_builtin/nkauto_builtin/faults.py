"""Fault types that act on the lander side (the localisation chain, the link), not on physics.

They act through the contract only (:class:`nkauto.api.Fault`): the localisation faults wrap the
run's localiser (:meth:`~nkauto.api.Fault.wrap`), the link faults act on ``ctx.isc.link``, and the
image faults give the simulated Imaging Head an image fault (a rover interface that
:class:`~nkauto.api.SimulatesImageFaults`), which it renders into every capture
(:data:`IMAGE_FAULTS`). The ``truth_noise`` test double has a simple model of each (docs/isc.md).
"""
from __future__ import annotations

import math
from typing import Any

from nkauto.api import (
    Fault,
    Fix,
    Mission,
    PartWrapper,
    Registrar,
    RunContext,
    SimulatesImageFaults,
    UserError,
    rotate_fix,
    spec,
)


class _LocaliserFault(Fault):
    """A fault that changes what the localiser returns while it is active."""

    def wrap(self, role: str, part: Any, mission: Mission) -> Any:
        return _FaultyLocaliser(part, self, mission) if role == "localiser" else part

    def fix(self, localiser: Any, rover: Any, t_s: float, mission: Mission) -> Fix:
        raise NotImplementedError


class _FaultyLocaliser(PartWrapper):
    """The localiser as a :class:`_LocaliserFault` makes it (itself while the fault is inactive)."""

    def __init__(self, part: Any, fault: _LocaliserFault, mission: Mission):
        super().__init__(part)
        self.fault, self.mission = fault, mission

    def fix(self, rover: Any, t_s: float) -> Fix:
        if not self.fault.active:
            return self.wrapped_part.fix(rover, t_s)
        return self.fault.fix(self.wrapped_part, rover, t_s, self.mission)


class LocalisationDropout(_LocaliserFault):
    """No localisation fix at all while active (Imaging Head or processing unavailable)."""

    def fix(self, localiser: Any, rover: Any, t_s: float, mission: Mission) -> Fix:
        return Fix(t_s, ok=False, status="dropout")


class BlindSpot(_LocaliserFault):
    """No fix while the rover's true footprint centre is within ``radius_m`` of ``center_m``: a
    place hidden from the Imaging Head (behind a rock or a ridge the ground's terrain model
    smoothed away), so the plan leads into it. Needs a simulated rover (its ground truth)."""

    def fix(self, localiser: Any, rover: Any, t_s: float, mission: Mission) -> Fix:
        truth = getattr(rover, "ground_truth", None)
        if truth is None:
            raise UserError("fault 'blind_spot' needs a simulated rover (its true position)")
        pose = truth()
        cx, cy = self.params["center_m"]
        if math.hypot(pose.x - cx, pose.y - cy) <= self.params["radius_m"]:
            return Fix(t_s, ok=False, status="blind spot: the rover is hidden from the Imaging Head")
        return localiser.fix(rover, t_s)


class PluginRaises(_LocaliserFault):
    """The localiser raises on every call while active (a software fault). The raise is this
    fault's wrapper's, so the run's containment records it against this fault type's plugin,
    entry point ``fault plugin_raises: localiser.fix`` (as any fault type's own failure)."""

    def fix(self, localiser: Any, rover: Any, t_s: float, mission: Mission) -> Fix:
        raise RuntimeError("injected fault: the localiser raises")


class PtuOffset(_LocaliserFault):
    """The pan-tilt unit slipped by ``offset_deg``: the head looks that much further round (about
    the pan axis) than its encoder reads - a systematic error the fixes alone cannot reveal.

    On a rover whose Imaging Head takes simulated images (:class:`nkauto.api.SimulatesImageFaults`)
    the slip acts in the images: the head renders with the slipped pan, so every fix made through
    the calibrated head turns by about ``-offset_deg`` about the head (position and yaw), and the
    ``truth_noise`` test double turns its fixes so. Elsewhere the fixes are turned so here."""

    @property
    def offset_rad(self) -> float:
        return float(self.params["offset_deg"])

    def start(self, ctx: RunContext) -> None:
        if isinstance(ctx.rover, SimulatesImageFaults):
            ctx.rover.image_faults[self.kind] = dict(self.params, t_start_s=ctx.t_s)

    def stop(self, ctx: RunContext) -> None:
        if isinstance(ctx.rover, SimulatesImageFaults):
            ctx.rover.image_faults.pop(self.kind, None)

    def fix(self, localiser: Any, rover: Any, t_s: float, mission: Mission) -> Fix:
        fix = localiser.fix(rover, t_s)
        if isinstance(rover, SimulatesImageFaults) or not fix.ok or self.offset_rad == 0.0:
            return fix   # (in the images already)
        x, y = mission.world.lander.position_m
        return rotate_fix(fix, -self.offset_rad, (x, y))


class LinkBlackout(Fault):
    """The ground link is down: messages wait until it is back."""

    def start(self, ctx: RunContext) -> None:
        self._b = ctx.isc.link.add_blackout(ctx.t_s)  # ends when the fault stops

    def stop(self, ctx: RunContext) -> None:
        self._b.end_s = min(self._b.end_s, ctx.t_s)


class LinkDelay(Fault):
    """Extra one-way delay ``extra_s`` on the link while active (on top of the nominal one)."""

    def start(self, ctx: RunContext) -> None:
        self._entry = (ctx.t_s, float("inf"), self.params["extra_s"])
        ctx.isc.link.extra.append(self._entry)

    def stop(self, ctx: RunContext) -> None:
        extra = ctx.isc.link.extra  # entries are tuples: end this one by replacing it in place
        k = next(k for k, e in enumerate(extra) if e is self._entry)
        self._entry = extra[k] = (self._entry[0], ctx.t_s, self._entry[2])


class ImageFault(Fault):
    """Gives the simulated Imaging Head an image fault (kind, parameters, start time) while active."""

    def _cameras(self, ctx: RunContext) -> SimulatesImageFaults:
        rover = ctx.rover
        if not isinstance(rover, SimulatesImageFaults):
            raise UserError(f"fault '{self.kind}' acts on simulated images; this rover interface has none")
        return rover

    def start(self, ctx: RunContext) -> None:
        self._cameras(ctx).image_faults[self.kind] = dict(self.params, t_start_s=ctx.t_s)

    def stop(self, ctx: RunContext) -> None:
        self._cameras(ctx).image_faults.pop(self.kind, None)


def register(registry: Registrar) -> None:
    registry.add("localisation_dropout", LocalisationDropout, params={})
    registry.add("ptu_offset", PtuOffset, params={"offset_deg": spec.Num(unit="deg", min=-10, max=10, default=2.0)},
                 doc="the PTU slipped: the head looks offset_deg further round than it reads")
    registry.add("link_blackout", LinkBlackout, params={}, doc="the ground link is down (messages wait)")
    registry.add("link_delay", LinkDelay, params={"extra_s": spec.Num(unit="s", min=0, default=600.0)},
                 doc="extra one-way delay on the ground link")
    registry.add("blind_spot", BlindSpot,
                 params={"center_m": spec.Vec2(unit="m", doc="the hidden place's centre (world x, y)"),
                         "radius_m": spec.Num(unit="m", min=0.01, default=0.3)},
                 doc="no fix while the rover is in a place hidden from the Imaging Head")
    registry.add("plugin_raises", PluginRaises, params={}, doc="the localiser plugin raises while active")
    register_image_faults(registry)


#: the image faults: kind -> (parameters, doc). The simulated Imaging Head (``nkauto_sim``) renders
#: each into the frames of every capture while it is active; the ``truth_noise`` test double has a
#: simple model of each (docs/isc.md)
LED = spec.Int(min=0, max=3, default=0, doc="the LED (marker) id, 0..3")
IMAGE_FAULTS: dict[str, tuple[dict[str, Any], str]] = {
    "dead_led": ({"led": LED}, "one active-marker LED is dead: it never lights (three markers left)"),
    "ih_vibration": ({
        "rate": spec.Num(min=0, max=1, default=0.1,
                         doc="share of the flashing sequences the head shakes in (truth_noise: of its fixes)"),
        "vibration_px": spec.Num(min=0, default=1.0,
                                 doc="rms length of the random image shift (pixels) of each frame after the "
                                     "first of a shaken sequence, the same in both cameras"),
        "size_m": spec.Num(unit="m", min=0, default=0.4,
                           doc="truth_noise test double only: the gross outlier a shaken fix becomes"),
    }, "the Imaging Head vibrates: the frames of some sequences are shifted against each other"),
    "illumination_change": ({
        "period_s": spec.Num(unit="s", min=1, default=60.0, doc="the light changes once every period"),
        "dark_s": spec.Num(unit="s", min=0, default=30.0,
                           doc="for this long at the start of every period (truth_noise: no fix then)"),
        "depth": spec.Num(min=0, max=1, default=0.1,
                          doc="background gain step from one frame of a sequence to the next while it changes "
                              "(frame j has gain 1 - j * depth, at least 0.05)"),
    }, "changing illumination: the background brightness changes within a flashing sequence part of the time"),
    "blooming": ({
        "gain": spec.Num(min=1, default=200.0,
                         doc="LED signal factor: the spots saturate and their charge blooms down the columns"),
    }, "LED overexposure: saturated marker spots with blooming"),
    "occluding_rock": ({"led": LED}, "a rock on the line of sight hides one marker from the Imaging Head "
                                     "(placed each capture, visual only: not in the physics)"),
    "lever_shadow": ({
        "leds": spec.ListOf(spec.Int(min=0, max=3), min_len=1, default=[2, 3], doc="the markers in the shadow"),
        "attenuation": spec.Num(min=0, max=1, default=0.1, doc="their spot energy is multiplied by this"),
        "min_angle_deg": spec.Num(unit="deg", min=-90, max=90, default=10.0,
                                  doc="the shadow falls while the cab levers are raised above this angle"),
    }, "the raised payload-cab levers shade some markers (nothing while the levers are lowered)"),
}


def register_image_faults(registry: Registrar) -> None:
    for kind, (params, doc) in IMAGE_FAULTS.items():
        registry.add(kind, ImageFault, params=params, doc=doc)
