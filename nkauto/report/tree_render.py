"""Render any py_trees tree as text, Graphviz DOT or a self-laid-out SVG.

Nodes are identified by *paths*: the names from the root down joined with ``/``
(``"mission/approach/drive"``). Siblings that share a name get ``#k`` appended (``k`` = 0, 1,
... in child order, on every one of them), and ``%``, ``/`` and ``#`` inside a name are
written ``%25``, ``%2F`` and ``%23`` so that paths stay unique. Status maps
(``{path: "SUCCESS" | "FAILURE" | "RUNNING" | "INVALID"}``; py_trees ``Status`` members are
accepted too) use these paths as keys.

Nodes may carry two optional attributes set by the nkauto builder: ``nk_level`` (a control
level such as ``"task"``) and ``nk_kind`` (``"routine"``, ``"leaf"``, ...). Shapes follow the
py_trees class (sequence, selector, parallel, decorator, other composite, leaf).

The SVG writer does its own tidy-tree layout (leaves left to right, each parent centred over
its children, every subtree in its own horizontal band so boxes never overlap), so neither
graphviz nor pydot is needed. :func:`dot_to_svg` uses the ``dot`` binary when it is on PATH.
"""
from __future__ import annotations

import html
import re
import shutil
import subprocess
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import py_trees

__all__ = [
    "STATUS_COLOURS",
    "LEVEL_COLOURS",
    "node_list",
    "node_paths",
    "node_kind",
    "snapshot_statuses",
    "diff_statuses",
    "tree_to_text",
    "tree_to_dot",
    "tree_to_svg",
    "dot_available",
    "dot_to_svg",
]

STATUSES = ("SUCCESS", "FAILURE", "RUNNING", "INVALID")

#: status -> (fill, stroke)
STATUS_COLOURS: dict[str, tuple[str, str]] = {
    "SUCCESS": ("#c8e6c9", "#2e7d32"),
    "FAILURE": ("#ffcdd2", "#c62828"),
    "RUNNING": ("#bbdefb", "#1565c0"),
    "INVALID": ("#eeeeee", "#9e9e9e"),
}

#: control level -> (pale fill, strong accent)
LEVEL_COLOURS: dict[str, tuple[str, str]] = {
    "actuation": ("#f3e5f5", "#8e24aa"),
    "action": ("#ffe0b2", "#ef6c00"),
    "piloting": ("#fff59d", "#f9a825"),
    "task": ("#b2dfdb", "#00897b"),
    "activity": ("#c5cae9", "#3949ab"),
    "compound_task": ("#d7ccc8", "#6d4c41"),
}
_NO_LEVEL = ("#ffffff", "#424242")
_FALLBACK_LEVELS = (("#e0f7fa", "#00838f"), ("#fce4ec", "#ad1457"), ("#f1f8e9", "#558b2f"))

_UNICODE_SYMBOLS = {
    "sequence": "→", "selector": "?", "parallel": "⇉", "decorator": "◇",
    "composite": "□", "leaf": "•",
}
_ASCII_SYMBOLS = {
    "sequence": "[-]", "selector": "[o]", "parallel": "/_/", "decorator": "-^-",
    "composite": "[ ]", "leaf": "-->",
}
_UNICODE_GLYPHS = {"SUCCESS": "✔", "FAILURE": "✘", "RUNNING": "●", "INVALID": "−"}
_ASCII_GLYPHS = {"SUCCESS": "+", "FAILURE": "x", "RUNNING": "*", "INVALID": "-"}


# -- structure -------------------------------------------------------------------------------
def _children(behaviour: Any) -> list[Any]:
    return list(getattr(behaviour, "children", None) or ())


def node_list(root: Any) -> list[Any]:
    """Every behaviour of the tree in pre-order (parent before children, children in order)."""
    out: list[Any] = []
    stack = [root]
    while stack:
        node = stack.pop()
        out.append(node)
        stack.extend(reversed(_children(node)))
    return out


def _escape_segment(name: str) -> str:
    return name.replace("%", "%25").replace("/", "%2F").replace("#", "%23")


def node_paths(root: Any) -> dict[int, str]:
    """``{id(behaviour): path}`` for every node; see the module docstring for the format."""
    paths = {id(root): _escape_segment(str(root.name))}
    stack = [root]
    while stack:
        node = stack.pop()
        base = paths[id(node)]
        children = _children(node)
        names = [_escape_segment(str(child.name)) for child in children]
        counts: dict[str, int] = {}
        for name in names:
            counts[name] = counts.get(name, 0) + 1
        seen: dict[str, int] = {}
        for child, name in zip(children, names):
            if counts[name] > 1:
                k = seen.get(name, 0)
                seen[name] = k + 1
                name = f"{name}#{k}"
            paths[id(child)] = f"{base}/{name}"
        stack.extend(reversed(children))
    return paths


def node_kind(behaviour: Any) -> str:
    """Shape class: sequence, selector, parallel, decorator, composite or leaf."""
    if isinstance(behaviour, py_trees.composites.Sequence):
        return "sequence"
    if isinstance(behaviour, py_trees.composites.Selector):
        return "selector"
    if isinstance(behaviour, py_trees.composites.Parallel):
        return "parallel"
    if isinstance(behaviour, py_trees.decorators.Decorator):
        return "decorator"
    if isinstance(behaviour, py_trees.composites.Composite) or _children(behaviour):
        return "composite"
    return "leaf"


def snapshot_statuses(root: Any) -> dict[str, str]:
    """The live status of every node, ``{path: "SUCCESS" | ...}`` (for report snapshots)."""
    paths = node_paths(root)
    return {paths[id(n)]: _norm_status(getattr(n, "status", None)) or "INVALID"
            for n in node_list(root)}


def diff_statuses(
    old: Mapping[str, str] | None, new: Mapping[str, str]
) -> list[tuple[str, str, str]]:
    """``(path, old_status, new_status)`` for every path whose status changed (a path absent
    from ``old`` counts as INVALID), in the order of ``new``; feeds
    :meth:`TelemetryWriter.transition`."""
    old = old or {}
    out = []
    for path, status in new.items():
        before = old.get(path, "INVALID")
        if before != status:
            out.append((path, before, status))
    return out


def _norm_status(value: Any) -> str | None:
    if value is None:
        return None
    text = str(getattr(value, "value", value)).upper()
    return text if text in STATUS_COLOURS else None


def _level(behaviour: Any) -> str | None:
    level = getattr(behaviour, "nk_level", None)
    return None if level in (None, "") else str(level)


def _nk_kind(behaviour: Any) -> str | None:
    kind = getattr(behaviour, "nk_kind", None)
    return None if kind in (None, "") else str(kind)


def _level_colours(level: str | None) -> tuple[str, str]:
    if level is None:
        return _NO_LEVEL
    if level in LEVEL_COLOURS:
        return LEVEL_COLOURS[level]
    return _FALLBACK_LEVELS[sum(map(ord, level)) % len(_FALLBACK_LEVELS)]


def _tag(behaviour: Any) -> str:
    parts = [p for p in (_level(behaviour), _nk_kind(behaviour)) if p]
    return ", ".join(parts)


@dataclass
class _Node:
    behaviour: Any
    path: str
    kind: str
    depth: int
    parent: int  # index into the node list, -1 for the root
    children: list[int]


def _walk(root: Any) -> list[_Node]:
    paths = node_paths(root)
    nodes: list[_Node] = []
    stack: list[tuple[Any, int, int]] = [(root, 0, -1)]
    while stack:
        behaviour, depth, parent = stack.pop()
        index = len(nodes)
        nodes.append(_Node(behaviour, paths[id(behaviour)], node_kind(behaviour), depth,
                           parent, []))
        if parent >= 0:
            nodes[parent].children.append(index)
        for child in reversed(_children(behaviour)):
            stack.append((child, depth + 1, index))
    return nodes


def _lookup(statuses: Mapping[str, Any] | None, path: str) -> str | None:
    if statuses is None:
        return None
    return _norm_status(statuses.get(path))


# -- text ------------------------------------------------------------------------------------
def tree_to_text(
    root: Any, statuses: Mapping[str, Any] | None = None, unicode: bool = True,
    active_only: bool = False,
) -> str:
    """Indented tree, one node a line: ``<shape> name [status] (level, kind)``.

    ``active_only`` (with statuses) folds every subtree that is not RUNNING, leaving the
    active branch and its siblings: what a live view needs to fit on a terminal.

    With ``statuses=None`` only the structure is shown; with a map, each node shows its status
    glyph (✔ success, ✘ failure, ● running, − invalid/unknown; ``+ x * -`` when
    ``unicode=False``).
    """
    symbols = _UNICODE_SYMBOLS if unicode else _ASCII_SYMBOLS
    glyphs = _UNICODE_GLYPHS if unicode else _ASCII_GLYPHS
    lines = []
    hidden_below: int | None = None
    for node in _walk(root):
        if hidden_below is not None:
            if node.depth > hidden_below:
                continue
            hidden_below = None
        if active_only and statuses is not None and _lookup(statuses, node.path) != "RUNNING":
            hidden_below = node.depth  # show the node, fold what is below it
        text = f"{'    ' * node.depth}{symbols[node.kind]} {node.behaviour.name}"
        if statuses is not None:
            text += f" [{glyphs[_lookup(statuses, node.path) or 'INVALID']}]"
        tag = _tag(node.behaviour)
        if tag:
            text += f" ({tag})"
        lines.append(text)
    return "\n".join(lines) + "\n"


# -- DOT -------------------------------------------------------------------------------------
def _dot_quote(text: str) -> str:
    text = text.replace("\\", "\\\\").replace('"', '\\"')
    text = text.replace("\r", "").replace("\n", "\\n")
    return f'"{text}"'


_DOT_SHAPES = {
    "sequence": ("box", ""),
    "selector": ("octagon", ""),
    "parallel": ("parallelogram", ""),
    "decorator": ("ellipse", ""),
    "composite": ("box3d", ""),
    "leaf": ("box", "rounded,"),
}


def tree_to_dot(root: Any, statuses: Mapping[str, Any] | None = None) -> str:
    """A Graphviz digraph of the tree (no pydot needed). Node ids are ``n0, n1, ...`` in
    pre-order; each node's ``tooltip`` is its path. With ``statuses`` a node is filled and
    outlined in its status colour (:data:`STATUS_COLOURS`); without, leaves and routines are
    filled in their level colour (:data:`LEVEL_COLOURS`)."""
    nodes = _walk(root)
    out = [
        "digraph behaviour_tree {",
        '  graph [rankdir=TB, ordering=out, nodesep=0.25, ranksep=0.45, fontname="Helvetica"];',
        '  node [fontname="Helvetica", fontsize=11, style=filled, penwidth=1.2];',
        '  edge [arrowsize=0.6, color="#616161"];',
    ]
    for i, node in enumerate(nodes):
        b = node.behaviour
        shape, style = _DOT_SHAPES[node.kind]
        symbol = _UNICODE_SYMBOLS[node.kind]
        label = str(b.name) if node.kind == "leaf" else f"{symbol} {b.name}"
        tag = _tag(b)
        if tag:
            label += f"\n({tag})"
        status = _lookup(statuses, node.path) if statuses is not None else None
        if statuses is not None:
            fill, pen = STATUS_COLOURS[status or "INVALID"]
            width = "2.2"
        else:
            fill, pen = _level_colours(_level(b))
            if node.kind != "leaf" and _level(b) is None:
                fill = "#ffffff"
            width = "1.2"
        attrs = [
            f"label={_dot_quote(label)}",
            f"shape={shape}",
            f'style="{style}filled"',
            f'fillcolor="{fill}"',
            f'color="{pen}"',
            f"penwidth={width}",
            f"tooltip={_dot_quote(node.path)}",
        ]
        if status is not None:
            attrs.append(f'class="status-{status.lower()}"')
        out.append(f"  n{i} [{', '.join(attrs)}];")
    for i, node in enumerate(nodes):
        for c in node.children:
            out.append(f"  n{i} -> n{c};")
    out.append("}")
    return "\n".join(out) + "\n"


# -- SVG -------------------------------------------------------------------------------------
_CTRL = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")

_FONT = 12.0
_CHAR_W = 7.3  # monospace advance at 12 px, slightly generous
_SMALL = 10.0
_SMALL_CHAR_W = 6.1
_BOX_H = 38.0
_MIN_W = 56.0
_PAD_X = 10.0
_GAP_X = 14.0
_GAP_Y = 34.0
_MARGIN = 16.0
_MAX_CHARS = 40


def _x(text: Any) -> str:
    """Escape for XML text and attribute values (control characters dropped)."""
    return html.escape(_CTRL.sub("", str(text)), quote=True)


def _clip(text: str, limit: int = _MAX_CHARS) -> str:
    return text if len(text) <= limit else text[: limit - 1] + "…"


@dataclass
class _Box:
    x: float  # left
    y: float  # top
    w: float
    title: str
    tag: str


def _legend_item_width(label: str) -> float:
    return 28 + len(label) * _SMALL_CHAR_W


class _Layout:
    """Node geometry, computed once per tree and reused for every status snapshot."""

    def __init__(self, root: Any):
        self.nodes = _walk(root)
        self.boxes: list[_Box] = []
        for node in self.nodes:
            symbol = _UNICODE_SYMBOLS[node.kind]
            title = _clip(f"{symbol} {node.behaviour.name}")
            tag = _clip(_tag(node.behaviour), 48)
            bar = 10.0 if _level(node.behaviour) else 0.0  # room for the level bar
            w = bar + max(_MIN_W, len(title) * _CHAR_W + 2 * _PAD_X,
                          len(tag) * _SMALL_CHAR_W + 2 * _PAD_X)
            y = _MARGIN + node.depth * (_BOX_H + _GAP_Y)
            self.boxes.append(_Box(0.0, y, w, title, tag))
        self._place()
        self.levels = sorted({lv for n in self.nodes if (lv := _level(n.behaviour))},
                             key=lambda lv: (list(LEVEL_COLOURS).index(lv)
                                             if lv in LEVEL_COLOURS else 99, lv))
        self.width = max(max(b.x + b.w for b in self.boxes) + _MARGIN,
                         self._legend_width(STATUSES) + 2 * _MARGIN)
        self.height = max(b.y for b in self.boxes) + _BOX_H + _MARGIN

    def _subtree(self, i: int) -> list[int]:
        out, stack = [], [i]
        while stack:
            j = stack.pop()
            out.append(j)
            stack.extend(self.nodes[j].children)
        return out

    def _place(self) -> None:
        # Each subtree gets its own horizontal band [start, cursor): leaves are packed left to
        # right; a parent is centred over its first and last child; when a parent is wider
        # than its children, the children are shifted right so the parent fits in the band.
        # Bands of siblings are disjoint, so no two boxes overlap at any depth.
        cursor = _MARGIN
        # iterative post-order: (index, state) where state 0 = enter, 1 = exit
        starts: dict[int, float] = {}
        stack: list[tuple[int, int]] = [(0, 0)]
        while stack:
            i, state = stack.pop()
            node, box = self.nodes[i], self.boxes[i]
            if state == 0:
                starts[i] = cursor
                if not node.children:
                    box.x = cursor
                    cursor += box.w + _GAP_X
                    continue
                stack.append((i, 1))
                for c in reversed(node.children):
                    stack.append((c, 0))
                continue
            start = starts[i]
            first, last = self.boxes[node.children[0]], self.boxes[node.children[-1]]
            centre = (first.x + first.w / 2 + last.x + last.w / 2) / 2
            left = centre - box.w / 2
            if left < start:
                delta = start - left
                for j in self._subtree(i):
                    if j != i:
                        self.boxes[j].x += delta
                centre += delta
                cursor += delta
            box.x = centre - box.w / 2
            cursor = max(cursor, box.x + box.w + _GAP_X)

    def svg(self, statuses: Mapping[str, Any] | None) -> str:
        W, H = self.width, self.height
        legend_h = 26.0
        total_h = H + legend_h
        out = [
            f'<svg xmlns="http://www.w3.org/2000/svg" class="nk-tree" '
            f'viewBox="0 0 {W:.0f} {total_h:.0f}" width="{W:.0f}" height="{total_h:.0f}" '
            f'font-family="DejaVu Sans Mono, Menlo, Consolas, monospace" font-size="{_FONT:g}">',
            f'<rect class="background" x="0" y="0" width="{W:.0f}" height="{total_h:.0f}" '
            'fill="#fafafa"/>',
            '<g class="edges" fill="none" stroke="#757575" stroke-width="1.2">',
        ]
        for i, node in enumerate(self.nodes):
            if not node.children:
                continue
            p = self.boxes[i]
            px, py = p.x + p.w / 2, p.y + _BOX_H
            mid = py + _GAP_Y / 2
            for c in node.children:
                b = self.boxes[c]
                cx = b.x + b.w / 2
                out.append(f'<path d="M{px:.1f},{py:.1f} V{mid:.1f} H{cx:.1f} V{b.y:.1f}"/>')
        out.append("</g>")
        out.append('<g class="nodes">')
        for node, box in zip(self.nodes, self.boxes):
            status = _lookup(statuses, node.path)
            level = _level(node.behaviour)
            level_fill, accent = _level_colours(level)
            if statuses is not None:
                fill, stroke = STATUS_COLOURS[status or "INVALID"]
                stroke_w = 2.0
            else:
                fill = level_fill if (node.kind == "leaf" or level) else "#ffffff"
                stroke, stroke_w = "#616161", 1.2
            css = f"node kind-{node.kind}"
            if status:
                css += f" status-{status.lower()}"
            attrs = f'class="{css}" data-path="{_x(node.path)}"'
            if status:
                attrs += f' data-status="{status}"'
            if level:
                attrs += f' data-level="{_x(level)}"'
            out.append(f"<g {attrs}>")
            tip = node.path + (f" [{status}]" if status else "")
            out.append(f"<title>{_x(tip)}</title>")
            out.append(
                f'<rect x="{box.x:.1f}" y="{box.y:.1f}" width="{box.w:.1f}" '
                f'height="{_BOX_H:g}" rx="6" ry="6" fill="{fill}" stroke="{stroke}" '
                f'stroke-width="{stroke_w:g}"/>'
            )
            if level:
                out.append(
                    f'<rect class="level-bar" x="{box.x + 3:.1f}" y="{box.y + 3:.1f}" '
                    f'width="5" height="{_BOX_H - 6:g}" rx="2" fill="{accent}"/>'
                )
            cx = box.x + box.w / 2 + (5.0 if level else 0.0)
            if box.tag:
                out.append(f'<text x="{cx:.1f}" y="{box.y + 16:.1f}" text-anchor="middle">'
                           f"{_x(box.title)}</text>")
                out.append(f'<text x="{cx:.1f}" y="{box.y + 30:.1f}" text-anchor="middle" '
                           f'font-size="{_SMALL:g}" fill="#555">{_x(box.tag)}</text>')
            else:
                out.append(f'<text x="{cx:.1f}" y="{box.y + 23:.1f}" text-anchor="middle">'
                           f"{_x(box.title)}</text>")
            out.append("</g>")
        out.append("</g>")
        out.append(self._legend(H, statuses is not None))
        out.append("</svg>")
        return "\n".join(out) + "\n"

    def _legend_width(self, statuses: Sequence[str]) -> float:
        return sum(_legend_item_width(label)
                   for label in [s.lower() for s in statuses] + list(self.levels))

    def _legend(self, y0: float, with_status: bool) -> str:
        parts = [f'<g class="legend" font-size="{_SMALL:g}" fill="#333">']
        x = _MARGIN
        y = y0 + 4
        items: list[tuple[str, str, str]] = []
        if with_status:
            items += [(s.lower(), *STATUS_COLOURS[s]) for s in STATUSES]
        items += [(lv, *_level_colours(lv)) for lv in self.levels]
        for label, fill, stroke in items:
            parts.append(f'<rect x="{x:.1f}" y="{y:.1f}" width="12" height="12" rx="2" '
                         f'fill="{fill}" stroke="{stroke}" stroke-width="1.5"/>')
            parts.append(f'<text x="{x + 16:.1f}" y="{y + 10:.1f}">{_x(label)}</text>')
            x += _legend_item_width(label)
        parts.append("</g>")
        return "\n".join(parts)


def tree_to_svg(root: Any, statuses: Mapping[str, Any] | None = None) -> str:
    """A standalone SVG document (no XML declaration, so it can also be inlined in HTML).

    Each node is ``<g class="node kind-… status-…" data-path="…">`` holding a rounded
    ``<rect>`` and its label; filled by status colour when ``statuses`` is given (unknown
    paths count as INVALID), else by level colour; a coloured bar at the left marks the
    node's level. The size is intrinsic (one px per unit) with a matching ``viewBox``, so wide
    trees scroll instead of shrinking into illegibility.
    """
    return _Layout(root).svg(statuses)


# -- graphviz (optional) ---------------------------------------------------------------------
def dot_available() -> bool:
    """True when graphviz's ``dot`` binary is on PATH."""
    return shutil.which("dot") is not None


def dot_to_svg(dot_text: str, timeout_s: float = 60.0) -> str | None:
    """Lay out ``dot_text`` with graphviz; ``None`` when ``dot`` is missing or fails."""
    exe = shutil.which("dot")
    if exe is None:
        return None
    try:
        proc = subprocess.run(
            [exe, "-Tsvg"], input=dot_text.encode("utf-8"), capture_output=True,
            timeout=timeout_s, check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    if proc.returncode != 0 or not proc.stdout:
        return None
    return proc.stdout.decode("utf-8", errors="replace")
