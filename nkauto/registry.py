"""Named implementations contributed by plugins (a factory, like BehaviorTree.CPP's).

One :class:`Registry` per kind of thing (leaves, localisers, planners, ...). The plugin host
sets :attr:`Registry.current_plugin` while it calls a plugin's hook, so every entry knows
which plugin added it; ``nkauto plugins`` shows that.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

from .errors import MissionError, did_you_mean, Mark


@dataclass
class Entry:
    name: str
    factory: Callable[..., Any]
    plugin: str
    level: str | None = None
    params: dict[str, Any] = field(default_factory=dict)
    doc: str = ""


class Registry:
    """Name -> :class:`Entry` for one kind of plugin contribution."""

    def __init__(self, kind: str):
        self.kind = kind
        self.entries: dict[str, Entry] = {}
        self.conflicts: list[str] = []
        self.current_plugin = "?"

    def add(self, name: str, factory: Callable[..., Any], *, level: str | None = None,
            params: dict[str, Any] | None = None, doc: str = "") -> None:
        """Register ``factory`` under ``name``; the first plugin to claim a name keeps it."""
        if name in self.entries:
            self.conflicts.append(
                f"{self.kind} '{name}' from plugin '{self.current_plugin}' ignored: "
                f"already provided by '{self.entries[name].plugin}'")
            return
        if not doc and factory.__doc__:
            doc = factory.__doc__.strip().splitlines()[0]
        self.entries[name] = Entry(name, factory, self.current_plugin, level, dict(params or {}), doc)

    def __contains__(self, name: object) -> bool:
        return name in self.entries

    def get(self, name: str, mark: Mark | None = None) -> Entry:
        """The entry for ``name``, or a located error with a did-you-mean."""
        try:
            return self.entries[name]
        except KeyError:
            known = ", ".join(sorted(self.entries)) or "none installed"
            raise MissionError(f"unknown {self.kind} '{name}' (known: {known})", mark,
                               did_you_mean(name, self.entries)) from None

    def names(self) -> list[str]:
        return sorted(self.entries)
