"""Fault types that act on the lander side (the localisation chain), not on physics."""
from __future__ import annotations

from nkauto.api import Fault


class LocalisationDropout(Fault):
    """No localisation fix at all while active (Imaging Head or processing unavailable)."""

    def start(self, ctx) -> None:
        ctx.localisation_dropout = True

    def stop(self, ctx) -> None:
        ctx.localisation_dropout = False


def register(registry) -> None:
    registry.add("localisation_dropout", LocalisationDropout, params={})
