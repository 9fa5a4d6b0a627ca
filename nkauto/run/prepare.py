"""Checking a mission against the installed plugins before anything runs: the public loader that
every command uses (:func:`load_prepared`).

Every problem is a located :class:`~nkauto.errors.MissionError` (file:line:col) or a
:class:`~nkauto.errors.UserError`; nothing is simulated here.
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from nkauto.contract.build import Build
from nkauto.errors import Collected, MissionError, UserError
from nkauto.host.host import PluginHost, create_host
from nkauto.mission.loader import FAULT_TIMING_KEYS
from nkauto.spec import check_args, missing_files
from nkauto.tree.builder import TreeBuilder

#: plugin roles of a mission and the registry each is looked up in; None = optional
ROLES = {"rover": "rover interface", "localiser": "localiser", "planner": "planner", "perception": "perception"}
REQUIRED_ROLES = ("rover", "localiser", "planner")


@dataclass
class Prepared:
    """Everything a run needs, checked; nothing simulated yet."""

    mission: Any
    host: PluginHost
    faults: list[tuple[Any, Any]]  # (FaultDef, Fault instance)
    options: dict[str, dict[str, Any]]  # implementation name -> checked options


def plugin_choice(mission: Any, role: str) -> str | None:
    return mission.plugins.get(role)


def prepare(mission: Any, host: PluginHost, extra_faults: Iterable[Any] = ()) -> Prepared:
    """Check the mission against the installed plugins: implementations, options, routines,
    faults. Every independent problem is raised, together (:class:`~nkauto.errors.MissionErrors`,
    one located line each): each role's choice and options, the routines, strategies and plan
    steps, each fault."""
    options: dict[str, dict[str, Any]] = {}
    errors = Collected()
    chosen: set[str] = set()
    for role in ROLES:
        name = plugin_choice(mission, role)
        if name is not None:
            chosen.add(name)
        errors.run(_check_role, mission, host, role, options)
    for name in sorted(set(mission.plugin_options) - chosen):
        raw = mission.plugin_options[name]
        errors.run(_fail, f"plugins.options: '{name}' is not one of the chosen plugins "
                          f"({', '.join(sorted(chosen))})", getattr(raw, "mark", None))
    builder = TreeBuilder(mission, host.registry("leaf type"), host.registry("strategy"),
                          hypotheses=host.registry("hypothesis"))
    errors.run(builder.check)
    faults = []
    registry = host.registry("fault type")
    for fdef in list(mission.faults) + list(extra_faults):
        params = errors.run(check_fault, fdef, host)
        if params is not None:
            fault = errors.run(registry.make, fdef.kind, Build(fdef.kind, params, mission), fdef.mark)
            faults.append((fdef, fault))
    errors.raise_any()
    return Prepared(mission, host, faults, options)


def _fail(message: str, mark: Any) -> None:
    raise MissionError(message, mark)


def _check_role(mission: Any, host: PluginHost, role: str, options: dict[str, dict[str, Any]]) -> None:
    """The plugin chosen for ``role``: installed, its options valid and its files present
    (into ``options``); raises a located :class:`MissionError`."""
    kind = ROLES[role]
    name = plugin_choice(mission, role)
    plugin_marks = getattr(mission, "plugin_marks", {}) or {}
    if name is None:
        if role in REQUIRED_ROLES:
            raise MissionError(f"plugins: no '{role}' chosen (available: "
                               f"{', '.join(host.registry(kind).names()) or 'none'})",
                               getattr(mission, "plugins_mark", None))
        return
    base = Path(mission.path).parent if getattr(mission, "path", None) else None   # of relative file options
    entry = host.registry(kind).get(name, plugin_marks.get(role))
    raw = mission.plugin_options.get(name)
    options[name] = check_args(f"options of {kind} '{name}'", entry.params, raw,
                               getattr(raw, "mark", plugin_marks.get(role)),
                               lambda pspec, v, m: pspec.check(v, m))
    for text, mark in missing_files(entry.params, raw, options[name], base) if base else ():
        raise MissionError(f"options of {kind} '{name}': {text}", mark or getattr(raw, "mark", None))


def check_fault(fdef: Any, host: PluginHost) -> dict[str, Any]:
    """A fault's kind and parameters checked against the installed fault types; its parameters
    in SI. Raises a located :class:`MissionError`."""
    entry = host.registry("fault type").get(fdef.kind, fdef.mark)
    return check_args(f"fault '{fdef.kind}'", entry.params, fdef.params, fdef.mark,
                      lambda pspec, v, m: pspec.check(v, m), also=FAULT_TIMING_KEYS)



def load_prepared(mission_path: str | Path, faults_path: str | Path | None = None,
                  host: PluginHost | None = None) -> Prepared:
    """Load a mission file (and an extra fault file) and check it against the installed plugins
    (or ``host``): what ``nkauto validate`` checks, and what every command that runs a mission
    starts with."""
    from nkauto.mission import load_faults, load_mission

    path = Path(mission_path)
    if not path.is_file():
        raise UserError(f"{mission_path}: no such mission file")
    mission = load_mission(path)
    extra = []
    if faults_path is not None:
        if not Path(faults_path).is_file():
            raise UserError(f"{faults_path}: no such fault file")
        extra = load_faults(Path(faults_path))
    return prepare(mission, host or create_host(), extra)
