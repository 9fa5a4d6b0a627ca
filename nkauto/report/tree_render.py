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

The SVG (and PNG) writer does its own layout, so neither graphviz nor pydot is needed: an
indented list, root at the top left, with every ISC strategy pool and every routine called
from several drawn places drawn once as its own block and referenced where it is called (see
:class:`_Layout`). :func:`dot_to_svg` uses the ``dot`` binary when it is on PATH.
"""
from __future__ import annotations

import html
import os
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
    "tree_to_png",
    "find_routine",
    "routine_names",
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
    active_only: bool = False, *, depth: int | None = None, share: bool = False,
) -> str:
    """Indented tree, one node a line: ``<shape> name [status] (level, kind)``.

    ``active_only`` (with statuses) folds every subtree that is not RUNNING, leaving the
    active branch and its siblings: what a live view needs to fit on a terminal.

    With ``statuses=None`` only the structure is shown; with a map, each node shows its status
    glyph (✔ success, ✘ failure, ● running, − invalid/unknown; ``+ x * -`` when
    ``unicode=False``).

    ``share`` lists each shared subtree once, as :func:`tree_to_svg` draws it (a reference
    ends ``↗ [k]``, the number of its block below); ``depth`` folds below that many levels
    (``active_only`` is then ignored).
    """
    if share or depth is not None:
        return _Layout(root, depth, share).text(statuses, unicode)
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


# -- shared subtrees -------------------------------------------------------------------------
#: node kinds (``nk_kind``) that are drawn once and referenced where they recur
_SHAREABLE = ("routine", "isc_pool")
_ARGS = re.compile(r"\(.*\)$", re.S)
#: which call a shared block shows for a moment of the run: the running one, else the latest
#: that failed, else the latest that succeeded (else the first)
_PICK_RANK = {"RUNNING": 3, "FAILURE": 2, "SUCCESS": 1}


def _base_name(name: Any) -> str:
    """A routine call's name without its arguments: ``visit_site(site=S01)`` -> ``visit_site``."""
    return _ARGS.sub("", str(name))


def find_routine(root: Any, name: str) -> Any | None:
    """The first call (pre-order) of routine ``name`` (with or without its arguments), or None."""
    for node in node_list(root):
        if _nk_kind(node) == "routine" and name in (str(node.name), _base_name(node.name)):
            return node
    return None


def routine_names(root: Any) -> list[str]:
    """The routines called in the tree, sorted, without their arguments."""
    return sorted({_base_name(n.name) for n in node_list(root) if _nk_kind(n) == "routine"})


@dataclass
class _Row:
    off: int  # position in the pre-order of the block's template (see :meth:`_Layout.align`)
    depth: int  # depth within the block
    parent: int  # row index of the parent row, -1 for the block's root
    ref: int | None = None  # the block this row stands for (a reference box)
    folded: int = 0  # nodes hidden below this row by the depth limit
    x: float = 0.0
    y: float = 0.0
    w: float = 0.0
    title: str = ""
    tag: str = ""


@dataclass
class _Block:
    key: int | None  # the shape key of its calls; None for the main tree
    template: int  # the call drawn
    instances: list[int]  # every call of it in the tree (node indices)
    rows: list[_Row]
    uses: int = 0  # reference boxes pointing at it
    title: str = ""
    height: float = 0.0
    width: float = 0.0


def _pick(nodes: Sequence[_Node], block: _Block, statuses: Mapping[str, Any] | None) -> int:
    if statuses is None or len(block.instances) == 1:
        return block.template
    best, best_key = block.template, (0, 0)
    for i in block.instances:
        rank = _PICK_RANK.get(_lookup(statuses, nodes[i].path) or "", 0)
        if rank and (rank, i) > best_key:
            best, best_key = i, (rank, i)
    return best


# -- SVG -------------------------------------------------------------------------------------
_CTRL = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")

_FONT = 12.0
_CHAR_W = 7.3  # monospace advance at 12 px, slightly generous
_SMALL = 10.0
_SMALL_CHAR_W = 6.1
_BOX_H = 24.0
_ROW_H = 30.0
_INDENT = 24.0
_MIN_W = 56.0
_PAD_X = 8.0
_BAR_W = 9.0  # room for the level bar
_TAG_GAP = 6.0
_HEAD_H = 26.0  # a shared block's heading
_BLOCK_GAP = 14.0
_MARGIN = 12.0
_MAX_CHARS = 48
_LEGEND_H = 26.0


def _x(text: Any) -> str:
    """Escape for XML text and attribute values (control characters dropped)."""
    return html.escape(_CTRL.sub("", str(text)), quote=True)


def _clip(text: str, limit: int = _MAX_CHARS) -> str:
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _box_colours(node: _Node, status: str | None, with_status: bool) -> tuple[str, str, str]:
    """(fill, stroke, level accent) of a node's box: by status when drawn for a moment of the
    run, else leaves and nodes with a level tinted in the level's colour."""
    level_fill, accent = _level_colours(_level(node.behaviour))
    if with_status:
        return (*STATUS_COLOURS[status or "INVALID"], accent)
    fill = level_fill if (node.kind == "leaf" or _level(node.behaviour)) else "#ffffff"
    return fill, "#616161", accent


def _legend_item_width(label: str) -> float:
    return 28 + len(label) * _SMALL_CHAR_W


class _Layout:
    """The tree cut into blocks and laid out, computed once per tree and reused for every
    status snapshot.

    Block 0 is the tree from ``root``. A routine called from two or more drawn places, and
    every ISC strategy pool, is drawn once as its own block; where it is called, a reference
    box (dashed, ``↗``, ``×N`` = its calls in the tree) stands for it. Each block is an
    indented list (a node's children below it, one indent to the right), so the root is at the
    top left and the picture grows downwards, about one row per distinct node. ``depth`` folds
    every block below that many levels (the box says how many nodes it hides)."""

    def __init__(self, root: Any, depth: int | None = None, share: bool = True):
        self.nodes = _walk(root)
        n = len(self.nodes)
        self.size = [1] * n
        self.key = [0] * n
        interned: dict[tuple[Any, ...], int] = {}
        for i in range(n - 1, -1, -1):  # children come after their parent in pre-order
            node = self.nodes[i]
            b = node.behaviour
            name = str(b.name)
            label = _base_name(name) if _nk_kind(b) == "routine" or not node.children else name
            kids = [self.key[c] for c in node.children]
            if _nk_kind(b) == "isc_pool":  # a running pool reorders its strategies by cost
                kids.sort()
            sig = (label, node.kind, _tag(b), tuple(kids))
            self.key[i] = interned.setdefault(sig, len(interned))
            self.size[i] = 1 + sum(self.size[c] for c in node.children)
        calls: dict[int, list[int]] = {}
        for i, node in enumerate(self.nodes):
            if i and node.children and _nk_kind(node.behaviour) in _SHAREABLE:
                calls.setdefault(self.key[i], []).append(i)
        self._aligned: dict[tuple[int, int], list[int]] = {}
        pools = {k for k, c in calls.items() if _nk_kind(self.nodes[c[0]].behaviour) == "isc_pool"}
        shared = {k for k, c in calls.items() if len(c) > 1 or k in pools} if share else set()
        while True:  # a routine referenced from one drawn place only is drawn in that place
            self.blocks = self._cut(shared, calls, depth)
            lone = {b.key for b in self.blocks[1:] if b.uses < 2 and b.key not in pools}
            if not lone:
                break
            shared -= lone
        self._geometry()

    def _cut(self, shared: set[int], calls: dict[int, list[int]], depth: int | None) -> list[_Block]:
        blocks = [_Block(None, 0, [0], [])]
        index: dict[int, int] = {}
        k = 0
        while k < len(blocks):
            block = blocks[k]
            t = block.template
            stack = [(t, 0, -1)]
            while stack:
                i, d, parent = stack.pop()
                row = _Row(i - t, d, parent)
                block.rows.append(row)
                here = len(block.rows) - 1
                children = self.nodes[i].children
                if i != t and self.key[i] in shared:
                    if self.key[i] not in index:
                        index[self.key[i]] = len(blocks)
                        blocks.append(_Block(self.key[i], i, calls[self.key[i]], []))
                    row.ref = index[self.key[i]]
                    blocks[row.ref].uses += 1
                elif depth is not None and d >= depth and children:
                    row.folded = self.size[i] - 1
                else:
                    stack.extend((c, d + 1, here) for c in reversed(children))
            k += 1
        return blocks

    def _geometry(self) -> None:
        for k, block in enumerate(self.blocks):
            head = self.nodes[block.template].behaviour
            if k:
                if _nk_kind(head) == "isc_pool":
                    block.title = (f"{head.name}: used by {len(block.instances)} with_recovery, "
                                   "drawn once")
                else:
                    block.title = (f"routine {_base_name(head.name)}: {len(block.instances)} calls, "
                                   "drawn once")
            top = _HEAD_H if k else 0.0
            width = _MARGIN + len(block.title) * _CHAR_W
            for r, row in enumerate(block.rows):
                node = self.nodes[block.template + row.off]
                b = node.behaviour
                tag = _tag(b)
                if row.ref is not None:
                    target = self.blocks[row.ref]
                    tag += f" · ×{len(target.instances)}" if len(target.instances) > 1 else " · below"
                if row.folded:
                    tag += f" · +{row.folded} below"
                row.title, row.tag = self._title(row, node), tag.lstrip(" ·")
                longest = max(len(self._title(row, self.nodes[self.align(block.template, i)[row.off]]))
                              for i in block.instances)
                bar = _BAR_W if _level(b) else 0.0
                row.w = bar + max(_MIN_W, longest * _CHAR_W + 2 * _PAD_X)
                row.x = _MARGIN + row.depth * _INDENT
                row.y = top + r * _ROW_H
                width = max(width, row.x + row.w + _TAG_GAP + len(row.tag) * _SMALL_CHAR_W)
            block.height = top + len(block.rows) * _ROW_H - (_ROW_H - _BOX_H)
            block.width = width + _MARGIN
        self.levels = sorted({lv for n in self.nodes if (lv := _level(n.behaviour))},
                             key=lambda lv: (list(LEVEL_COLOURS).index(lv)
                                             if lv in LEVEL_COLOURS else 99, lv))
        self.width = max(max(b.width for b in self.blocks),
                         self._legend_width(STATUSES) + 2 * _MARGIN)
        self.height = (_MARGIN + sum(b.height for b in self.blocks)
                       + _BLOCK_GAP * (len(self.blocks) - 1) + _MARGIN)

    def align(self, t: int, s: int) -> list[int]:
        """For each node of the subtree at ``t`` in pre-order, the node of the same shape in
        the subtree at ``s`` (children matched by shape key, so a reordered pool still maps)."""
        cached = self._aligned.get((t, s))
        if cached is not None:
            return cached
        out: list[int] = []
        stack = [(t, s)]
        while stack:
            a, b = stack.pop()
            out.append(b)
            theirs = list(self.nodes[b].children)
            pairs = []
            for x in self.nodes[a].children:
                y = next((y for y in theirs if self.key[y] == self.key[x]), theirs[0] if theirs else x)
                if y in theirs:
                    theirs.remove(y)
                pairs.append((x, y))
            stack.extend(reversed(pairs))
        self._aligned[(t, s)] = out
        return out

    @staticmethod
    def _title(row: _Row, node: _Node) -> str:
        title = f"{_UNICODE_SYMBOLS[node.kind]} {node.behaviour.name}"
        return _clip(title, _MAX_CHARS - 2) + " ↗" if row.ref is not None else _clip(title)

    # -- statuses ------------------------------------------------------------------------
    def row_nodes(self, statuses: Mapping[str, Any] | None) -> list[list[_Node]]:
        """For each block, the node each row shows at this moment (see :data:`_PICK_RANK`)."""
        out = []
        for block in self.blocks:
            s = _pick(self.nodes, block, statuses)
            aligned = self.align(block.template, s)
            out.append([self.nodes[aligned[row.off]] for row in block.rows])
        return out

    def row_statuses(self, statuses: Mapping[str, Any] | None) -> list[list[str | None]]:
        """For each block, each row's status at this moment (None without statuses)."""
        return [[_lookup(statuses, n.path) for n in rows] for rows in self.row_nodes(statuses)]

    def text(self, statuses: Mapping[str, Any] | None, unicode: bool = True) -> str:
        """The blocks as indented text; a reference line ends ``↗ [k]``, k the block's number."""
        symbols = _UNICODE_SYMBOLS if unicode else _ASCII_SYMBOLS
        glyphs = _UNICODE_GLYPHS if unicode else _ASCII_GLYPHS
        arrow = "↗" if unicode else "->"
        lines: list[str] = []
        for k, (block, shown) in enumerate(zip(self.blocks, self.row_nodes(statuses))):
            if k:
                lines += ["", f"[{k}] {block.title}"]
            for row, node in zip(block.rows, shown):
                text = f"{'    ' * row.depth}{symbols[node.kind]} {node.behaviour.name}"
                if row.ref is not None:
                    text += f" {arrow} [{row.ref}]"
                if statuses is not None:
                    text += f" [{glyphs[_lookup(statuses, node.path) or 'INVALID']}]"
                if row.tag:
                    text += f" ({row.tag})"
                lines.append(text)
        return "\n".join(lines) + "\n"

    # -- drawing -------------------------------------------------------------------------
    def _block_parts(self, k: int, oy: float, shown: list[_Node],
                     statuses: Mapping[str, Any] | None, css: bool) -> list[str]:
        """Block ``k`` drawn from ``oy`` down; with ``css`` (a block of a page, which shows
        the heading itself and holds the anchor) without heading or id."""
        block = self.blocks[k]
        out = [f'<g class="block" data-block="{k}">' if css else f'<g class="block" id="nk-blk-{k}">']
        if block.title and not css:
            out.append(f'<text class="block-title" x="{_MARGIN:g}" y="{oy + 16:.1f}" '
                       f'font-weight="bold">{_x(block.title)}</text>')
        out.append('<g class="edges" fill="none" stroke="#757575" stroke-width="1.2">')
        for row in block.rows:
            if row.parent >= 0:
                p = block.rows[row.parent]
                tx, cy = p.x + 10, oy + row.y + _BOX_H / 2
                out.append(f'<path d="M{tx:.1f},{oy + p.y + _BOX_H:.1f} V{cy:.1f} H{row.x:.1f}"/>')
        out.append("</g>")
        for r, (row, node) in enumerate(zip(block.rows, shown)):
            out.extend(self._row_parts(k, r, row, node, oy, statuses, css, own_names=not css))
        out.append("</g>")
        return out

    def _row_parts(self, k: int, r: int, row: _Row, node: _Node, oy: float,
                   statuses: Mapping[str, Any] | None, css: bool, own_names: bool) -> list[str]:
        status = _lookup(statuses, node.path)
        level = _level(node.behaviour)
        fill, stroke, accent = _box_colours(node, status, statuses is not None)
        stroke_w = 2.0 if statuses is not None else 1.2
        cls = f"node kind-{node.kind}" + (" ref" if row.ref is not None else "")
        if css:
            cls += f" b{k}r{r}"
        if status:
            cls += f" status-{status.lower()}"
        attrs = f'class="{cls}" data-path="{_x(node.path)}"'
        if status:
            attrs += f' data-status="{status}"'
        if level:
            attrs += f' data-level="{_x(level)}"'
        out = []
        if row.ref is not None:
            out.append(f'<a href="#nk-blk-{row.ref}">')
        y = oy + row.y
        tip = node.path + (f" [{status}]" if status else "")
        if row.ref is not None:
            tip += f" (drawn once: {self.blocks[row.ref].title.split(':')[0]})"
        dash = ' stroke-dasharray="5 3"' if row.ref is not None else ""
        out += [f"<g {attrs}>", f"<title>{_x(tip)}</title>",
                f'<rect class="box" x="{row.x:.1f}" y="{y:.1f}" width="{row.w:.1f}" '
                f'height="{_BOX_H:g}" rx="5" ry="5" fill="{fill}" stroke="{stroke}" '
                f'stroke-width="{stroke_w:g}"{dash}/>']
        if level:
            out.append(f'<rect class="level-bar" x="{row.x + 3:.1f}" y="{y + 3:.1f}" width="5" '
                       f'height="{_BOX_H - 6:g}" rx="2" fill="{accent}"/>')
        tx = row.x + _PAD_X + (_BAR_W if level else 0.0)
        title = self._title(row, node) if own_names else row.title
        out.append(f'<text x="{tx:.1f}" y="{y + 16.5:.1f}">{_x(title)}</text>')
        if row.tag:
            out.append(f'<text class="tag" x="{row.x + row.w + _TAG_GAP:.1f}" y="{y + 16:.1f}" '
                       f'font-size="{_SMALL:g}" fill="#555">{_x(row.tag)}</text>')
        out.append("</g>")
        if row.ref is not None:
            out.append("</a>")
        return out

    def _open(self, w: float, h: float) -> list[str]:
        return [f'<svg xmlns="http://www.w3.org/2000/svg" class="nk-tree" viewBox="0 0 {w:.0f} '
                f'{h:.0f}" width="{w:.0f}" height="{h:.0f}" font-family="DejaVu Sans Mono, Menlo, '
                f'Consolas, monospace" font-size="{_FONT:g}">',
                f'<rect class="background" x="0" y="0" width="{w:.0f}" height="{h:.0f}" '
                'fill="#fafafa"/>']

    def svg(self, statuses: Mapping[str, Any] | None) -> str:
        """Every block, one under the other, and the legend: one standalone document."""
        total_h = self.height + _LEGEND_H
        out = self._open(self.width, total_h)
        shown = self.row_nodes(statuses)
        oy = _MARGIN
        for k, block in enumerate(self.blocks):
            out.extend(self._block_parts(k, oy, shown[k], statuses, css=False))
            oy += block.height + _BLOCK_GAP
        out.append(self._legend(self.height, statuses is not None))
        out.append("</svg>")
        return "\n".join(out) + "\n"

    def block_svg(self, k: int, statuses: Mapping[str, Any] | None) -> str:
        """Block ``k`` alone, for a page that folds each block and shows its heading: no
        heading, and every row has the class ``b<k>r<row>`` so a style sheet can recolour it."""
        block = self.blocks[k]
        top = _HEAD_H if block.title else 0.0
        h = block.height - top + 2 * _MARGIN
        out = self._open(block.width, h)
        out.extend(self._block_parts(k, _MARGIN - top, self.row_nodes(statuses)[k], statuses, css=True))
        out.append("</svg>")
        return "\n".join(out) + "\n"

    def _legend_width(self, statuses: Sequence[str]) -> float:
        return sum(_legend_item_width(label)
                   for label in [s.lower() for s in statuses] + list(self.levels))

    def legend_items(self, with_status: bool) -> list[tuple[str, str, str]]:
        items: list[tuple[str, str, str]] = []
        if with_status:
            items += [(s.lower(), *STATUS_COLOURS[s]) for s in STATUSES]
        return items + [(lv, *_level_colours(lv)) for lv in self.levels]

    def _legend(self, y0: float, with_status: bool) -> str:
        parts = [f'<g class="legend" font-size="{_SMALL:g}" fill="#333">']
        x = _MARGIN
        y = y0 + 4
        for label, fill, stroke in self.legend_items(with_status):
            parts.append(f'<rect x="{x:.1f}" y="{y:.1f}" width="12" height="12" rx="2" '
                         f'fill="{fill}" stroke="{stroke}" stroke-width="1.5"/>')
            parts.append(f'<text x="{x + 16:.1f}" y="{y + 10:.1f}">{_x(label)}</text>')
            x += _legend_item_width(label)
        parts.append("</g>")
        return "\n".join(parts)

    def png(self, path: str, statuses: Mapping[str, Any] | None, dpi: int = 100) -> str:
        """The same picture as :meth:`svg`, drawn with matplotlib (Agg) into a PNG."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import FancyBboxPatch, Rectangle

        total_h = self.height + _LEGEND_H
        fig = Figure(figsize=(self.width / dpi, total_h / dpi), dpi=dpi)
        FigureCanvasAgg(fig)
        ax = fig.add_axes((0, 0, 1, 1))
        ax.set_xlim(0, self.width)
        ax.set_ylim(total_h, 0)
        ax.set_axis_off()
        fig.patch.set_facecolor("#fafafa")
        pt = 72.0 / dpi  # points per pixel
        mono = "DejaVu Sans Mono"
        shown = self.row_nodes(statuses)
        oy = _MARGIN
        for k, block in enumerate(self.blocks):
            if block.title:
                ax.text(_MARGIN, oy + 16, block.title, fontsize=_FONT * pt, family=mono,
                        weight="bold", va="baseline")
            for row in block.rows:
                if row.parent >= 0:
                    p = block.rows[row.parent]
                    tx, cy = p.x + 10, oy + row.y + _BOX_H / 2
                    ax.plot([tx, tx, row.x], [oy + p.y + _BOX_H, cy, cy], color="#757575", lw=1.2 * pt)
            for row, node in zip(block.rows, shown[k]):
                level = _level(node.behaviour)
                fill, stroke, accent = _box_colours(node, _lookup(statuses, node.path), statuses is not None)
                y = oy + row.y
                ax.add_patch(FancyBboxPatch((row.x, y), row.w, _BOX_H, boxstyle="round,pad=0,rounding_size=5",
                                            facecolor=fill, edgecolor=stroke, lw=1.4 * pt,
                                            linestyle="--" if row.ref is not None else "-"))
                if level:
                    ax.add_patch(Rectangle((row.x + 3, y + 3), 5, _BOX_H - 6, facecolor=accent, lw=0))
                tx = row.x + _PAD_X + (_BAR_W if level else 0.0)
                ax.text(tx, y + 16.5, self._title(row, node), fontsize=_FONT * pt, family=mono, va="baseline")
                if row.tag:
                    ax.text(row.x + row.w + _TAG_GAP, y + 16, row.tag, fontsize=_SMALL * pt,
                            family=mono, color="#555555", va="baseline")
            oy += block.height + _BLOCK_GAP
        x = _MARGIN
        for label, fill, stroke in self.legend_items(statuses is not None):
            ax.add_patch(Rectangle((x, self.height + 4), 12, 12, facecolor=fill, edgecolor=stroke, lw=1.5 * pt))
            ax.text(x + 16, self.height + 14, label, fontsize=_SMALL * pt, family=mono, va="baseline")
            x += _legend_item_width(label)
        fig.savefig(path, dpi=dpi, format="png", facecolor=fig.get_facecolor())
        return path


def tree_to_svg(root: Any, statuses: Mapping[str, Any] | None = None, *,
                depth: int | None = None, share: bool = True) -> str:
    """A standalone SVG document (no XML declaration, so it can also be inlined in HTML).

    Laid out as indented blocks (see :class:`_Layout`): the tree from the root, then each
    shared subtree (ISC pools, routines called from several places) once, referenced by
    dashed ``↗`` boxes. Each node is ``<g class="node kind-… status-…" data-path="…">``
    holding a rounded ``<rect>`` and its label; filled by status colour when ``statuses`` is
    given (unknown paths count as INVALID; a shared block shows the call that is running, else
    the latest that failed, else the latest that succeeded), else by level colour; a coloured
    bar at the left marks the node's level. ``depth`` folds each block below that many
    levels; ``share=False`` draws every subtree where it is called. The size is intrinsic (one
    px per unit) with a matching ``viewBox``.
    """
    return _Layout(root, depth, share).svg(statuses)


def tree_to_png(path: str | os.PathLike[str], root: Any, statuses: Mapping[str, Any] | None = None,
                *, depth: int | None = None, share: bool = True, dpi: int = 100) -> str:
    """The picture :func:`tree_to_svg` draws, as a PNG (matplotlib, imported here only);
    returns ``path`` as a string."""
    return _Layout(root, depth, share).png(os.fspath(path), statuses, dpi)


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
