"""The simulated rover interface (the pymunk world) and the fault types that act on physics."""
from __future__ import annotations

from nkauto.api import hookimpl

from . import faults
from .rover import SimRover


@hookimpl
def nkauto_register_rover_interfaces(registry):
    def make(mission, options, rng):
        return SimRover(mission.world)

    registry.add("pymunk_world", make, doc="top-down pymunk world: slip, skid, sinkage, rocks, tether")


@hookimpl
def nkauto_register_fault_types(registry):
    faults.register(registry)
