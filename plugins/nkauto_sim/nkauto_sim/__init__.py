"""The simulated rover interface (the pymunk world and its Imaging Head) and the fault types that act on
physics."""
from __future__ import annotations

from nkauto.api import Build, Commands, Registrar, hookimpl
from nkauto_sim import faults
from nkauto_sim.rover import SimRover

NKAUTO_API = "1.0"


def make_rover(build: Build) -> SimRover:
    """top-down pymunk world: slip, skid, sinkage, rocks, tether; the Imaging Head renders it"""
    assert build.mission is not None, "the simulated rover is made for a mission"
    return SimRover(build.mission.world, rng=build.rng, seed=build.mission.seed)


@hookimpl
def nkauto_register_rover_interfaces(registry: Registrar) -> None:
    registry.add("pymunk_world", make_rover,
                 doc="top-down pymunk world: slip, skid, sinkage, rocks, tether; the Imaging Head renders it")


@hookimpl
def nkauto_register_fault_types(registry: Registrar) -> None:
    faults.register(registry)


@hookimpl
def nkauto_add_commands(commands: Commands) -> None:
    from nkauto_sim import bench, capture

    bench.add_commands(commands)
    capture.add_commands(commands)
