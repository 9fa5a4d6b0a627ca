"""Each run's own blackboard: a namespace of py_trees' blackboard that no other run sees.

py_trees keeps one blackboard store per process. A run's behaviours attach their clients in the
run's namespace (``/run<N>``) and use relative keys (:mod:`nkauto.contract.keys`), so two runs in
one process (a campaign worker, a test session) share no state; :meth:`RunBlackboard.close`
unregisters the run's clients and deletes its keys when the run ends.
"""
from __future__ import annotations

import itertools
from typing import Any

import py_trees
from py_trees.blackboard import Blackboard, Client

_runs = itertools.count(1)
_UNSET = object()


class RunBlackboard:
    """The blackboard namespace of one run."""

    def __init__(self) -> None:
        self.namespace = f"/run{next(_runs)}"
        self._seen: dict[str, Any] = {}  # key -> the object it held at the last changes()

    def client(self, behaviour: py_trees.behaviour.Behaviour, name: str | None = None) -> Client:
        """A client for ``behaviour`` in this run's namespace (attached to it, as py_trees does)."""
        return behaviour.attach_blackboard_client(name=name or behaviour.name, namespace=self.namespace)

    def get(self, key: str, default: Any = None) -> Any:
        """The value of ``key`` (relative, e.g. ``nav/fix``) in this run, ``default`` if unset."""
        return Blackboard.storage.get(self.absolute(key), default)

    def absolute(self, key: str) -> str:
        return Blackboard.absolute_name(self.namespace, key.lstrip("/"))

    def keys(self) -> dict[str, Any]:
        """Every key of this run (relative) with its value."""
        prefix = self.namespace + "/"
        return {k[len(prefix):]: v for k, v in Blackboard.storage.items() if k.startswith(prefix)}

    def changes(self) -> tuple[list[tuple[str, Any]], list[str]]:
        """``([(key, value) set or replaced], [keys removed])`` since the last call (relative keys).
        A key counts as changed when it holds another object (a value changed in place is not
        seen); cheap enough to call after every tick."""
        prefix = self.namespace + "/"
        cut = len(prefix)
        seen: dict[str, Any] = self._seen
        now: dict[str, Any] = {}
        changed: list[tuple[str, Any]] = []
        added = 0
        for k, v in Blackboard.storage.items():
            if k.startswith(prefix):
                key = k[cut:]
                now[key] = v
                old = seen.get(key, _UNSET)
                if old is not v:
                    changed.append((key, v))
                    added += old is _UNSET
        # every key still there accounts for len(now) - added of the old ones: the rest went away
        removed = [key for key in seen if key not in now] if len(now) - added < len(seen) else []
        self._seen = now
        return changed, removed

    def close(self, root: py_trees.behaviour.Behaviour | None = None) -> None:
        """Unregister the clients of ``root``'s behaviours and delete this run's keys."""
        clients: list[Client] = []
        if root is not None:
            for node in root.iterate():
                clients.extend(node.blackboards)
        for client in clients:
            if client.unique_identifier in Blackboard.clients:
                client.unregister(clear=False)
        prefix = self.namespace + "/"
        for key in [k for k in Blackboard.storage if k.startswith(prefix)]:
            del Blackboard.storage[key]
            Blackboard.metadata.pop(key, None)
