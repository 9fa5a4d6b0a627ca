"""Fault types that act on the lander side (the localisation chain, the link), not on physics.

The image faults (``dead_led``, ``ih_vibration``, ``illumination_change``) only record the
request in ``ctx.image_faults``: the localiser honours it. The ``truth_noise`` stand-in has a
simple model of each (docs/isc.md); the vision localiser will render them into its images.
"""
from __future__ import annotations

from nkauto.api import Fault


class LocalisationDropout(Fault):
    """No localisation fix at all while active (Imaging Head or processing unavailable)."""

    def start(self, ctx) -> None:
        ctx.localisation_dropout = True

    def stop(self, ctx) -> None:
        ctx.localisation_dropout = False


class PtuOffset(Fault):
    """The pan-tilt unit slipped by ``offset_deg``: every fix is rotated about the Imaging Head
    by that angle (position and yaw) - a systematic error the fixes alone cannot reveal."""

    def start(self, ctx) -> None:
        ctx.ptu_offset_rad += self.params["offset_deg"]

    def stop(self, ctx) -> None:
        ctx.ptu_offset_rad -= self.params["offset_deg"]


class LinkBlackout(Fault):
    """The ground link is down: messages wait until it is back."""

    def start(self, ctx) -> None:
        self._b = ctx.isc.link.add_blackout(ctx.t_s)  # ends when the fault stops

    def stop(self, ctx) -> None:
        self._b.end_s = min(self._b.end_s, ctx.t_s)


class LinkDelay(Fault):
    """Extra one-way delay ``extra_s`` on the link while active (on top of the nominal one)."""

    def start(self, ctx) -> None:
        self._entry = [ctx.t_s, float("inf"), self.params["extra_s"]]
        ctx.isc.link.extra.append(self._entry)

    def stop(self, ctx) -> None:
        self._entry[1] = ctx.t_s


class PluginRaises(Fault):
    """The localiser plugin raises on every call while active (a software fault)."""

    def start(self, ctx) -> None:
        ctx.localiser_raises = True

    def stop(self, ctx) -> None:
        ctx.localiser_raises = False


class ImageFault(Fault):
    """Records an image fault in ``ctx.image_faults`` for the localiser to honour."""

    def start(self, ctx) -> None:
        ctx.image_faults[self.kind] = dict(self.params, t_start_s=ctx.t_s)

    def stop(self, ctx) -> None:
        ctx.image_faults.pop(self.kind, None)


def register(registry) -> None:
    from nkauto.api import spec

    registry.add("localisation_dropout", LocalisationDropout, params={})
    registry.add("ptu_offset", PtuOffset, params={"offset_deg": spec.Num(unit="deg", min=-10, max=10, default=2.0)},
                 doc="the PTU slipped: fixes rotated about the Imaging Head")
    registry.add("link_blackout", LinkBlackout, params={}, doc="the ground link is down (messages wait)")
    registry.add("link_delay", LinkDelay, params={"extra_s": spec.Num(unit="s", min=0, default=600.0)},
                 doc="extra one-way delay on the ground link")
    registry.add("plugin_raises", PluginRaises, params={}, doc="the localiser plugin raises while active")
    registry.add("dead_led", ImageFault, params={"led": spec.Int(min=0, max=3, default=0)},
                 doc="one active-marker LED is dead (the localiser sees 3 markers)")
    registry.add("ih_vibration", ImageFault,
                 params={"rate": spec.Num(min=0, max=1, default=0.1, doc="share of fixes blurred into gross outliers"),
                         "size_m": spec.Num(unit="m", min=0, default=0.4, doc="size of a gross outlier")},
                 doc="the Imaging Head vibrates: occasional gross outliers")
    registry.add("illumination_change", ImageFault,
                 params={"period_s": spec.Num(unit="s", min=1, default=60.0),
                         "dark_s": spec.Num(unit="s", min=0, default=30.0, doc="no fix this long every period")},
                 doc="changing illumination: no fix for part of the time")
