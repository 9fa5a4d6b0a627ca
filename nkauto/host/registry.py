"""Named factories contributed by plugins, one registry per role (like BehaviorTree.CPP's factory).

The plugin host sets :data:`CURRENT_PLUGIN` while a plugin's hook runs, so every entry knows
which plugin added it; ``nkauto plugins`` shows that. :meth:`Registry.make` is the one
place where a part is built: the factory is called with a :class:`~nkauto.contract.build.Build`
and what it returns is checked against the role's Protocol.
"""
from __future__ import annotations

import contextvars
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from nkauto.contract.build import Build
from nkauto.contract.roles import ROLE_PROTOCOLS
from nkauto.errors import Mark, MissionError, UserError, did_you_mean

#: the plugin whose hook is running (set by the plugin host around each plugin's hook call)
CURRENT_PLUGIN: contextvars.ContextVar[str] = contextvars.ContextVar("nkauto_current_plugin", default="?")


@dataclass
class Entry:
    """One registered factory: its name, the plugin that added it, its level (leaves), its
    parameter specs (checked before the factory is called) and a one-line doc."""

    name: str
    factory: Callable[[Build], Any]
    plugin: str
    level: str | None = None
    params: dict[str, Any] = field(default_factory=dict)
    doc: str = ""


class PartRefused(UserError):
    """A factory raised, or built a part that does not satisfy its role's Protocol."""


class Registry:
    """Name -> :class:`Entry` for one role of plugin contribution."""

    def __init__(self, kind: str):
        self.kind = kind
        self.entries: dict[str, Entry] = {}
        self.conflicts: list[str] = []
        #: plugin name -> registration order (set by the host): on a name clash the plugin
        #: registered first keeps the name, whatever order the hooks are called in
        self.rank: dict[str, int] = {}
        #: the host's plugins that failed to load or register (set by the host)
        self.load_errors: list[str] = []

    def add(self, name: str, factory: Callable[[Build], Any], *, level: str | None = None,
            params: Mapping[str, Any] | None = None, doc: str = "") -> None:
        """Register ``factory`` under ``name``; the first plugin to claim a name keeps it."""
        if not isinstance(name, str) or not name:
            raise TypeError(f"a {self.kind} needs a non-empty string name, got {name!r}")
        if not callable(factory):
            raise TypeError(f"{self.kind} '{name}': the factory must be callable, got {type(factory).__name__}")
        plugin = CURRENT_PLUGIN.get()
        old = self.entries.get(name)
        if old is not None:
            first, later = (old.plugin, plugin) if self._first(old.plugin, plugin) else (plugin, old.plugin)
            self.conflicts.append(f"{self.kind} '{name}' from plugin '{later}' ignored: already provided by '{first}'")
            if first == old.plugin:
                return
        if not doc and factory.__doc__:
            doc = factory.__doc__.strip().splitlines()[0]
        self.entries[name] = Entry(name, factory, plugin, level, dict(params or {}), doc)

    def _first(self, a: str, b: str) -> bool:
        """Whether plugin ``a`` was registered before plugin ``b``."""
        return self.rank.get(a, len(self.rank)) <= self.rank.get(b, len(self.rank))

    def __contains__(self, name: object) -> bool:
        return name in self.entries

    def get(self, name: str, mark: Mark | None = None) -> Entry:
        """The entry for ``name``, or a located error with a did-you-mean."""
        try:
            return self.entries[name]
        except KeyError:
            known = ", ".join(sorted(self.entries)) or "none installed"
            hint = did_you_mean(name, self.entries)
            if self.load_errors:   # the name may be a broken plugin's: say so without -v
                more = f" and {len(self.load_errors) - 1} more" if len(self.load_errors) > 1 else ""
                broken = f"{self.load_errors[0]}{more} (is '{name}' its?)"
                hint = f"{hint}; {broken}" if hint else broken
            raise MissionError(f"unknown {self.kind} '{name}' (known: {known})", mark, hint) from None

    def names(self) -> list[str]:
        return sorted(self.entries)

    def make(self, name: str, build: Build, mark: Mark | None = None) -> Any:
        """Build the part registered as ``name`` and check it against the role's Protocol."""
        entry = self.get(name, mark)
        try:
            part = entry.factory(build)
        except UserError:
            raise
        except Exception as exc:
            raise PartRefused(f"plugin '{entry.plugin}' could not create {self.kind} '{name}': "
                              f"{type(exc).__name__}: {exc}") from exc
        check_role(self.kind, part, entry)
        return part


def check_role(kind: str, part: Any, entry: Entry) -> None:
    """A clear error when ``part`` lacks what the role's Protocol names."""
    protocol = ROLE_PROTOCOLS.get(kind)
    if protocol is None or isinstance(part, protocol):
        return
    wanted = [n for n in _protocol_members(protocol) if not hasattr(part, n)]
    raise PartRefused(f"plugin '{entry.plugin}': {kind} '{entry.name}' is a {type(part).__name__} without "
                      f"{', '.join(wanted) or 'the members'} of nkauto.api.{protocol.__name__}")


def _protocol_members(protocol: Any) -> list[str]:
    names: set[str] = set()
    for cls in protocol.__mro__:
        if cls is object or cls.__name__ in ("Protocol", "Generic"):
            continue
        names.update(n for n in vars(cls) if not n.startswith("_"))
        names.update(getattr(cls, "__annotations__", {}))
    return sorted(names)
