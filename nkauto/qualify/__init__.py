"""Qualification of a mission's routines before uplink (seed section 2, the preparation phase).

``nkauto qualify MISSION`` runs every routine bottom up in worst-case scenarios in the pymunk
world and writes a record per routine (:mod:`.records`); a routine's record stands while its hash
(:mod:`.graph`: its definition, the routines it calls, the leaf plugins' versions) is unchanged.
The space link asks :func:`uplink_check` before it sends a compound task. See docs/qualification.md.
"""
from nkauto.qualify.graph import RoutineGraph
from nkauto.qualify.records import (
    load_records,
    records_path,
    save_records,
    stale_routines,
    uplink_check,
)

__all__ = ["RoutineGraph", "load_records", "records_path", "save_records", "stale_routines", "uplink_check",
           "qualify_mission"]


def qualify_mission(*args, **kwargs):
    """See :func:`nkauto.qualify.run.qualify_mission` (imported lazily: it pulls in the runner)."""
    from nkauto.qualify.run import qualify_mission as run

    return run(*args, **kwargs)
