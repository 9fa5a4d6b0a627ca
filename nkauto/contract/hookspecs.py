"""The hooks a plugin may implement: the plugin contract's entry points.

Plugins register through the ``nkauto`` entry-point group (``[project.entry-points.nkauto]``)
and import only :mod:`nkauto.api`. Every ``nkauto_register_*`` hook is given a
:class:`~nkauto.contract.roles.Registrar` and adds named factories to it with
``registry.add(name, factory, params=..., level=..., doc=...)``. There is one factory convention
for every role: ``factory(build: Build) -> part`` (:mod:`nkauto.contract.build`); the part must
satisfy its role's Protocol (:mod:`nkauto.contract.roles`). The host calls each plugin's hook
through pluggy's hook caller, one plugin at a time, so that it knows which plugin added what and
one broken plugin cannot stop the others from loading. A function named like a hook
(``nkauto_*``) that matches no specification here is refused at load (pluggy's
``check_pending``), with the plugin's name.
"""
from __future__ import annotations

import pluggy

from .roles import Commands, Registrar

hookspec = pluggy.HookspecMarker("nkauto")


@hookspec
def nkauto_register_leaves(registry: Registrar) -> None:
    """Leaf behaviour types usable by name in mission YAML trees.

    ``registry.add(name, LeafClass, level=..., params={name: spec}, doc=...)``; the factory (usually
    an :class:`nkauto.api.Leaf` subclass) gets ``Build(name=label, options=arguments, ctx=run)``.
    """


@hookspec
def nkauto_register_strategies(registry: Registrar) -> None:
    """ISC strategy steps: leaf types usable only inside ``isc.strategies`` trees (as leaves)."""


@hookspec
def nkauto_register_rover_interfaces(registry: Registrar) -> None:
    """Rover interfaces (the simulated world, or a hardware adapter): parts satisfying
    :class:`nkauto.api.RoverInterface`, built with ``Build(name, options, mission, rng)``."""


@hookspec
def nkauto_register_localisers(registry: Registrar) -> None:
    """Localisers: :class:`nkauto.api.Localiser` (``fix(rover, t_s) -> Fix``); optionally also
    :class:`nkauto.api.SequenceLocaliser` for ``nkauto localise``."""


@hookspec
def nkauto_register_perceptions(registry: Registrar) -> None:
    """Perception methods (active marker, passive feature): :class:`nkauto.api.Perception`."""


@hookspec
def nkauto_register_planners(registry: Registrar) -> None:
    """Path planners: :class:`nkauto.api.Planner` (``plan(start, goal_xy, mission) -> PathPlan``);
    optionally also :class:`nkauto.api.TerrainPlanner` to plan on the ground's terrain model."""


@hookspec
def nkauto_register_terrain_models(registry: Registrar) -> None:
    """Ground terrain-modelling methods (stereo panorama -> DEM): :class:`nkauto.api.TerrainModel`.
    ``Build.options`` holds the method's option overrides (``nkauto terrain --option``)."""


@hookspec
def nkauto_register_fault_types(registry: Registrar) -> None:
    """Fault kinds usable in ``faults:``: :class:`nkauto.api.Fault` subclasses, built with
    ``Build(name=kind, options=parameters)``."""


@hookspec
def nkauto_register_hypotheses(registry: Registrar) -> None:
    """ISC fault hypotheses: :class:`nkauto.api.Hypothesis` (``category``, ``alarm``,
    ``evaluate(window, ctx) -> Evidence | None``); strategies name them in their ``hypotheses``
    guard. See docs/isc.md."""


@hookspec
def nkauto_add_commands(commands: Commands) -> None:
    """Subcommands of the ``nkauto`` command line: ``commands.add(name, help, run)`` (and
    ``commands.add_bench`` for ``nkauto bench NAME``) return an argparse parser to add options
    to; ``run(args)`` returns the exit status. Like pytest's ``pytest_addoption``."""
