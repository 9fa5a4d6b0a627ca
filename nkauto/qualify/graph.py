"""The dependency graph of a mission's routines and the hash that qualification records carry.

A routine *uses* leaf types (each provided by a plugin at a version), other routines, and - where
it has a ``with_recovery`` decorator - the ISC strategy pool. Its hash is sha256 over a canonical
JSON of:

- its own definition (name, level, params and tree as plain data; the ``doc`` string is left
  out: it changes nothing that runs);
- the hashes of the routines it calls (so a change propagates to every routine above);
- for each leaf type it uses: the leaf name, the plugin that provides it and that plugin's
  distribution version;
- with ``with_recovery``: the hash of the strategy pool (every strategy's guard and tree, and the
  leaves and strategy steps those trees use);
- the nkauto version (the core nodes: composites, decorators, the runner).

Editing one routine thus changes its own hash and that of every routine that calls it,
transitively, and nothing else.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

from nkauto import __version__, levels
from nkauto.tree.builder import COMPOSITES, DECORATORS
from nkauto.yaml_source import plain


def canonical(value: Any) -> str:
    """Canonical JSON (sorted keys, no whitespace) of plain data."""
    return json.dumps(plain(value), sort_keys=True, separators=(",", ":"), default=str)


def _sha(value: Any) -> str:
    return hashlib.sha256(canonical(value).encode()).hexdigest()


def named_nodes(tree: Any) -> list[str]:
    """The leaf-type and routine names a tree refers to (composites and decorators walked
    through), in order of appearance, without repeats."""
    out: list[str] = []

    def walk(node: Any) -> None:
        if isinstance(node, str):
            if node not in out:
                out.append(node)
            return
        if not isinstance(node, dict) or len(node) != 1:
            return
        (key, value), = node.items()
        if key in COMPOSITES:
            children = value.get("children") if isinstance(value, dict) else value
            for child in children or []:
                walk(child)
        elif key in ("inverter", "for_each_segment"):
            walk(value)
        elif key in DECORATORS:
            if isinstance(value, dict):
                walk(value.get("child"))
        elif key not in out:
            out.append(key)

    walk(tree)
    return out


def uses_recovery(tree: Any) -> bool:
    """True when the tree has a ``with_recovery`` decorator (it then runs the ISC pool)."""
    if isinstance(tree, dict):
        return "with_recovery" in tree or any(uses_recovery(v) for v in tree.values())
    if isinstance(tree, list):
        return any(uses_recovery(v) for v in tree)
    return False


@dataclass
class RoutineNode:
    """One routine in the graph: what it calls and uses, and its hash."""

    name: str
    level: str
    calls: list[str]  # routines it calls directly
    leaves: list[str]  # leaf types it uses directly, as "name (plugin version)"
    recovery: bool  # uses the ISC strategy pool
    hash: str = ""
    callers: list[str] = field(default_factory=list)


class RoutineGraph:
    """The routines of a mission, their direct dependencies and their hashes."""

    def __init__(self, mission: Any, host: Any):
        self.mission = mission
        self.host = host
        self.leaf_registry = host.registry("leaf type")
        self.step_registry = host.registry("strategy")
        self.nodes: dict[str, RoutineNode] = {}
        for r in mission.routines.values():
            names = named_nodes(r.tree)
            calls = [n for n in names if n in mission.routines]
            leaves = [self._leaf_id(n) for n in names if n not in mission.routines]
            self.nodes[r.name] = RoutineNode(r.name, r.level, calls, leaves, uses_recovery(r.tree))
        for node in self.nodes.values():
            for callee in node.calls:
                self.nodes[callee].callers.append(node.name)
        self.pool_hash = self._pool_hash()
        for name in self.order():
            self.nodes[name].hash = self._hash(name)

    def _leaf_id(self, name: str) -> str:
        registry = self.leaf_registry if name in self.leaf_registry else self.step_registry
        entry = registry.entries.get(name)
        if entry is None:
            return f"{name} (unknown)"
        version = self.host.versions.get(entry.plugin, "")
        return f"{name} ({entry.plugin} {version})".replace(" )", ")")

    def _pool_hash(self) -> str:
        items = []
        for s in self.mission.strategies:
            items.append({"name": s.name, "events": list(s.events), "max_attempts": s.max_attempts,
                          "category": s.category, "hypotheses": list(s.hypotheses),
                          "min_severity": s.min_severity, "max_remaining_m": s.max_remaining_m,
                          "cost": s.cost, "tree": plain(s.tree),
                          "uses": [self._leaf_id(n) for n in named_nodes(s.tree)]})
        return _sha(items)

    def _hash(self, name: str) -> str:
        r, node = self.mission.routines[name], self.nodes[name]
        doc = {"definition": {"name": r.name, "level": r.level, "params": plain(r.params), "tree": plain(r.tree)},
               "calls": {c: self.nodes[c].hash for c in sorted(node.calls)},
               "leaves": sorted(node.leaves),
               "pool": self.pool_hash if node.recovery else None,
               "nkauto": __version__}
        return _sha(doc)

    def order(self) -> list[str]:
        """Bottom up: callees before callers, then by level, then by library order."""
        index = {name: i for i, name in enumerate(self.mission.routines)}
        done: list[str] = []
        seen: set[str] = set()

        def visit(name: str, stack: tuple[str, ...]) -> None:
            if name in seen or name in stack:
                return
            for callee in self.nodes[name].calls:
                visit(callee, stack + (name,))
            seen.add(name)
            done.append(name)

        for name in sorted(self.nodes, key=lambda n: (levels.rank(self.nodes[n].level), index[n])):
            visit(name, ())
        return done

    def hashes(self) -> dict[str, str]:
        return {name: node.hash for name, node in self.nodes.items()}

    def above(self, name: str) -> set[str]:
        """Every routine that calls ``name``, directly or transitively."""
        out: set[str] = set()
        todo = list(self.nodes[name].callers)
        while todo:
            n = todo.pop()
            if n not in out:
                out.add(n)
                todo.extend(self.nodes[n].callers)
        return out
