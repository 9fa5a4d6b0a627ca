"""Qualification records: one YAML file per mission, beside it, at
``<mission dir>/.qualification/<mission stem>.yaml``.

The file holds a ``context`` digest (what the worst-case scenarios were derived from: plugins and
their options, control settings, rover, the worst soil and slope) and, per routine: its hash, its
level, whether it qualified, the scenarios passed and failed with their key figures, when (UTC,
ISO 8601) and with which nkauto version. A record stands only while the routine's hash and the
context are unchanged; a routine whose record does not stand, or one of whose callees is stale,
is *stale*. Files are written atomically (:func:`nkauto.files.write_text_atomic`).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from nkauto import spec
from nkauto.files import read_checked, write_text_atomic
from nkauto.qualify.graph import RoutineGraph
from nkauto.yaml_source import plain

FORMAT = 1
RECORD_DIR = ".qualification"
RECORDS_SPEC = spec.Obj({"nkauto_qualification": spec.Enum([FORMAT], doc="the record format"),
                         "routines": spec.MapOf(spec.Obj({}, extra=spec.Raw()), default={})},
                        required=("nkauto_qualification",), extra=spec.Raw(),
                        doc="a mission's qualification records")

_HOST: Any = None


def _host(host: Any = None) -> Any:
    global _HOST
    if host is not None:
        return host
    if _HOST is None:
        from nkauto.host.host import create_host

        _HOST = create_host()
    return _HOST


def records_path(mission_path: str | Path) -> Path:
    """Where the records of the mission at ``mission_path`` live."""
    p = Path(mission_path)
    return p.parent / RECORD_DIR / f"{p.stem}.yaml"


def load_records(mission_path: str | Path) -> dict[str, Any]:
    """The records of a mission (``{}`` when it was never qualified). A damaged file is a
    :class:`UserError`."""
    path = records_path(mission_path)
    if not path.exists():
        return {}
    doc = plain(read_checked(path, RECORDS_SPEC, "qualification record file"))
    doc["routines"] = doc.get("routines") or {}
    return doc


def save_records(mission_path: str | Path, doc: dict[str, Any]) -> Path:
    """Write ``doc`` atomically beside the mission; returns the path."""
    path = records_path(mission_path)
    return write_text_atomic(path, yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=110))


def standing(graph: RoutineGraph, records: dict[str, Any], context: str | None) -> dict[str, str]:
    """Routine -> why it is stale, for every routine whose qualification does not stand
    (missing, changed, failed, another context, or a stale callee)."""
    recs = records.get("routines", {}) if records else {}
    same_context = context is None or records.get("context") == context
    why: dict[str, str] = {}
    for name in graph.order():
        node, rec = graph.nodes[name], recs.get(name)
        if rec is None:
            why[name] = "no record"
        elif rec.get("hash") != node.hash:
            why[name] = "changed since qualified"
        elif not same_context:
            why[name] = "mission limits or plugins changed"
        elif not rec.get("qualified"):
            why[name] = "did not qualify"
        else:
            stale_callees = [c for c in node.calls if c in why]
            if stale_callees:
                why[name] = f"uses stale {', '.join(stale_callees)}"
    return why


def stale_routines(mission_model: Any, records: dict[str, Any], host: Any = None) -> list[str]:
    """The routines of ``mission_model`` whose qualification does not stand, bottom up."""
    from nkauto.qualify.scenarios import context_digest

    graph = RoutineGraph(mission_model, _host(host))
    why = standing(graph, records, context_digest(mission_model))
    return [n for n in graph.order() if n in why]


def uplink_check(mission_model: Any, records: dict[str, Any], host: Any = None) -> list[str]:
    """The compound tasks of the mission's plan that are NOT qualified (empty: OK to uplink)."""
    stale = set(stale_routines(mission_model, records, host))
    out: list[str] = []
    for step in mission_model.plan:
        if step.routine in stale and step.routine not in out:
            out.append(step.routine)
    return out
