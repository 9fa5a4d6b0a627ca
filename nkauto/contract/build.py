"""The one factory convention: every plugin factory takes a :class:`Build` and returns the part.

``registry.add(name, factory, params=..., ...)`` in every ``nkauto_register_*`` hook; the host
checks the mission's options (or a leaf's arguments, or a fault's parameters) against ``params``
and calls ``factory(Build(...))``. A class whose ``__init__`` takes a Build (every
:class:`nkauto.api.Leaf` and :class:`nkauto.api.Fault`) is its own factory.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from ..mission.model import Mission
    from ..tree.context import RunContext


def _default_rng() -> np.random.Generator:
    return np.random.default_rng(0)


@dataclass(frozen=True)
class Build:
    """What a factory is given.

    - ``name``: the registered name (a leaf: its label in the tree, e.g. ``rotate_to(heading_deg=90)``;
      a fault: its kind);
    - ``options``: the values checked against the entry's ``params``, in SI units, defaults filled in
      (a leaf's arguments, a fault's parameters, a plugin's ``plugins.options``);
    - ``mission``: the mission, or None where a part is built outside one (``nkauto localise``,
      ``nkauto terrain``);
    - ``rng``: a generator seeded for this part of this run;
    - ``ctx``: the run (leaves and strategy steps), else None.
    """

    name: str
    options: Mapping[str, Any] = field(default_factory=dict)
    mission: Mission | None = None
    rng: np.random.Generator = field(default_factory=_default_rng)
    ctx: RunContext | None = None
