"""Writes a dry run's report directory: summary, telemetry, tree, trajectory plot, HTML page.

Everything is written into a fresh temporary sibling directory and moved into place at
the end, so an interrupted writer leaves nothing half-written behind. A run that an error ended
still gets its report (:func:`write_error_report`): summary.json with the outcome ``ERROR`` and
the error first, then whatever else can be drawn of it.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from nkauto import report
from nkauto.files import StagingDir
from nkauto.run.dry_run import RunResult
from nkauto.run.fault_schedule import jsonable


class ReportDir(StagingDir):
    """A report directory being written: its files are staged until :meth:`commit`."""


class OutputDir(Protocol):
    """Where a report's files are written: a :class:`ReportDir` or a folder inside one."""

    def path(self, name: str) -> Path: ...


def write_tree_files(root: Any, out: OutputDir, statuses: dict[str, str] | None = None) -> list[str]:
    """tree.svg by nkauto's own layout (shared subtrees once: graphviz would draw every copy, in
    one row), tree.dot of the whole tree for those who have graphviz."""
    out.path("tree.dot").write_text(report.tree_to_dot(root, statuses))
    out.path("tree.svg").write_text(report.tree_to_svg(root, statuses))
    return ["tree.dot", "tree.svg"]


def plot_run(result: RunResult, mission: Any, png: Path) -> str:
    w = mission.world
    world = result.world
    sites = {name: (s.position_m[0], s.position_m[1], name in result.ctx.sites_reached)
             for name, s in mission.sites.items()}
    planned = [np.asarray([p[:2] for p in plan.waypoints]) for plan in result.ctx.plans]
    tether = world.tether_polyline() if world is not None else None
    soils = [(p.name, p.polygon_m) for p in w.soils]
    if world is not None and hasattr(world, "soil_patches"):
        soils = [(p.name, p.polygon_m) for p in world.soil_patches()]
    events = [(e.x, e.y, e.kind) for e in result.ctx.isc_events if np.isfinite(e.x)]
    faults, strategies = fault_marks(result, mission.control.rate_hz)
    return report.plot_trajectory(
        png, terrain_heights=w.terrain.heights, terrain_resolution_m=w.terrain.resolution_m,
        terrain_origin_m=w.terrain.origin_m, rocks=[r.polygon_m for r in w.rocks],
        rock_heights=[r.height_m for r in w.rocks], obstacle_height_m=w.rover.obstacle_height_m,
        soils=soils, lander_xy_radius=(*w.lander.position_m, w.lander.radius_m), sites=sites,
        planned=planned, driven=result.driven, tether=tether, events=events, faults=faults,
        strategies=strategies,
        title=f"{mission.name}: {result.summary['outcome']}, "
              f"{len(result.summary['sites_reached'])}/{len(result.summary['sites_planned'])} sites")


def fault_marks(result: RunResult, rate_hz: float) -> tuple[list[tuple[str, np.ndarray, Any]],
                                                          list[tuple[float, float, str]]]:
    """For the plot: each fired fault as (label, where the rover drove while it acted on it,
    its place ``(x, y, radius)`` or None) and each ISC strategy invoked as (x, y, label), placed
    by the tick at its time (``driven`` has one true position per control tick). A placed fault
    (a soil patch, a rock) acts where it is, so its stretch is the driving inside it."""
    driven = result.driven
    faults: list[tuple[str, np.ndarray, Any]] = []
    strategies: list[tuple[float, float, str]] = []
    if not len(driven):
        return faults, strategies

    def tick(t_s: float) -> int:
        return min(max(int(round(float(t_s) * rate_hz)), 0), len(driven) - 1)

    for rec in result.summary.get("faults", []):
        if not rec.get("fired"):
            continue
        end = rec["ended_s"]
        first = tick(rec["start_s"])
        stretch = driven[first:(tick(end) if end is not None else len(driven) - 1) + 1]
        keep = np.isfinite(stretch).all(axis=1)
        when = f"{rec['start_s']:.0f}–{end:.0f} s" if end is not None else f"from {rec['start_s']:.0f} s"
        params = rec.get("params") or {}
        centre = params.get("placed_at_m") or params.get("center_m")
        place = None
        if centre is not None and params.get("radius_m") is not None:
            place = (float(centre[0]), float(centre[1]), float(params["radius_m"]))
            keep &= np.hypot(stretch[:, 0] - place[0], stretch[:, 1] - place[1]) <= place[2] + 0.05
            inside = np.flatnonzero(keep)
            if len(inside):  # when the rover was in it, which is what a strategy answers
                when += f", driven in {(first + inside[0]) / rate_hz:.0f}–{(first + inside[-1]) / rate_hz:.0f} s"
        faults.append((f"{rec['kind']} {when}", stretch[keep], place))
    for inv in result.summary.get("strategies_invoked", []):
        x, y = driven[tick(inv["t_s"])]
        if np.isfinite(x) and np.isfinite(y):
            strategies.append((float(x), float(y), f"{inv['strategy']} {inv['t_s']:.0f} s ({inv['event']})"))
    return faults, strategies


def write_run_report(result: RunResult, mission: Any, out: OutputDir) -> None:
    """summary.json, tree.dot/.svg, trajectory.png and report.html (telemetry is streamed
    separately by the runner)."""
    out.path("summary.json").write_text(json.dumps(result.summary, indent=2, default=_json_default) + "\n")
    final = result.snapshots[-1][2] if result.snapshots else None
    write_tree_files(result.root, out, final)
    png = out.path("trajectory.png")
    plot_run(result, mission, png)
    doubles = result.summary.get("test_doubles") or []
    marked = f" [TEST DOUBLE: {', '.join(d['role'] + ' ' + d['plugin'] for d in doubles)}]" if doubles else ""
    report.write_report_html(out.path("report.html"), title=f"nkauto dry run: {mission.name}{marked}",
                             summary=result.summary, snapshots=result.snapshots, root=result.root,
                             trajectory_png=png,
                             extra_sections=[("Localisation", _localisation_section(result.summary)),
                                             *event_sections(result.events)])


#: event kinds a person looks for first (the rest, hypotheses and localisation notes, go below)
MAIN_EVENT_KINDS = ("fault", "isc_event", "strategy", "safety_stop", "site_reached", "plugin_error",
                    "operator", "warning", "timeout", "measurement", "downlink")
#: at most this many events in a table of the report
MAX_EVENT_ROWS = 500


def event_sections(events: list[tuple[float, str, str]]) -> list[tuple[str, Any]]:
    """The report's events, grouped so that the ones that matter are not buried: faults, ISC
    events, strategies, safety stops, sites reached, plugin errors...; then the others
    (hypotheses, localisation notes) counted by kind, in a folded list."""
    def rows(chosen: list[tuple[float, str, str]]) -> list[dict[str, Any]]:
        return [{"t_s": round(t, 2), "kind": k, "detail": d} for t, k, d in chosen[:MAX_EVENT_ROWS]]

    main = [e for e in events if e[1] in MAIN_EVENT_KINDS]
    rest = [e for e in events if e[1] not in MAIN_EVENT_KINDS]
    counts = {kind: sum(1 for e in rest if e[1] == kind) for kind in dict.fromkeys(e[1] for e in rest)}
    folded = report.Html(
        "<details><summary>" + report.html_escape(", ".join(f"{k}: {n}" for k, n in counts.items()) or "none")
        + (f" (the first {MAX_EVENT_ROWS} shown)" if len(rest) > MAX_EVENT_ROWS else "")
        + "</summary>" + report.render_value(rows(rest)) + "</details>")
    return [("Events", rows(main) or "no faults, ISC events, strategies or sites"), ("Other events", folded)]


def write_error_report(result: RunResult, mission: Any, out: OutputDir) -> None:
    """The report of a run that an error ended: summary.json (outcome, error, what the run got
    to) always; the tree, plot and page where they can still be made (``report_incomplete`` in
    the summary says why not)."""
    summary = out.path("summary.json")
    summary.write_text(json.dumps(result.summary, indent=2, default=_json_default) + "\n")
    try:
        write_run_report(result, mission, out)
    except Exception as exc:  # noqa: BLE001 - the summary is what must be there
        result.summary["report_incomplete"] = f"{type(exc).__name__}: {exc}"
        summary.write_text(json.dumps(result.summary, indent=2, default=_json_default) + "\n")


def _localisation_section(summary: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per stretch of the run in one localisation mode: from when, which mode, how it began."""
    loc = summary.get("localisation") or {}
    counts = loc.get("fixes_by_mode", {})
    return [{"from_t_s": h["t_s"], "mode": h["to"], "fixes in this mode (whole run)": counts.get(h["to"], 0),
             "first fix": "ok" if h["ok"] else h["status"]} for h in loc.get("handovers", [])]


def _json_default(value: Any) -> Any:
    """json.dumps fallback: numpy values as plain JSON, anything else as its text."""
    plain = jsonable(value)
    return str(value) if plain is value else plain
