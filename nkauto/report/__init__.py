"""Everything a dry run writes for a person: telemetry, plots, tree renderings, the report.

Inputs are plain data (arrays, dicts, a py_trees root), so this package never imports the
runner, the world or plugins. matplotlib is imported only when a plot is drawn.
See ``docs/reports.md`` for the files and their contents.
"""
from __future__ import annotations

from nkauto.report.html import Html, html_escape, render_value, write_report_html
from nkauto.report.plots import plot_trajectory
from nkauto.report.telemetry import (
    TICK_COLUMNS,
    TelemetryWriter,
    read_blackboard,
    read_events,
    read_feedback,
    read_meta,
    read_ticks,
    read_transitions,
    telemetry_tables,
)
from nkauto.report.tree_render import (
    LEVEL_COLOURS,
    STATUS_COLOURS,
    diff_statuses,
    dot_available,
    dot_to_svg,
    find_routine,
    node_kind,
    node_list,
    node_paths,
    routine_names,
    snapshot_statuses,
    tree_to_dot,
    tree_to_png,
    tree_to_svg,
    tree_to_text,
)

__all__ = [
    "TICK_COLUMNS",
    "TelemetryWriter",
    "read_ticks",
    "read_events",
    "read_transitions",
    "read_meta",
    "read_feedback",
    "read_blackboard",
    "telemetry_tables",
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
    "plot_trajectory",
    "write_report_html",
    "render_value",
    "html_escape",
    "Html",
]
