"""The trajectory plot of a dry run (``trajectory.png``), drawn with matplotlib.

matplotlib is imported lazily inside :func:`plot_trajectory` and used through its
object-oriented API (``Figure`` + the Agg canvas), never through ``pyplot``: the process-wide
backend is left alone and importing :mod:`nkauto.report` stays cheap.
"""
from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["plot_trajectory"]

_OBSTACLE = "#4e342e"
_LOW_ROCK = "#a1887f"
_PLANNED = "#1565c0"
_DRIVEN = "#d84315"
_TETHER = "#fdd835"
_FAULT = "#c2185b"
_STRATEGY = "#00695c"
_HATCHES = ("///", "\\\\\\", "xxx", "...", "ooo", "+++", "---", "|||")
_SOIL_COLOURS = ("#6a1b9a", "#00695c", "#ef6c00", "#283593", "#558b2f", "#ad1457")


def _xy(points: Any) -> np.ndarray:
    arr = np.asarray(points, dtype=float)
    if arr.size == 0:
        return np.zeros((0, 2))
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"expected an (N, 2) array of points, got shape {arr.shape}")
    return arr


def _drive_box(planned: Sequence[Any], driven: Any, lander: tuple[float, float, float] | None,
               *marks: Sequence[Any]) -> tuple[float, float, float, float] | None:
    """(x0, x1, y0, y1) around everything the rover did, padded by 15 % (at least 1 m) and at
    least 4 m across, or None when there is nothing to frame."""
    pts = [_xy(p) for p in planned] + ([_xy(driven)] if driven is not None else [])
    if lander is not None:
        lx, ly, lr = (float(v) for v in lander)
        pts.append(np.array([[lx - lr, ly - lr], [lx + lr, ly + lr]]))
    events, faults, strategies = marks
    pts += [np.array([[x, y]], dtype=float) for x, y, *_ in list(events) + list(strategies)]
    for _, stretch, place in faults:
        pts.append(stretch)
        if place is not None:
            x, y, r = place
            pts.append(np.array([[x - r, y - r], [x + r, y + r]]))
    arr = np.concatenate([p for p in pts if len(p)] or [np.zeros((0, 2))])
    arr = arr[np.isfinite(arr).all(axis=1)]
    if not len(arr):
        return None
    lo, hi = arr.min(axis=0), arr.max(axis=0)
    centre, half = (lo + hi) / 2, np.maximum((hi - lo) / 2 * 1.15, (hi - lo) / 2 + 1.0)
    half = np.maximum(half, 2.0)
    return (centre[0] - half[0], centre[0] + half[0], centre[1] - half[1], centre[1] + half[1])


def plot_trajectory(
    path_png: str | os.PathLike[str],
    *,
    terrain_heights: np.ndarray | None,
    terrain_resolution_m: float,
    terrain_origin_m: Sequence[float],
    rocks: Sequence[np.ndarray] = (),
    rock_heights: Sequence[float] = (),
    obstacle_height_m: float = 0.0,
    soils: Sequence[tuple[str, np.ndarray]] = (),
    lander_xy_radius: tuple[float, float, float] | None = None,
    sites: Mapping[str, tuple[float, float, bool]] | None = None,
    planned: Sequence[np.ndarray] = (),
    driven: np.ndarray | None = None,
    tether: np.ndarray | None = None,
    events: Iterable[tuple[float, float, str]] = (),
    faults: Iterable[tuple[str, np.ndarray, tuple[float, float, float] | None]] = (),
    strategies: Iterable[tuple[float, float, str]] = (),
    view: str = "drive",
    title: str = "Dry run: trajectory",
    figsize: tuple[float, float] = (9.0, 8.0),
    dpi: int = 110,
) -> str:
    """Draw the map of a run and save it as PNG; returns ``path_png`` as a string.

    ``terrain_heights[iy, ix]`` is the height (m) of the cell whose lower-left corner is
    ``terrain_origin_m + (ix, iy) * terrain_resolution_m`` (row 0 = lowest y). Rocks are
    polygons (``(N, 2)`` arrays, m); a rock at least ``obstacle_height_m`` high is drawn dark
    (an obstacle), a lower one light. ``lander_xy_radius`` is ``(x, y, radius)``; ``sites`` maps
    a name to ``(x, y, reached)``. ``planned`` paths are dashed, the ``driven`` path solid, the
    ``tether`` (its current polyline from the lander) thin yellow; ``events`` are ``(x, y,
    label)`` markers. ``faults`` are ``(label, stretch, place)``: the stretch of the driven
    path where the fault acted (a wide band), and its place ``(x, y, radius)`` for a fault
    that sits somewhere (a dashed disc) or None; a triangle marks the place, else the start;
    ``strategies`` are ``(x, y, label)`` where an ISC strategy was invoked. ``view="drive"``
    zooms to what the rover did (driven and planned paths, the lander, events, faults,
    strategies; sites outside are counted in a note), ``"terrain"`` shows the whole map. The
    image is ``figsize * dpi`` pixels.
    """
    if view not in ("drive", "terrain"):
        raise ValueError(f"view must be 'drive' or 'terrain', got {view!r}")
    from matplotlib import patheffects
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import PolyCollection
    from matplotlib.colors import LightSource
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Patch, Polygon

    path_png = os.fspath(path_png)
    # Fixed axes rectangles instead of a layout engine: one draw per save, stable pixel size.
    fig = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.085, 0.065, 0.79, 0.875))
    handles: list[Any] = []

    # -- terrain: hillshade over a height colour map --------------------------------------
    if terrain_heights is not None and np.size(terrain_heights) > 0:
        import matplotlib as mpl

        z = np.asarray(terrain_heights, dtype=float)
        if z.ndim != 2:
            raise ValueError(f"terrain_heights must be 2-D, got shape {z.shape}")
        res = float(terrain_resolution_m)
        x0, y0 = float(terrain_origin_m[0]), float(terrain_origin_m[1])
        extent = (x0, x0 + z.shape[1] * res, y0, y0 + z.shape[0] * res)
        finite = np.isfinite(z)
        zf = np.where(finite, z, np.nanmin(z) if finite.any() else 0.0)
        lo, hi = float(zf.min()), float(zf.max())
        if hi - lo < 1e-9:
            hi = lo + 1e-3
        # muted grey-blue ('bone', darkest third unused) so paths, rocks and sites stand out
        cmap = mpl.colors.ListedColormap(mpl.colormaps["bone"](np.linspace(0.4, 1.0, 256)),
                                         name="nk_terrain")
        norm = mpl.colors.Normalize(vmin=lo, vmax=hi)
        # origin='lower' with row 0 at the bottom: light from the north-west as seen on the map
        ls = LightSource(azdeg=315, altdeg=45)
        rgb = ls.shade(zf[::-1], cmap=cmap, norm=norm, vert_exag=1.0,
                       dx=res, dy=res, blend_mode="soft")[::-1]
        ax.imshow(rgb, extent=extent, origin="lower", interpolation="bilinear", zorder=0)
        sm = mpl.cm.ScalarMappable(norm=norm, cmap=cmap)
        cax = fig.add_axes((0.895, 0.2, 0.022, 0.6))
        cbar = fig.colorbar(sm, cax=cax)
        cbar.set_label("terrain height [m]")

    # -- soil patches (hatched) -----------------------------------------------------------
    soil_styles: dict[str, tuple[str, str]] = {}
    for name, polygon in soils:
        if str(name) not in soil_styles:
            k = len(soil_styles)
            soil_styles[str(name)] = (_HATCHES[k % len(_HATCHES)],
                                      _SOIL_COLOURS[k % len(_SOIL_COLOURS)])
        hatch, colour = soil_styles[str(name)]
        ax.add_patch(Polygon(_xy(polygon), closed=True, fill=False, hatch=hatch,
                             edgecolor=colour, linewidth=0.8, zorder=2))
    for name, (hatch, colour) in soil_styles.items():
        handles.append(Patch(facecolor="none", edgecolor=colour, hatch=hatch,
                             label=f"soil: {name}"))

    # -- rocks (one collection each for obstacles and low rocks) -------------------------
    heights = list(rock_heights) + [np.inf] * max(0, len(rocks) - len(rock_heights))
    obstacles = [_xy(p) for p, h in zip(rocks, heights) if h >= obstacle_height_m]
    low = [_xy(p) for p, h in zip(rocks, heights) if h < obstacle_height_m]
    if low:
        ax.add_collection(PolyCollection(low, facecolors=_LOW_ROCK, edgecolors="#5d4037",
                                         linewidths=0.5, zorder=3))
        handles.append(Patch(facecolor=_LOW_ROCK, edgecolor="#5d4037",
                             label=f"rock < {obstacle_height_m:g} m"))
    if obstacles:
        ax.add_collection(PolyCollection(obstacles, facecolors=_OBSTACLE, edgecolors="black",
                                         linewidths=0.6, zorder=3))
        handles.append(Patch(facecolor=_OBSTACLE, edgecolor="black",
                             label=f"obstacle ≥ {obstacle_height_m:g} m"))

    # -- lander ---------------------------------------------------------------------------
    if lander_xy_radius is not None:
        lx, ly, lr = (float(v) for v in lander_xy_radius)
        ax.add_patch(Circle((lx, ly), lr, facecolor="#eceff1", edgecolor="black",
                            linewidth=1.2, zorder=4))
        ax.plot([lx], [ly], marker="+", color="black", markersize=8, zorder=5)
        handles.append(Patch(facecolor="#eceff1", edgecolor="black", label="lander"))

    # -- paths ----------------------------------------------------------------------------
    first = True
    for plan in planned:
        p = _xy(plan)
        if len(p):
            ax.plot(p[:, 0], p[:, 1], linestyle="--", color=_PLANNED, linewidth=1.4, zorder=6,
                    label="planned" if first else None)
            first = False
    if not first:
        handles.append(Line2D([], [], linestyle="--", color=_PLANNED, label="planned"))
    if tether is not None and len(_xy(tether)):
        t = _xy(tether)
        outline = [patheffects.Stroke(linewidth=2.2, foreground="#212121"), patheffects.Normal()]
        ax.plot(t[:, 0], t[:, 1], color=_TETHER, linewidth=1.0, zorder=7, path_effects=outline)
        handles.append(Line2D([], [], color=_TETHER, linewidth=1.0, label="tether",
                              path_effects=outline))
    if driven is not None and len(_xy(driven)):
        d = _xy(driven)
        ax.plot(d[:, 0], d[:, 1], color=_DRIVEN, linewidth=1.8, zorder=8)
        ax.plot([d[0, 0]], [d[0, 1]], marker="o", color=_DRIVEN, markersize=5, zorder=9)
        ax.plot([d[-1, 0]], [d[-1, 1]], marker="s", color=_DRIVEN, markersize=6, zorder=9)
        handles.append(Line2D([], [], color=_DRIVEN, linewidth=1.8, label="driven"))

    # -- sites ----------------------------------------------------------------------------
    reached_any = missed_any = False
    for name, (sx, sy, reached) in (sites or {}).items():
        colour = "#2e7d32" if reached else "#c62828"
        reached_any |= bool(reached)
        missed_any |= not reached
        ax.plot([sx], [sy], marker="*", markersize=14, color=colour, markeredgecolor="black",
                markeredgewidth=0.6, zorder=10)
        ax.annotate(str(name), (sx, sy), xytext=(6, 6), textcoords="offset points",
                    fontsize=9, color=colour, fontweight="bold", zorder=11,
                    bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.7))
    if reached_any:
        handles.append(Line2D([], [], linestyle="none", marker="*", markersize=12,
                              color="#2e7d32", markeredgecolor="black", label="site reached"))
    if missed_any:
        handles.append(Line2D([], [], linestyle="none", marker="*", markersize=12,
                              color="#c62828", markeredgecolor="black", label="site missed"))

    # -- events ---------------------------------------------------------------------------
    events = list(events)
    for ex, ey, label in events:
        ax.plot([ex], [ey], marker="X", markersize=8, color="#6a1b9a",
                markeredgecolor="white", markeredgewidth=0.6, zorder=12)
        ax.annotate(str(label), (ex, ey), xytext=(6, -10), textcoords="offset points",
                    fontsize=8, color="#4a148c", zorder=12,
                    bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.7))
    if events:
        handles.append(Line2D([], [], linestyle="none", marker="X", markersize=8,
                              color="#6a1b9a", label="event"))

    # -- faults, where and while they acted; the strategies that answered ----------------
    faults = [(str(label), _xy(stretch), place) for label, stretch, place in faults]
    strategies = [(float(x), float(y), str(label)) for x, y, label in strategies]
    box = _drive_box(planned, driven, lander_xy_radius, events, faults, strategies) if view == "drive" else None
    mid_x = (box[0] + box[1]) / 2 if box is not None else None

    def side(x: float) -> tuple[float, str]:
        """Labels point away from the right edge (the colour bar is there) in the right half."""
        return (-1.0, "right") if mid_x is not None and x > mid_x else (1.0, "left")

    for k, (label, stretch, place) in enumerate(faults):
        if len(stretch):
            ax.plot(stretch[:, 0], stretch[:, 1], color=_FAULT, linewidth=7, alpha=0.35,
                    solid_capstyle="round", zorder=7.5)
        if place is not None:
            ax.add_patch(Circle(place[:2], place[2], facecolor=_FAULT, alpha=0.12, edgecolor=_FAULT,
                                linewidth=1.2, linestyle="--", zorder=7.4))
        at = place[:2] if place is not None else (stretch[0] if len(stretch) else None)
        if at is None:
            continue
        ax.plot([at[0]], [at[1]], marker="^", markersize=11, color=_FAULT,
                markeredgecolor="white", markeredgewidth=0.8, zorder=13)
        sign, ha = side(at[0])
        ax.annotate(label, (at[0], at[1]), xytext=(8 * sign, 8 + 12 * (k % 3)), ha=ha,
                    textcoords="offset points", fontsize=8, color=_FAULT, fontweight="bold", zorder=13,
                    bbox=dict(boxstyle="round,pad=0.2", fc="white", ec=_FAULT, lw=0.6, alpha=0.85))
    if faults:
        handles.append(Line2D([], [], color=_FAULT, linewidth=6, alpha=0.35, marker="^",
                              markersize=9, markerfacecolor=_FAULT, label="fault: where, while it acted"))
    for k, (x, y, label) in enumerate(strategies):
        ax.plot([x], [y], marker="P", markersize=10, color=_STRATEGY, markeredgecolor="white",
                markeredgewidth=0.8, zorder=13)
        sign, ha = side(x)
        ax.annotate(label, (x, y), xytext=(8 * sign, -16 - 12 * (k % 3)), textcoords="offset points",
                    fontsize=8, color=_STRATEGY, zorder=13, ha=ha,
                    bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.8))
    if strategies:
        handles.append(Line2D([], [], linestyle="none", marker="P", markersize=9, color=_STRATEGY,
                              label="ISC strategy invoked"))

    ax.set_aspect("equal", adjustable="datalim")
    if box is not None:
        pos = ax.get_position()  # widen the box to the axes' shape: equal aspect, no warning
        shape = (pos.width * figsize[0]) / (pos.height * figsize[1])
        cx, cy, hx, hy = (box[0] + box[1]) / 2, (box[2] + box[3]) / 2, (box[1] - box[0]) / 2, (box[3] - box[2]) / 2
        hx, hy = max(hx, hy * shape), max(hy, hx / shape)
        box = (cx - hx, cx + hx, cy - hy, cy + hy)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlim(box[0], box[1])
        ax.set_ylim(box[2], box[3])
        outside = [n for n, (sx, sy, _) in (sites or {}).items()
                   if not (box[0] <= sx <= box[1] and box[2] <= sy <= box[3])]
        if outside:
            ax.text(0.99, 0.01, f"zoomed to the drive; {len(outside)} site(s) outside the view",
                    transform=ax.transAxes, ha="right", va="bottom", fontsize=8, color="#37474f",
                    bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.8), zorder=14)
    else:
        ax.autoscale_view()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    ax.grid(True, linewidth=0.3, alpha=0.5)
    if handles:
        # fixed location: 'best' scans every data point and is slow for long paths
        ax.legend(handles=handles, loc="upper left", fontsize=8, framealpha=0.85)
    fig.savefig(path_png, dpi=dpi, format="png")
    return path_png
