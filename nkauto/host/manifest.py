"""The node manifest: what every registered part takes and does, for tools and reference pages.

``nkauto plugins --json`` prints it (like Groot2's node palette: role, level, ports), ``nkauto
plugins --doc DIR`` writes one Markdown reference page per role from it. Each part gives its
role, plugin, level (leaves), one-line doc, parameters (unit, default as a mission writes it,
required, doc, JSON Schema) and, for leaves, the blackboard keys it reads and writes.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from nkauto.mission.format import SITE, SITES
from nkauto.spec import Spec

#: reference page file name per registry kind
PAGE_NAMES = {"leaf type": "leaves", "strategy": "strategy-steps", "rover interface": "rovers",
              "localiser": "localisers", "perception": "perceptions", "planner": "planners",
              "terrain model": "terrain-models", "fault type": "fault-types", "hypothesis": "hypotheses"}


def parameter(name: str, pspec: Any) -> dict[str, Any]:
    """One parameter: name, unit, default (as a mission writes it), required, doc, schema."""
    if pspec in (SITE, SITES):
        return {"name": name, "unit": None, "required": True, "default": None,
                "doc": "a site name of the mission" if pspec == SITE else "site names of the mission",
                "schema": {"type": "string"} if pspec == SITE else {"type": "array", "items": {"type": "string"}}}
    if not isinstance(pspec, Spec):
        return {"name": name, "unit": None, "required": True, "default": None, "doc": "", "schema": {}}
    schema = pspec.json_schema()
    return {"name": name, "unit": getattr(pspec, "unit", None), "required": not pspec.has_default,
            "default": schema.get("default"), "doc": pspec.doc, "schema": schema}


def node(kind: str, entry: Any) -> dict[str, Any]:
    """The manifest record of one registry entry."""
    factory = entry.factory
    return {"name": entry.name, "role": kind, "plugin": entry.plugin, "level": entry.level, "doc": entry.doc,
            "parameters": [parameter(n, p) for n, p in entry.params.items()],
            "reads": list(getattr(factory, "reads", ()) or ()) if isinstance(factory, type) else [],
            "writes": list(getattr(factory, "writes", ()) or ()) if isinstance(factory, type) else []}


def manifest(host: Any) -> list[dict[str, Any]]:
    """Every registered part of ``host``, by role then name."""
    return [node(kind, registry.entries[name]) for kind, registry in host.registries.items()
            for name in sorted(registry.entries)]


def _cell(text: Any) -> str:
    return str(text if text not in (None, "") else "—").replace("|", "\\|").replace("\n", " ")


def reference_page(kind: str, nodes: list[dict[str, Any]]) -> str:
    """A Markdown reference page for the parts of one role."""
    lines = [f"# {kind.capitalize()} reference", "",
             f"Made by `nkauto plugins --doc` from the installed plugins: {len(nodes)} {kind}(s).", ""]
    for n in nodes:
        lines += [f"## `{n['name']}`", "", f"{n['doc'] or '(no doc)'}", "",
                  f"Plugin `{n['plugin']}`" + (f", level `{n['level']}`" if n["level"] else "") + ".", ""]
        if n["reads"] or n["writes"]:
            lines += [f"Blackboard: reads {', '.join(f'`{k}`' for k in n['reads']) or 'nothing'}; "
                      f"writes {', '.join(f'`{k}`' for k in n['writes']) or 'nothing'}.", ""]
        if n["parameters"]:
            lines += ["| parameter | unit | default | doc |", "|---|---|---|---|"]
            for p in n["parameters"]:
                default = "required" if p["required"] else _cell(p["default"])
                lines.append(f"| `{p['name']}` | {_cell(p['unit'])} | {default} | {_cell(p['doc'])} |")
            lines.append("")
        else:
            lines += ["No parameters.", ""]
    return "\n".join(lines)


def write_reference(host: Any, directory: Path) -> list[Path]:
    """One page per role with at least one part, plus an index; returns the files written."""
    directory.mkdir(parents=True, exist_ok=True)
    nodes = manifest(host)
    written = []
    index = ["# Node reference", "", "Made by `nkauto plugins --doc` from the installed plugins.", ""]
    for kind, page in PAGE_NAMES.items():
        mine = [n for n in nodes if n["role"] == kind]
        if not mine:
            continue
        path = directory / f"{page}.md"
        path.write_text(reference_page(kind, mine))
        written.append(path)
        index.append(f"- [{kind}]({page}.md): {', '.join(n['name'] for n in mine)}")
    (directory / "README.md").write_text("\n".join(index) + "\n")
    written.append(directory / "README.md")
    return written
