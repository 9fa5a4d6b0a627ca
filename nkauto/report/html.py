"""``report.html``: one self-contained page per dry run.

Everything is inline: CSS in a ``<style>`` element, the trajectory PNG as a base64
``data:`` URI, the tree once as inline SVG (one folding ``<details>`` per block of :class:`_Layout`: the tree,
then each shared subtree), recoloured for the chosen snapshot by CSS rules. Snapshot tabs
are pure CSS (radio buttons), so the page needs no JavaScript and no network. All text coming
from missions, trees and summaries is HTML-escaped.
"""
from __future__ import annotations

import base64
import html as _html
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from nkauto.files import write_text_atomic
from nkauto.report.tree_render import (
    STATUS_COLOURS,
    STATUSES,
    _Layout,
    _norm_status,
    tree_to_text,
)

__all__ = ["Html", "write_report_html", "render_value"]


class Html(str):
    """A string of trusted markup that :func:`write_report_html` inserts unescaped (only for
    ``extra_sections`` bodies you built yourself)."""


def _e(text: Any) -> str:
    return _html.escape(str(text), quote=True)


def _scalar(value: Any) -> Any:
    item = getattr(value, "item", None)
    if item is not None and getattr(value, "shape", None) == ():
        return item()
    tolist = getattr(value, "tolist", None)
    if tolist is not None and hasattr(value, "shape"):
        return tolist()
    return value


def _is_scalar(value: Any) -> bool:
    return value is None or isinstance(value, (str, bytes, bool, int, float))


def _fmt_scalar(value: Any) -> str:
    if value is None:
        return '<span class="null">—</span>'
    if isinstance(value, bool):
        return f'<span class="bool-{str(value).lower()}">{"true" if value else "false"}</span>'
    if isinstance(value, float):
        if math.isnan(value):
            return "NaN"
        if math.isinf(value):
            return "∞" if value > 0 else "−∞"
        return _e(f"{value:.6g}")
    if isinstance(value, bytes):
        value = value.decode("utf-8", errors="replace")
    text = str(value)
    if "\n" in text or len(text) > 160:
        return f"<pre>{_e(text)}</pre>"
    return _e(text)


def render_value(value: Any, depth: int = 0) -> str:
    """HTML for a JSON-like value: mappings as key/value tables, lists of mappings as tables
    with one column per key, lists of scalars comma-separated, other lists as ordered lists."""
    value = _scalar(value)
    if depth > 12:
        return _e(repr(value))
    if isinstance(value, Mapping):
        if not value:
            return '<span class="null">{}</span>'
        rows = "".join(
            f"<tr><th>{_e(k)}</th><td>{render_value(v, depth + 1)}</td></tr>"
            for k, v in value.items()
        )
        return f'<table class="kv">{rows}</table>'
    if isinstance(value, (list, tuple, set, frozenset)):
        items = [_scalar(v) for v in value]
        if not items:
            return '<span class="null">[]</span>'
        if all(_is_scalar(v) for v in items):
            return ", ".join(_fmt_scalar(v) for v in items)
        if all(isinstance(v, Mapping) for v in items):
            columns: list[Any] = []
            for v in items:
                for k in v:
                    if k not in columns:
                        columns.append(k)
            head = "".join(f"<th>{_e(c)}</th>" for c in columns)
            body = "".join(
                "<tr>" + "".join(
                    f"<td>{render_value(v[c], depth + 1) if c in v else ''}</td>"
                    for c in columns) + "</tr>"
                for v in items
            )
            return f'<table class="grid"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'
        return "<ol>" + "".join(f"<li>{render_value(v, depth + 1)}</li>" for v in items) + "</ol>"
    if _is_scalar(value):
        return _fmt_scalar(value)
    return _e(str(value))


_CSS = """
:root { color-scheme: light; }
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 0;
       color: #212121; background: #fff; }
header { background: #263238; color: #fff; padding: 14px 24px; }
header h1 { margin: 0; font-size: 1.4em; }
main { padding: 8px 24px 40px; }
section { margin-top: 22px; }
h2 { font-size: 1.15em; border-bottom: 2px solid #cfd8dc; padding-bottom: 4px; }
table { border-collapse: collapse; font-size: 0.92em; }
th, td { border: 1px solid #cfd8dc; padding: 3px 8px; text-align: left; vertical-align: top; }
table.kv > tbody > tr > th, table.kv > tr > th { background: #eceff1; font-weight: 600;
       white-space: nowrap; }
table.grid thead th { background: #eceff1; }
td table { margin: 0; }
pre { margin: 0; white-space: pre-wrap; font-size: 0.9em; }
.null { color: #9e9e9e; }
.bool-true { color: #2e7d32; font-weight: 600; }
.bool-false { color: #c62828; font-weight: 600; }
img.trajectory { max-width: 100%; height: auto; border: 1px solid #cfd8dc; }
.tabs > input { position: absolute; opacity: 0; pointer-events: none; }
.tabs > label { display: inline-block; padding: 5px 10px; margin: 0 4px 4px 0;
       border: 1px solid #b0bec5; border-radius: 4px; cursor: pointer; background: #f5f5f5;
       font-size: 0.9em; }
.tabs > input:focus-visible + label { outline: 2px solid #1565c0; }
.panel { display: none; }
.panel h3 { font-size: 1em; margin: 8px 0; }
.tree-scroll { overflow: auto; max-height: 80vh; border: 1px solid #cfd8dc; background: #fafafa; }
.tree-one details > summary { cursor: pointer; font-weight: 600; margin: 6px 0; }
.tree-one a .box { cursor: pointer; }
.note, .picked { font-size: 0.9em; color: #455a64; }
.counts span { display: inline-block; margin-right: 10px; padding: 1px 6px; border-radius: 3px; }
details { margin-top: 6px; }
@media print { .tabs > label, .tabs > input { display: none; } .panel { display: block; }
       .tree-scroll { max-height: none; overflow: visible; } }
"""


def _snapshot_css(n: int) -> str:
    rules = []
    for i in range(n):
        rules.append(f"#snap-{i}:checked ~ #panel-{i} {{ display: block; }}")
        rules.append(f"#snap-{i}:checked + label {{ background: #1565c0; color: #fff; "
                     "border-color: #1565c0; }")
    return "\n".join(rules)


def _counts(statuses: Mapping[str, Any], paths: Sequence[str]) -> str:
    tally = {s: 0 for s in STATUSES}
    for p in paths:
        tally[_norm_status(statuses.get(p)) or "INVALID"] += 1
    return '<p class="counts">' + "".join(
        f'<span style="background:{STATUS_COLOURS[s][0]};border:1px solid '
        f'{STATUS_COLOURS[s][1]}">{s.lower()}: {tally[s]}</span>' for s in STATUSES
    ) + "</p>"


def _status_css(layout: _Layout, snapshots: Sequence[tuple[float, str, Mapping[str, Any]]]) -> str:
    """The one tree on the page is drawn in the last snapshot's statuses; for each other
    snapshot, rules recolour the rows whose status differs while its tab is chosen."""
    if len(snapshots) < 2:
        return ""
    last = layout.row_statuses(snapshots[-1][2])
    rules = []
    for i, (_, _, statuses) in enumerate(snapshots[:-1]):
        groups: dict[str, list[str]] = {}
        for k, (now, then) in enumerate(zip(layout.row_statuses(statuses), last)):
            for r, (a, b) in enumerate(zip(now, then)):
                if (a or "INVALID") != (b or "INVALID"):
                    groups.setdefault(a or "INVALID", []).append(f".b{k}r{r}")
        for status, rows in groups.items():
            fill, stroke = STATUS_COLOURS[status]
            rules.append(f"#snap-{i}:checked~.tree-one :is({','.join(rows)})>rect.box"
                         f"{{fill:{fill};stroke:{stroke}}}")
    return "\n".join(rules)


def _tree_section(layout: _Layout, root: Any, snapshots: Sequence[tuple[float, str, Mapping[str, Any]]],
                  paths: Sequence[str]) -> list[str]:
    """Tabs for the snapshots (counts, which call each shared block shows, the active branch
    as text), then the tree once, each block folding in its own ``<details>``."""
    parts = ['<section id="tree"><h2>Behaviour tree</h2>',
             f'<p class="note">{len(paths)} nodes. Each routine called from several places and '
             "each ISC strategy pool is drawn once, in its own block below, and a dashed ↗ box "
             "(×N: its calls) stands for it where it is called; click one to go to its block. "
             "Choose a moment of the run: a shared block is coloured as the call that was "
             "running then (else the latest that failed, else the latest that succeeded).</p>",
             '<div class="tabs">']
    shown: list[tuple[float | None, str, Mapping[str, Any] | None]] = list(snapshots) or [(None, "structure", None)]
    for i, (t_s, label, _) in enumerate(shown):
        checked = " checked" if i == len(shown) - 1 else ""
        when = "" if t_s is None else f"t = {float(t_s):.2f} s · "
        parts.append(f'<input type="radio" name="snapshot" id="snap-{i}"{checked}>'
                     f'<label for="snap-{i}">{_e(when + str(label))}</label>')
    for i, (t_s, label, statuses) in enumerate(shown):
        when = "" if t_s is None else f"t = {float(t_s):.2f} s — "
        parts.append(f'<div class="panel" id="panel-{i}"><h3>{_e(when + str(label))}</h3>')
        if statuses is not None:
            parts.append(_counts(statuses, paths))
            picked = [(block, rows[0]) for block, rows in zip(layout.blocks[1:], layout.row_nodes(statuses)[1:])
                      if len(block.instances) > 1]
            if picked:
                parts.append('<p class="picked">shared blocks show: ' + "; ".join(
                    f"{_e(block.title.split(':')[0])} ← <code>{_e(node.path)}</code>"
                    for block, node in picked) + "</p>")
            parts.append("<details><summary>active branch as text</summary><pre>"
                         f"{_e(tree_to_text(root, statuses, active_only=True))}</pre></details>")
        parts.append("</div>")
    last = shown[-1][2]
    parts.append('<div class="tree-one">')
    for k, block in enumerate(layout.blocks):
        head = block.title or f"{layout.nodes[0].behaviour.name} (the tree)"
        if len(block.instances) > 1:
            head += " (names as in its first call; colours: the call named above for the moment)"
        parts.append(f'<details open id="nk-blk-{k}"><summary>{_e(head)}</summary>'
                     f'<div class="tree-scroll">{layout.block_svg(k, last)}</div></details>')
    parts.append("</div></div></section>")
    return parts


def _png_data_uri(path: str | os.PathLike[str]) -> str:
    with open(path, "rb") as fh:
        data = fh.read()
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


def _section_body(body: Any) -> str:
    if isinstance(body, Html):
        return str(body)
    if isinstance(body, str):
        return f"<pre>{_e(body)}</pre>"
    return render_value(body)


def html_escape(text: Any) -> str:
    """``text`` escaped for HTML (for callers building :class:`Html` bodies)."""
    return _e(text)


def _verdict(summary: Mapping[str, Any]) -> str:
    """The page's first lines: the outcome, and for a run that did not succeed, why (the
    summary's ``failure``: decisive event, failing leaf, strategies tried)."""
    if not summary or "outcome" not in summary:
        return ""
    reached, planned = summary.get("sites_reached", []), summary.get("sites_planned", [])
    head = f"{summary['outcome']}: {len(reached)}/{len(planned)} sites"
    failure = summary.get("failure") or {}
    why = failure.get("reason") or summary.get("error")
    return (f'<section id="verdict" class="verdict"><p><strong>{_e(head)}</strong></p>'
            + (f"<p>why: {_e(why)}</p>" if why else "") + "</section>")


def write_report_html(
    path: str | os.PathLike[str],
    *,
    title: str,
    summary: Mapping[str, Any],
    snapshots: Sequence[tuple[float, str, Mapping[str, Any]]],
    root: Any,
    trajectory_png: str | os.PathLike[str] | None,
    extra_sections: Iterable[tuple[str, Any]] = (),
) -> str:
    """Write the report page and return its path.

    ``snapshots`` are ``(t_s, label, statuses)`` with ``statuses`` keyed by
    :func:`node_paths` paths; each becomes a tab (counts, the active branch as text) that
    recolours the one tree drawn on the page (an empty list shows the bare structure).
    ``trajectory_png`` is embedded when given (a missing file raises ``FileNotFoundError``).
    ``extra_sections`` are ``(heading, body)``: a ``str`` body is shown preformatted, a
    mapping/list as tables, an :class:`Html` body as is.
    The file is written to a temporary name and renamed, so it is never seen half-written.
    """
    path = os.fspath(path)
    layout = _Layout(root)
    paths = [n.path for n in layout.nodes]
    parts: list[str] = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{_e(title)}</title>",
        f"<style>{_CSS}\n{_snapshot_css(max(1, len(snapshots)))}\n"
        f"{_status_css(layout, snapshots)}</style>",
        "</head><body>",
        f"<header><h1>{_e(title)}</h1></header>",
        "<main>",
        _verdict(summary),
        '<section id="summary"><h2>Summary</h2>',
        render_value(dict(summary)) if summary else '<p class="null">no summary</p>',
        "</section>",
        '<section id="trajectory"><h2>Trajectory</h2>',
    ]
    if trajectory_png is not None:
        parts.append(f'<img class="trajectory" alt="trajectory plot" '
                     f'src="{_png_data_uri(trajectory_png)}">')
    else:
        parts.append('<p class="null">no trajectory plot</p>')
    parts.append("</section>")

    parts.extend(_tree_section(layout, root, snapshots, paths))
    for k, (heading, body) in enumerate(extra_sections):
        parts.append(f'<section id="extra-{k}"><h2>{_e(heading)}</h2>{_section_body(body)}'
                     "</section>")
    parts.append("</main></body></html>\n")

    write_text_atomic(path, "\n".join(parts))
    return path
