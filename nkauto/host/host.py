"""Discovers plugins (entry-point group ``nkauto``), checks them, fills the registries.

Every built-in feature is itself a plugin found this way, exactly as a third-party one. A plugin is
refused, with one line naming it, when it fails to import, declares an incompatible API version
(``NKAUTO_API``, :mod:`nkauto.contract.version`), implements a hook that does not exist (a
misspelled ``nkauto_register_leafs``: pluggy's ``check_pending``) or a hook with the wrong
arguments. The others load regardless.

Hooks are called through pluggy's hook caller (``pm.hook.nkauto_register_leaves(registry=...)``),
so hook wrappers, tracing and call monitoring work as in pytest. Each plugin is registered as a
:class:`_Contained` copy whose hook implementations note which plugin is calling
(:data:`~nkauto.host.registry.CURRENT_PLUGIN`, so every entry records the plugin that added it) and
contain what the plugin raises (recorded with its name; the other plugins' implementations run).
"""
from __future__ import annotations

import functools
import inspect
import logging
import types
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from typing import Any, cast

import pluggy

from nkauto.contract import hookspecs
from nkauto.contract.version import API_VERSION, DECLARATION, compatibility_problem
from nkauto.errors import UserError, did_you_mean

from .registry import CURRENT_PLUGIN, Registry

log = logging.getLogger("nkauto.plugins")

ENTRY_POINT_GROUP = "nkauto"
HOOK_PREFIX = "nkauto_"
#: pluggy's marker attribute of a hook implementation (``HookimplMarker("nkauto")``)
_IMPL_MARK = f"{ENTRY_POINT_GROUP}_impl"

#: registry kind (role) -> the hook that fills it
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
#: every hook of the contract
HOOK_NAMES = sorted(n for n in vars(hookspecs) if n.startswith(HOOK_PREFIX))


class _PluginManager(pluggy.PluginManager):
    """pluggy's manager, with pytest's rule that any callable named ``nkauto_*`` is meant as a
    hook implementation: a misspelled hook is then caught even without ``@hookimpl``."""

    def parse_hookimpl_opts(self, plugin: Any, name: str) -> pluggy.HookimplOpts | None:
        opts = super().parse_hookimpl_opts(plugin, name)
        if opts is None and name.startswith(HOOK_PREFIX) and callable(getattr(plugin, name, None)):
            opts = cast(pluggy.HookimplOpts, {})  # pluggy fills in the defaults (normalize_hookimpl_opts)
        return opts


@dataclass
class PluginHost:
    """The plugin manager plus one registry per role."""

    pm: pluggy.PluginManager
    registries: dict[str, Registry]
    load_errors: list[str] = field(default_factory=list)  # refused plugins and failed hooks
    warnings: list[str] = field(default_factory=list)  # loaded, but something to say
    versions: dict[str, str] = field(default_factory=dict)  # plugin name -> distribution version
    api_versions: dict[str, str] = field(default_factory=dict)  # plugin name -> the API it declares

    def registry(self, kind: str) -> Registry:
        """The registry of one kind of part ("rover interface", "localiser", "leaf type", ...)."""
        try:
            return self.registries[kind]
        except KeyError:
            raise UserError(f"no registry of {kind!r} parts (there are: {', '.join(sorted(self.registries))})") \
                from None

    def describe(self) -> list[dict[str, Any]]:
        """One record per plugin: its name, distribution, the API it declares, its hooks and what
        it provides."""
        rows = []
        for name, plugin in sorted(self.pm.list_name_plugin(), key=lambda np: np[0]):
            hooks = sorted(h.name for h in self.pm.get_hookcallers(plugin) or [])
            provides = {kind: [e.name for e in reg.entries.values() if e.plugin == name]
                        for kind, reg in self.registries.items()}
            rows.append({"name": name, "version": self.versions.get(name, ""),
                         "api": self.api_versions.get(name, ""), "hooks": hooks,
                         "provides": {k: v for k, v in provides.items() if v}})
        return rows

    def conflicts(self) -> list[str]:
        return [c for reg in self.registries.values() for c in reg.conflicts]

    def problems(self) -> list[str]:
        """Everything ``nkauto plugins`` and ``nkauto validate`` should report."""
        return self.load_errors + self.conflicts() + self.warnings

    def contained_failure(self, plugin: str, hook_name: str, exc: BaseException) -> None:
        msg = f"plugin '{plugin}' failed in {hook_name}: {type(exc).__name__}: {exc}"
        log.warning(msg)
        self.load_errors.append(msg)


def _contained_impl(host: PluginHost, plugin: str, hook_name: str, function: Callable[..., Any]) -> Callable[..., Any]:
    """``function`` (a plain hook implementation) run with :data:`CURRENT_PLUGIN` set to
    ``plugin`` and its exceptions recorded instead of raised. pluggy reads the argument names and
    the ``@hookimpl`` options through ``functools.wraps``."""

    @functools.wraps(function)
    def call(*args: Any, **kwargs: Any) -> Any:
        token = CURRENT_PLUGIN.set(plugin)
        try:
            return function(*args, **kwargs)
        except Exception as exc:  # a broken plugin must not stop the others
            host.contained_failure(plugin, hook_name, exc)
            return None
        finally:
            CURRENT_PLUGIN.reset(token)

    return call


def _contained(host: PluginHost, name: str, plugin: Any) -> types.ModuleType:
    """What is registered with pluggy for ``plugin``: a module holding its hook implementations,
    each plain one contained (:func:`_contained_impl`); hook wrappers are kept as they are."""
    copy = types.ModuleType(f"nkauto_plugin_{name}")
    copy.__doc__ = getattr(plugin, "__doc__", None)
    for attr in dir(plugin):
        if not attr.startswith(HOOK_PREFIX):
            continue
        value = getattr(plugin, attr)
        if not callable(value):
            continue
        opts = getattr(value, _IMPL_MARK, {}) or {}
        wrapper = opts.get("wrapper") or opts.get("hookwrapper") or inspect.isgeneratorfunction(value)
        setattr(copy, attr, value if wrapper else _contained_impl(host, name, attr, value))
    return copy


def _refusal(name: str, plugin: Any) -> str | None:
    """Why ``plugin`` may not load (its API declaration, its hooks), or None."""
    declared = getattr(plugin, DECLARATION, None)
    if declared is not None:
        problem = compatibility_problem(declared)
        if problem is not None:
            return f"plugin '{name}' refused: it {problem}"
    for hook_name in sorted(n for n in dir(plugin) if n.startswith(HOOK_PREFIX)):
        if hook_name not in HOOK_NAMES and callable(getattr(plugin, hook_name, None)):
            hint = did_you_mean(hook_name, HOOK_NAMES)
            return (f"plugin '{name}' refused: it implements '{hook_name}', which is no nkauto hook"
                    f"{' (' + hint + ')' if hint else ''}; hooks: docs/plugins.md")
    return None


def _register(host: PluginHost, name: str, plugin: Any) -> bool:
    why = _refusal(name, plugin)
    if why is None:
        copy = _contained(host, name, plugin)
        try:
            host.pm.register(copy, name=name)
            host.pm.check_pending()
        except (pluggy.PluginValidationError, ValueError) as exc:
            if host.pm.is_registered(copy):
                host.pm.unregister(copy)
            why = f"plugin '{name}' refused: {exc}"
    if why is not None:
        log.warning(why)
        host.load_errors.append(why)
        return False
    declared = getattr(plugin, DECLARATION, None)
    if declared is None:
        host.warnings.append(f"plugin '{name}' declares no {DECLARATION} (the API version it needs); "
                             f"assumed compatible with API {API_VERSION}")
    else:
        host.api_versions[name] = str(declared)
    return True


def create_host(extra_plugins: Iterable[tuple[str, object]] = (), *, discover: bool = True) -> PluginHost:
    """Load the installed plugins (and ``extra_plugins``, e.g. from a test) into a host."""
    pm = _PluginManager(ENTRY_POINT_GROUP)
    pm.add_hookspecs(hookspecs)
    registries = {kind: Registry(kind) for kind in REGISTRY_HOOKS}
    host = PluginHost(pm, registries)
    if discover:
        for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
            if pm.has_plugin(ep.name):
                continue
            try:
                plugin = ep.load()
            except Exception as exc:  # a broken plugin must not stop the others
                msg = f"plugin '{ep.name}' failed to load: {type(exc).__name__}: {exc}"
                log.warning(msg)
                host.load_errors.append(msg)
                continue
            if _register(host, ep.name, plugin) and ep.dist is not None:
                host.versions[ep.name] = f"{ep.dist.name} {ep.dist.version}"
    for name, plugin in extra_plugins:
        _register(host, name, plugin)
    rank = {name: k for k, (name, _) in enumerate(pm.list_name_plugin())}
    for kind, hook_name in REGISTRY_HOOKS.items():
        registries[kind].rank = rank
        registries[kind].load_errors = host.load_errors   # an unknown name says what failed to load
        getattr(pm.hook, hook_name)(registry=registries[kind])
    return host
