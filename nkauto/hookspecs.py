"""The plugin contract: every hook a plugin may implement.

Plugins register through the ``nkauto`` entry-point group and import only :mod:`nkauto.api`.
Each ``nkauto_register_*`` hook receives a registry and adds named implementations to it;
the host calls each plugin's hook on its own so that it knows which plugin added what,
and so that one broken plugin cannot stop the others from loading.
"""
from __future__ import annotations

import pluggy

hookspec = pluggy.HookspecMarker("nkauto")


@hookspec
def nkauto_register_leaves(registry):
    """Add leaf behaviour types usable by name in mission YAML.

    ``registry.add(name, factory, level=..., params={name: spec}, doc=...)`` where
    ``factory(name, args, ctx)`` returns a ``py_trees.behaviour.Behaviour``.
    """


@hookspec
def nkauto_register_rover_interfaces(registry):
    """Add rover interfaces (the simulated world, or a hardware adapter).

    ``registry.add(name, factory, params=..., doc=...)``; ``factory(mission, options, rng)``
    returns an object implementing :class:`nkauto.api.RoverInterface`.
    """


@hookspec
def nkauto_register_localisers(registry):
    """Add localisers: ``factory(mission, options, rng)`` -> object with ``fix(rover, t_s)``
    returning a :class:`nkauto.api.Fix`."""


@hookspec
def nkauto_register_perceptions(registry):
    """Add perception methods (active marker, passive feature): ``factory(mission, options, rng)``."""


@hookspec
def nkauto_register_planners(registry):
    """Add path planners: ``factory(mission, options, rng)`` -> object with
    ``plan(start_pose, goal_xy, mission)`` returning a :class:`nkauto.api.PathPlan`."""


@hookspec
def nkauto_register_terrain_models(registry):
    """Add ground terrain-modelling methods (stereo panorama -> DEM): ``registry.add(name, factory)``
    with ``factory(options: dict | None) -> model`` (options override the TerrainOptions /
    MatchOptions / DEMOptions fields; unknown names raise UserError) and ``model.build(panorama,
    rig, ptu, resolution_m, progress=None, extent=None, texture=True)`` returning a
    :class:`nkauto.api.TerrainResult` (DEM with NaN = unseen, the unseen mask, timings, method).
    ``nkauto terrain --method NAME`` picks one; see docs/terrain.md."""


@hookspec
def nkauto_register_strategies(registry):
    """Add ISC strategies as leaf types usable inside ``isc.strategies`` trees."""


@hookspec
def nkauto_register_fault_types(registry):
    """Add fault kinds usable in ``faults:``: ``factory(fault_def, params) -> Fault``."""


@hookspec
def nkauto_register_hypotheses(registry):
    """Add ISC fault hypotheses: ``registry.add(kind, factory, doc=...)`` where ``factory()``
    returns an object with ``category`` (systematic, unmodelled, unpredictable or measurement),
    ``alarm`` (a severity, or None: at that severity the driving leaves stop with ISC event
    ``discrepancy``, provided the pool has a strategy for the hypothesis; with
    ``alarm_needs_verified`` only once it is verified) and ``evaluate(window, ctx)`` -> ``nkauto.api.Evidence`` or None
    (this window cannot tell). ``window`` is a :class:`nkauto.api.WindowFeatures`.
    Strategies name hypothesis kinds in their ``hypotheses`` guard."""
