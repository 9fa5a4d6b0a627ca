"""The six control levels, lowest to highest (seed §2; DESIGN.md).

A routine at level L may use leaves of level <= L and routines of level < L, plus
composites and decorators, which belong to no level.
"""
from __future__ import annotations

LEVELS: tuple[str, ...] = (
    "actuation",
    "action",
    "piloting",
    "task",
    "activity",
    "compound_task",
)

_RANK = {name: i for i, name in enumerate(LEVELS)}


def rank(level: str) -> int:
    """Position of ``level`` in the hierarchy (0 = actuation)."""
    return _RANK[level]


def leaf_allowed(routine_level: str, leaf_level: str) -> bool:
    """A leaf may be used by a routine of its own level or any higher one."""
    return _RANK[leaf_level] <= _RANK[routine_level]


def routine_allowed(routine_level: str, callee_level: str) -> bool:
    """A routine may call only routines of strictly lower levels."""
    return _RANK[callee_level] < _RANK[routine_level]
