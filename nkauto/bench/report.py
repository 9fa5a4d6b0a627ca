"""``nkauto bench report``: what recording a run costs.

- telemetry: rows per second written by :class:`~nkauto.report.TelemetryWriter` (batched inserts
  into a temporary SQLite file renamed at the end), against plain ``sqlite3`` ``executemany`` of
  the same rows in one transaction (the baseline, measured in the same run);
- the trajectory plot: seconds for a 300 x 300 terrain with a 5 000-point track (matplotlib's
  import paid before timing).
"""
from __future__ import annotations

import argparse
import sqlite3
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from nkauto.report import TelemetryWriter, plot_trajectory


def _row(i: int) -> dict[str, object]:
    return dict(tick=i, t_s=i * 0.05, x=1.0, y=2.0, yaw=0.1, est_x=1.0, est_y=2.0, est_yaw=0.1, cmd_left=0.2,
                cmd_right=0.2, tree_status="RUNNING", active_node="a/b", sinkage_m=0.0, tether_m=1.0, stuck=0)


def telemetry_rows_per_s(rows: int, folder: Path) -> tuple[float, float]:
    """(TelemetryWriter rows/s, bare sqlite3 executemany rows/s)."""
    t0 = time.perf_counter()
    w = TelemetryWriter(folder / f"t{time.perf_counter_ns()}.sqlite")
    for i in range(rows):
        w.write(_row(i))
    w.close()
    ours = rows / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    conn = sqlite3.connect(folder / f"b{time.perf_counter_ns()}.sqlite")
    keys = list(_row(0))
    conn.execute(f"CREATE TABLE ticks ({', '.join(keys)})")
    conn.executemany(f"INSERT INTO ticks VALUES ({', '.join('?' * len(keys))})",
                     (tuple(_row(i).values()) for i in range(rows)))
    conn.commit()
    conn.close()
    return ours, rows / (time.perf_counter() - t0)


def plot_seconds(folder: Path) -> float:
    n, res = 300, 0.05
    yy, xx = np.mgrid[0:n, 0:n] * res
    th = np.linspace(0, 6, 5000)
    driven = np.c_[th * np.cos(th) / 1.2, th * np.sin(th) / 1.2]
    kw = dict(terrain_heights=0.2 * np.sin(xx / 2) + 0.1 * np.cos(yy / 3), terrain_resolution_m=res,
              terrain_origin_m=(-7.5, -7.5), driven=driven, sites={"A": (3.0, 2.0, True)},
              planned=[np.array([[0.0, 0.0], [3.0, 2.0]])])
    plot_trajectory(folder / "warm.png", **kw)  # matplotlib's import and font cache, once
    t0 = time.perf_counter()
    plot_trajectory(folder / "trajectory.png", **kw, figsize=(8.0, 6.0), dpi=100)
    return time.perf_counter() - t0


def cmd_bench_report(args: argparse.Namespace) -> int:
    with tempfile.TemporaryDirectory(prefix="nkauto-bench-report-") as tmp:
        folder = Path(tmp)
        tel = [telemetry_rows_per_s(args.rows, folder) for _ in range(args.repeats)]
        plots = [plot_seconds(folder) for _ in range(args.repeats)]
    ours = statistics.median(t[0] for t in tel)
    bare = statistics.median(t[1] for t in tel)
    print(f"telemetry: {args.rows:,} rows, median of {args.repeats}")
    print(f"  TelemetryWriter        {ours:>12,.0f} rows/s")
    print(f"  sqlite3 executemany    {bare:>12,.0f} rows/s (baseline)   ratio {ours / bare:.2f}")
    print(f"  a 20 000-tick run records in {20_000 / ours:.2f} s")
    print(f"trajectory plot (300 x 300 terrain, 5 000-point track): {statistics.median(plots):.2f} s median")
    return 0
