"""Discovers plugins (entry-point group ``nkauto``), fills the registries, contains failures.

Every built-in feature is itself a plugin found this way, exactly as a third-party one.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from typing import Any, Iterable

import pluggy

from . import hookspecs
from .registry import Registry

log = logging.getLogger("nkauto.plugins")

ENTRY_POINT_GROUP = "nkauto"

#: registry kind -> the hook that fills it
REGISTRY_HOOKS: dict[str, str] = {
    "leaf type": "nkauto_register_leaves",
    "rover interface": "nkauto_register_rover_interfaces",
    "localiser": "nkauto_register_localisers",
    "perception": "nkauto_register_perceptions",
    "planner": "nkauto_register_planners",
    "terrain model": "nkauto_register_terrain_models",
    "strategy": "nkauto_register_strategies",
    "fault type": "nkauto_register_fault_types",
    "hypothesis": "nkauto_register_hypotheses",
}


@dataclass
class PluginHost:
    """The plugin manager plus one registry per kind of contribution."""

    pm: pluggy.PluginManager
    registries: dict[str, Registry]
    load_errors: list[str] = field(default_factory=list)
    versions: dict[str, str] = field(default_factory=dict)  # plugin name -> distribution version

    def registry(self, kind: str) -> Registry:
        return self.registries[kind]

    def describe(self) -> list[dict[str, Any]]:
        """One record per plugin: its name, distribution and the hooks it implements."""
        rows = []
        for name, plugin in sorted(self.pm.list_name_plugin(), key=lambda np: np[0]):
            hooks = sorted(h.name for h in self.pm.get_hookcallers(plugin) or [])
            version = self.versions.get(name, "")
            provides = {kind: [e.name for e in reg.entries.values() if e.plugin == name]
                        for kind, reg in self.registries.items()}
            rows.append({"name": name, "version": version, "hooks": hooks,
                         "provides": {k: v for k, v in provides.items() if v}})
        return rows

    def conflicts(self) -> list[str]:
        return [c for reg in self.registries.values() for c in reg.conflicts]


def create_host(extra_plugins: Iterable[tuple[str, object]] = (), *, discover: bool = True) -> PluginHost:
    """Load the installed plugins (and ``extra_plugins``, e.g. from a test) into a host."""
    pm = pluggy.PluginManager(ENTRY_POINT_GROUP)
    pm.add_hookspecs(hookspecs)
    load_errors: list[str] = []
    versions: dict[str, str] = {}
    if discover:
        for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
            if pm.has_plugin(ep.name):
                continue
            try:
                pm.register(ep.load(), name=ep.name)
                if ep.dist is not None:
                    versions[ep.name] = f"{ep.dist.name} {ep.dist.version}"
            except Exception as exc:  # a broken plugin must not stop the others
                msg = f"plugin '{ep.name}' failed to load: {type(exc).__name__}: {exc}"
                log.warning(msg)
                load_errors.append(msg)
    for name, plugin in extra_plugins:
        pm.register(plugin, name=name)
    registries = {kind: Registry(kind) for kind in REGISTRY_HOOKS}
    for kind, hook_name in REGISTRY_HOOKS.items():
        registry = registries[kind]
        for impl in getattr(pm.hook, hook_name).get_hookimpls():
            registry.current_plugin = impl.plugin_name
            try:
                impl.function(registry=registry)
            except Exception as exc:
                msg = f"plugin '{impl.plugin_name}' failed in {hook_name}: {type(exc).__name__}: {exc}"
                log.warning(msg)
                load_errors.append(msg)
        registry.current_plugin = "?"
    return PluginHost(pm, registries, load_errors, versions)
