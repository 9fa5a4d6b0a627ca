"""nkauto's built-in behaviours, registered through the same hooks a third-party plugin uses.

- leaf types of every control level (:mod:`.actuation`, :mod:`.action`, :mod:`.piloting`, :mod:`.task`);
- the ISC strategy steps (:mod:`.strategies`) and fault hypotheses (:mod:`.hypotheses`);
- fault types that act on the lander side rather than on physics (:mod:`.faults`).
"""
from __future__ import annotations

from nkauto.api import Registrar, hookimpl
from nkauto_builtin import (
    action,
    actuation,
    faults,
    hypotheses,
    piloting,
    strategies,
    task,
)

NKAUTO_API = "1.0"


@hookimpl
def nkauto_register_leaves(registry: Registrar) -> None:
    for module in (actuation, action, piloting, task):
        module.register(registry)


@hookimpl
def nkauto_register_strategies(registry: Registrar) -> None:
    strategies.register(registry)


@hookimpl
def nkauto_register_fault_types(registry: Registrar) -> None:
    faults.register(registry)


@hookimpl
def nkauto_register_hypotheses(registry: Registrar) -> None:
    hypotheses.register(registry)
