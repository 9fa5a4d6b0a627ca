"""The sol's timeline: every event at the time it happened on Mars and at the time the ground
learned of it (or, for what goes up, when the ground sent it and when the lander got it).

The gap between the two marks is the link: the one-way light time plus the time the message
waited in the radio's queue (behind files) or in a blackout, plus any CFDP retransmission.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from nkauto.files import atomic_file

#: rows of the plot, top to bottom, by category
ROWS = ("panorama", "panorama file", "ground", "compound task", "fault", "isc event", "hypothesis", "strategy",
        "operator", "site reached", "measurement", "housekeeping", "telemetry file")


@dataclass
class TimelineEntry:
    """One event. ``direction``: ``down`` (happened on Mars, learned on ground), ``up`` (sent by
    the ground, received on Mars), ``ground`` (only on the ground: ``mars_s`` is None) or ``lost``
    (its report never reached the ground: ``ground_s`` is None)."""

    category: str
    what: str
    mars_s: float | None
    ground_s: float | None
    direction: str = "down"

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for k in ("mars_s", "ground_s"):
            if d[k] is not None:
                d[k] = round(d[k], 3)
        return d


def category_of(kind: str) -> str:
    return {"site_reached": "site reached", "isc_event": "isc event", "isc": "isc event", "strategy": "strategy",
            "fault": "fault", "operator": "operator", "hypothesis": "hypothesis", "measurement": "measurement",
            "downlink": "measurement", "timeout": "isc event", "plugin_error": "isc event"}.get(kind, kind)


def plot_timeline(entries: list[TimelineEntry], phases: list[tuple[str, float, float]], png: Path,
                  title: str, delay_s: float, blackouts: Sequence[tuple[float, float]] = (),
                  contacts: list[tuple[float, float]] | None = None) -> Path:
    """Draw the timeline into ``png`` (matplotlib, Agg; written through a temporary file)."""

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in ROWS if any(e.category == r for e in entries)]
    rows += sorted({e.category for e in entries} - set(rows))
    y = {r: k for k, r in enumerate(reversed(rows))}
    fig, ax = plt.subplots(figsize=(14.5, 0.5 * len(rows) + 2.6))
    colours = ["#dde8f5", "#f5ecd9", "#e0f0dc", "#efdcef"]
    for k, (name, t0, t1) in enumerate(phases):
        ax.axvspan(t0 / 3600, t1 / 3600, color=colours[k % len(colours)], zorder=0)
        ax.text((t0 + t1) / 7200, len(rows) - 0.35, name, ha="center", va="bottom", fontsize=8, color="#444")
    t_max = max([e.ground_s or 0.0 for e in entries] + [e.mars_s or 0.0 for e in entries] + [p[2] for p in phases])
    for k, (b0, b1) in enumerate(blackouts):
        if b0 <= t_max:
            ax.axvspan(b0 / 3600, min(b1, t_max) / 3600, facecolor="none", edgecolor="#555", hatch="///", lw=0,
                       zorder=0.5, label="link blackout" if k == 0 else None)
    if contacts is not None:  # the gaps between planned passes
        edges = [0.0] + [t for c in contacts for t in c] + [t_max]
        gaps = [(g0, g1) for g0, g1 in zip(edges[0::2], edges[1::2]) if g1 > g0]
        for k, (g0, g1) in enumerate(gaps):
            ax.axvspan(g0 / 3600, g1 / 3600, facecolor="none", edgecolor="#999", hatch="..", lw=0,
                       zorder=0.5, label="no contact (radios hold)" if k == 0 else None)
    seen_labels: set[str] = set()

    def label(name: str) -> str | None:
        if name in seen_labels:
            return None
        seen_labels.add(name)
        return name

    for e in entries:
        yy = y[e.category]
        if e.mars_s is not None and e.ground_s is not None:
            a, b = (e.mars_s, e.ground_s)
            ax.plot([a / 3600, b / 3600], [yy, yy], color="#888", lw=0.8, zorder=1)
        if e.mars_s is not None and e.direction != "lost":
            ax.plot(e.mars_s / 3600, yy, "o", color="#c0392b", ms=4, zorder=3,
                    label=label("on Mars (happened, or received)"))
        if e.direction == "lost" and e.mars_s is not None:  # lost reports have their Mars time
            ax.plot(e.mars_s / 3600, yy, "x", color="k", ms=7, zorder=4, label=label("never reached the ground"))
        if e.ground_s is not None:
            if e.direction == "up":
                ax.plot(e.ground_s / 3600, yy, "^", color="#1f5fa8", ms=5, zorder=3, label=label("sent by the ground"))
            elif e.direction == "ground":
                ax.plot(e.ground_s / 3600, yy, "D", color="#2e8b57", ms=5, zorder=3, label=label("ground decision"))
            else:
                ax.plot(e.ground_s / 3600, yy, "s", mfc="none", color="#1f5fa8", ms=5, zorder=3,
                        label=label("ground learned of it"))
    ax.set_yticks(list(y.values()), list(y.keys()))
    ax.set_ylim(-0.7, len(rows) + 0.2)
    ax.set_xlabel("time since the start of the sol (h)")
    ax.set_title(f"{title}\none-way light time {delay_s / 60:.1f} min: every ground mark lies at least that far "
                 "right of its Mars mark", fontsize=10)
    ax.grid(axis="x", color="#ccc", lw=0.5)
    ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=8, framealpha=0.9)
    fig.tight_layout()
    png = Path(png)
    with atomic_file(png) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return png
