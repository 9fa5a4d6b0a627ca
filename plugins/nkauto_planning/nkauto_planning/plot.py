"""Plots of ground plans: the TCM or ROG map, the corridor, the refined path and the PSL."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from nkauto_planning.tcm import TCM, rog_rgb


def _ax_map(ax, tcm: TCM, layer: str = "rog", step: int | None = None):
    dem = tcm.dem
    ny, nx = tcm.rog.shape
    step = step or max(1, max(ny, nx) // 800)
    x0, x1, y0, y1 = dem.extent
    r = dem.resolution / 2
    ext = (x0 - r, x1 + r, y0 - r, y1 + r)
    if layer == "rog":
        ax.imshow(rog_rgb(tcm.rog[::step, ::step]), origin="lower", extent=ext, interpolation="nearest")
    else:
        c = np.where(np.isfinite(tcm.cost), tcm.cost, np.nan)[::step, ::step]
        im = ax.imshow(c, origin="lower", extent=ext, cmap="viridis", interpolation="nearest")
        ax.figure.colorbar(im, ax=ax, shrink=0.7, label="cost per metre")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def plot_plan(tcm: TCM, result, path: str | Path, planner=None, title: str = "") -> Path:
    """Two panels (TCM cost, ROG) with the corridor, the refined path and the PSL segments."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(15, 7))
    for ax, layer in zip(axes, ("tcm", "rog")):
        _ax_map(ax, tcm, layer)
        if result.corridor is not None and planner is not None:
            cf = planner.cf
            corr = result.corridor
            ys, xs = np.nonzero(corr)
            cx = planner.dem.origin[0] + (xs + 0.5) * cf * planner.res - 0.5 * planner.res
            cy = planner.dem.origin[1] + (ys + 0.5) * cf * planner.res - 0.5 * planner.res
            ax.scatter(cx, cy, s=2, c="cyan", marker="s", alpha=0.25, linewidths=0, label="restrain grid")
        if result.coarse_path_xy is not None:
            c = result.coarse_path_xy
            ax.plot(c[:, 0], c[:, 1], "b-", lw=0.8, label="corridor path (stage 1)")
        if result.path_xy is not None:
            p = result.path_xy
            ax.plot(p[:, 0], p[:, 1], "m-", lw=1.2, label="refined path (stage 2)")
        if result.waypoints:
            w = np.array([wp[:2] for wp in result.waypoints])
            ax.plot(w[:, 0], w[:, 1], "k.-", lw=1.5, ms=5, label=f"PSL ({len(result.segments)} segments)")
        ax.plot(*result.start[:2], "ws", mec="k", ms=8)
        ax.plot(*result.goal[:2], "w*", mec="k", ms=12)
    axes[1].legend(loc="upper left", fontsize=8)
    fig.suptitle(title or f"{result.mode} plan: {result.status}, cost {result.cost:.2f}, {result.length_m:.2f} m, "
                 f"{result.plan_ms:.0f} ms")
    return _save(fig, path)


def plot_ring(tcm: TCM, sites, order, legs_xy: list[np.ndarray], path: str | Path, title: str = "") -> Path:
    """The ROG map with the sites (numbered in visit order) and each leg's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 9))
    _ax_map(ax, tcm, "rog")
    for p in legs_xy:
        if p is not None and len(p):
            ax.plot(p[:, 0], p[:, 1], "k-", lw=1.2)
    rank = {name: k + 1 for k, name in enumerate(order.order)}
    for s in sites:
        visited = s.name in rank
        ax.plot(s.x, s.y, "o", ms=9, mfc="white" if visited else "none", mec="k" if s.priority <= 1 else "b")
        ax.annotate(f"{s.name}" + (f" #{rank[s.name]}" if visited else " (skipped)"), (s.x, s.y),
                    textcoords="offset points", xytext=(6, 6), fontsize=7)
    ax.set_title(title or f"ring plan: {len(order.order)} sites, tether {order.used_m:.1f} of {order.budget_m:.0f} m")
    return _save(fig, path)


def _save(fig, path: str | Path) -> Path:
    """Lay out, write the PNG (creating its folder) and free the figure."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
