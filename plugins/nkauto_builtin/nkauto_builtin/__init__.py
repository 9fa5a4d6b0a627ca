"""nkauto's built-in behaviours, registered through the same hooks a third-party plugin uses.

- leaf types of every control level (:mod:`.actuation`, :mod:`.action`, :mod:`.piloting`, :mod:`.task`);
- the minimal ISC strategy steps (:mod:`.strategies`);
- fault types that act on the lander side rather than on physics (:mod:`.faults`).
"""
from __future__ import annotations

from nkauto.api import hookimpl

from . import action, actuation, faults, piloting, strategies, task


@hookimpl
def nkauto_register_leaves(registry):
    for module in (actuation, action, piloting, task):
        module.register(registry)


@hookimpl
def nkauto_register_strategies(registry):
    strategies.register(registry)


@hookimpl
def nkauto_register_fault_types(registry):
    faults.register(registry)
