"""Tests for nkauto.report: telemetry, tree rendering, plots and the HTML report."""
from __future__ import annotations

import base64
import os
import random
import re
import sqlite3
import struct
import subprocess
import sys
import xml.etree.ElementTree as ET
from html.parser import HTMLParser

import numpy as np
import py_trees
import pytest

from nkauto import report
from nkauto.report import (
    STATUS_COLOURS,
    TelemetryWriter,
    diff_statuses,
    dot_available,
    dot_to_svg,
    node_list,
    node_paths,
    plot_trajectory,
    read_events,
    read_meta,
    read_ticks,
    read_transitions,
    snapshot_statuses,
    tree_to_dot,
    tree_to_svg,
    tree_to_text,
    write_report_html,
)

SVG_NS = "{http://www.w3.org/2000/svg}"
Status = py_trees.common.Status


# -- helpers ---------------------------------------------------------------------------------
def small_tree():
    """mission(seq) -> [approach(sel) -> [drive, drive], guard(inverter) -> check, par -> [a, b]]"""
    drive1 = py_trees.behaviours.Failure("drive")
    drive2 = py_trees.behaviours.Success("drive")
    drive1.nk_level, drive1.nk_kind = "action", "leaf"
    drive2.nk_level, drive2.nk_kind = "action", "leaf"
    approach = py_trees.composites.Selector("approach", memory=False, children=[drive1, drive2])
    approach.nk_level, approach.nk_kind = "task", "routine"
    check = py_trees.behaviours.Success("check")
    guard = py_trees.decorators.Inverter("guard", child=check)
    par = py_trees.composites.Parallel(
        "par", policy=py_trees.common.ParallelPolicy.SuccessOnAll(),
        children=[py_trees.behaviours.Running("a"), py_trees.behaviours.Success("b")],
    )
    return py_trees.composites.Sequence("mission", memory=True, children=[approach, guard, par])


def random_tree(n_target=300, seed=3):
    rng = random.Random(seed)
    count = [0]
    names = ["drive_to", "sense", "wait", "check_tether", "measure"]

    def build(depth):
        count[0] += 1
        if depth == 0 or count[0] >= n_target:
            leaf = py_trees.behaviours.Success(rng.choice(names))
            leaf.nk_level = rng.choice(["actuation", "action", "piloting"])
            return leaf
        if rng.random() < 0.15:
            return py_trees.decorators.Inverter("inv", child=build(depth - 1))
        kids = [build(depth - 1) for _ in range(rng.randint(2, 4))]
        node = py_trees.composites.Sequence(rng.choice(["approach", "recover"]), memory=True,
                                            children=kids)
        node.nk_level = rng.choice(["task", "activity"])
        return node

    return build(6)


def svg_boxes(svg_text):
    """{path: (x, y, w, h, fill)} from the node groups of our SVG."""
    root = ET.fromstring(svg_text)
    out = {}
    for g in root.iter(f"{SVG_NS}g"):
        if "node" not in (g.get("class") or "").split():
            continue
        rect = g.find(f"{SVG_NS}rect")
        out[g.get("data-path")] = (float(rect.get("x")), float(rect.get("y")),
                                   float(rect.get("width")), float(rect.get("height")),
                                   rect.get("fill"), g)
    return out


def png_size(path):
    with open(path, "rb") as fh:
        head = fh.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


def tmp_leftovers(directory):
    return [name for name in os.listdir(directory) if name.endswith(".tmp")]


# -- telemetry -------------------------------------------------------------------------------
def test_telemetry_round_trip_with_nulls(tmp_path):
    path = tmp_path / "telemetry.sqlite"
    with TelemetryWriter(path) as tw:
        tw.write(dict(tick=0, t_s=0.0, x=1.0, y=2.0, yaw=0.5, est_x=None, est_y=None,
                      est_yaw=None, cmd_left=0.1, cmd_right=-0.1, tree_status=Status.RUNNING,
                      active_node="mission/approach", sinkage_m=0.01, tether_m=3.0,
                      stuck=False))
        # missing optional columns are NULL too; numpy scalars are accepted
        tw.write(dict(tick=1, t_s=np.float64(0.1), x=np.float32(1.5), y=2.5, yaw=0.6,
                      est_x=1.4, est_y=2.4, est_yaw=0.55, tree_status="SUCCESS", stuck=True))
        tw.event(0.05, "fault", "wheel slip on left track")
        tw.event(0.07, "plugin_error", "nkauto_sim: boom")
        tw.transition(1, 0.1, "mission/approach", Status.RUNNING, Status.SUCCESS)
        tw.meta("mission", "demo")
        tw.meta("seed", 42)
        tw.meta("seed", 43)  # replaces
    ticks = read_ticks(path)
    assert list(ticks["tick"]) == [0, 1]
    assert ticks["tick"].dtype == np.int64
    assert np.allclose(ticks["x"], [1.0, 1.5])
    assert np.isnan(ticks["est_x"][0]) and ticks["est_x"][1] == pytest.approx(1.4)
    assert np.isnan(ticks["cmd_left"][1]) and ticks["cmd_left"][0] == pytest.approx(0.1)
    assert list(ticks["tree_status"]) == ["RUNNING", "SUCCESS"]
    assert list(ticks["active_node"]) == ["mission/approach", None]
    assert ticks["stuck"].dtype == bool and list(ticks["stuck"]) == [False, True]
    assert set(ticks) == {name for name, _ in report.TICK_COLUMNS}
    assert read_events(path) == [(0.05, "fault", "wheel slip on left track"),
                                 (0.07, "plugin_error", "nkauto_sim: boom")]
    assert read_transitions(path) == [(1, 0.1, "mission/approach", "RUNNING", "SUCCESS")]
    assert read_meta(path) == {"telemetry_schema": "2", "mission": "demo", "seed": "43"}
    # the schema is the documented one
    conn = sqlite3.connect(path)
    cols = [(r[1], r[2]) for r in conn.execute("PRAGMA table_info(ticks)")]
    conn.close()
    assert cols == list(report.TICK_COLUMNS)


def test_telemetry_rejects_bad_rows(tmp_path):
    tw = TelemetryWriter(tmp_path / "t.sqlite")
    with pytest.raises(KeyError, match="speeed"):
        tw.write({"tick": 0, "t_s": 0.0, "speeed": 1.0})
    with pytest.raises(KeyError):
        tw.write({"x": 1.0})
    tw.abort()
    with pytest.raises(RuntimeError):
        tw.write({"tick": 0, "t_s": 0.0})


def test_telemetry_flushes_in_batches_and_is_cheap(tmp_path):
    path = tmp_path / "t.sqlite"
    tw = TelemetryWriter(path, batch_size=10)
    for i in range(25):
        tw.write({"tick": i, "t_s": i * 0.1, "x": float(i)})
    assert tw.rows_written == 20 and tw.flushes == 2  # two full batches sent, 5 still buffered
    tw.close()
    assert len(read_ticks(path)["tick"]) == 25

    big = TelemetryWriter(tmp_path / "big.sqlite")
    row = dict(tick=0, t_s=0.0, x=1.0, y=2.0, yaw=0.1, est_x=1.0, est_y=2.0, est_yaw=0.1,
               cmd_left=0.2, cmd_right=0.2, tree_status="RUNNING", active_node="a/b",
               sinkage_m=0.0, tether_m=1.0, stuck=False)
    for i in range(20_000):  # its speed: nkauto bench report
        row["tick"] = i
        row["t_s"] = i * 0.05
        big.write(row)
    big.close()
    assert big.flushes == 20  # default batch of 1000
    assert read_ticks(tmp_path / "big.sqlite")["tick"][-1] == 19_999


def test_telemetry_is_atomic(tmp_path):
    path = tmp_path / "telemetry.sqlite"
    tw = TelemetryWriter(path, batch_size=2)
    for i in range(5):
        tw.write({"tick": i, "t_s": float(i)})
    assert not path.exists()  # nothing at the target until close
    assert os.path.exists(tw.temp_path)
    tw.abort()
    assert not path.exists() and tmp_leftovers(tmp_path) == []

    tw = TelemetryWriter(path)
    tw.write({"tick": 0, "t_s": 0.0})
    assert tw.close() == str(path)
    assert path.exists() and tmp_leftovers(tmp_path) == []
    assert tw.close() == str(path)  # idempotent

    # a failing run keeps the previous file untouched and leaves no temp file
    with pytest.raises(ZeroDivisionError):
        with TelemetryWriter(path) as tw2:
            tw2.write({"tick": 7, "t_s": 7.0})
            raise ZeroDivisionError("boom inside the with block")
    assert list(read_ticks(path)["tick"]) == [0]
    assert tmp_leftovers(tmp_path) == []


# -- tree structure --------------------------------------------------------------------------
def test_node_list_is_preorder():
    root = small_tree()
    assert [b.name for b in node_list(root)] == [
        "mission", "approach", "drive", "drive", "guard", "check", "par", "a", "b"]


def test_node_paths_unique_for_repeated_names():
    root = small_tree()
    paths = node_paths(root)
    nodes = node_list(root)
    assert len(paths) == len(nodes)
    values = [paths[id(b)] for b in nodes]
    assert len(set(values)) == len(values)
    assert values[:4] == ["mission", "mission/approach", "mission/approach/drive#0",
                          "mission/approach/drive#1"]
    assert paths[id(nodes[5])] == "mission/guard/check"
    # stable: rebuilding the same tree gives the same paths
    assert sorted(node_paths(small_tree()).values()) == sorted(values)
    # separators inside names cannot create collisions
    tricky = py_trees.composites.Sequence("r", memory=True, children=[
        py_trees.composites.Sequence("a", memory=True, children=[py_trees.behaviours.Success("b")]),
        py_trees.behaviours.Success("a/b"),
        py_trees.behaviours.Success("a#0"),
        py_trees.behaviours.Success("a#0"),
    ])
    tp = list(node_paths(tricky).values())
    assert len(set(tp)) == len(tp) == 6


def test_snapshot_and_diff_statuses():
    root = small_tree()
    before = snapshot_statuses(root)
    assert set(before.values()) == {"INVALID"}
    root.tick_once()
    after = snapshot_statuses(root)
    assert after["mission/approach/drive#0"] == "FAILURE"
    assert after["mission/approach/drive#1"] == "SUCCESS"
    assert after["mission/guard"] == "FAILURE"
    assert after["mission"] == "FAILURE"
    changes = diff_statuses(before, after)
    assert ("mission/approach", "INVALID", "SUCCESS") in changes
    assert all(old != new for _, old, new in changes)
    assert "mission/par" not in {p for p, _, _ in changes}  # never ticked: unchanged
    assert diff_statuses(after, after) == []


# -- text ------------------------------------------------------------------------------------
def test_tree_to_text_names_glyphs_levels():
    root = small_tree()
    root.tick_once()
    statuses = snapshot_statuses(root)
    text = tree_to_text(root, statuses)
    lines = text.splitlines()
    assert len(lines) == len(node_list(root))
    for b, line in zip(node_list(root), lines):
        assert b.name in line
    assert "✘" in lines[2] and "✔" in lines[3]  # drive#0 failed, drive#1 succeeded
    assert "(task, routine)" in lines[1] and "(action, leaf)" in lines[2]
    assert lines[1].startswith("    ") and lines[2].startswith("        ")
    assert "−" in lines[6]  # par never ticked
    plain = tree_to_text(root, statuses, unicode=False)
    assert plain.isascii()
    structure = tree_to_text(root)
    assert "✔" not in structure and "✘" not in structure


# -- DOT -------------------------------------------------------------------------------------
def test_tree_to_dot_is_plausible_and_coloured():
    root = small_tree()
    root.tick_once()
    statuses = snapshot_statuses(root)
    dot = tree_to_dot(root, statuses)
    assert dot.lstrip().startswith("digraph")
    assert dot.count("{") == dot.count("}") == 1
    declared = re.findall(r"^\s*(n\d+) \[", dot, flags=re.M)
    edges = re.findall(r"^\s*(n\d+) -> (n\d+);", dot, flags=re.M)
    nodes = node_list(root)
    assert len(declared) == len(set(declared)) == len(nodes)
    assert len(edges) == len(nodes) - 1
    assert all(a in declared and b in declared for a, b in edges)
    for b in nodes:
        assert re.search(r'label="[^"]*' + re.escape(b.name), dot)
    paths = node_paths(root)
    for b in nodes:
        line = next(l for l in dot.splitlines() if f'tooltip="{paths[id(b)]}"' in l)
        fill, pen = STATUS_COLOURS[statuses[paths[id(b)]]]
        assert f'fillcolor="{fill}"' in line and f'color="{pen}"' in line
    assert "shape=octagon" in dot and "shape=ellipse" in dot and "→ mission" in dot
    # quotes and backslashes in names stay inside the string
    odd = py_trees.behaviours.Success('say "hi" \\ now')
    dot2 = tree_to_dot(odd)
    assert 'label="say \\"hi\\" \\\\ now"' in dot2


def test_dot_binary_is_optional(monkeypatch):
    assert isinstance(dot_available(), bool)
    monkeypatch.setattr("shutil.which", lambda name: None)
    assert dot_available() is False
    assert dot_to_svg("digraph { a -> b; }") is None


@pytest.mark.skipif(os.name != "posix", reason="uses a shell-script stand-in for dot")
def test_dot_to_svg_runs_dot_from_path(tmp_path, monkeypatch):
    fake = tmp_path / "dot"
    fake.write_text("#!/bin/sh\n[ \"$1\" = -Tsvg ] || exit 3\n"
                    "grep -q digraph || exit 4\necho '<svg>ok</svg>'\n")
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", str(tmp_path) + os.pathsep + os.environ.get("PATH", ""))
    assert dot_available()
    assert dot_to_svg(tree_to_dot(small_tree())) == "<svg>ok</svg>\n"
    assert dot_to_svg("not a graph") is None  # non-zero exit -> None


@pytest.mark.skipif(not dot_available(), reason="graphviz dot not installed")
def test_dot_to_svg_with_graphviz():
    svg = dot_to_svg(tree_to_dot(small_tree()))
    assert svg is not None and "<svg" in svg


# -- SVG -------------------------------------------------------------------------------------
def test_tree_to_svg_names_colours_and_layout():
    root = small_tree()
    root.tick_once()
    statuses = snapshot_statuses(root)
    svg = tree_to_svg(root, statuses)
    doc = ET.fromstring(svg)
    assert doc.tag == f"{SVG_NS}svg" and doc.get("viewBox")
    texts = " ".join(t.text or "" for t in doc.iter(f"{SVG_NS}text"))
    for b in node_list(root):
        assert b.name in texts
    boxes = svg_boxes(svg)
    paths = node_paths(root)
    assert set(boxes) == set(paths.values())
    for path, (*_, fill, g) in boxes.items():
        assert fill == STATUS_COLOURS[statuses[path]][0]
        assert g.get("data-status") == statuses[path]
    # levels are marked with a bar and as data
    assert boxes["mission/approach"][5].get("data-level") == "task"
    # siblings side by side without overlap; parents centred over their children
    for parent in node_list(root):
        kids = list(getattr(parent, "children", []))
        if not kids:
            continue
        ranges = [(boxes[paths[id(k)]][0], boxes[paths[id(k)]][0] + boxes[paths[id(k)]][2])
                  for k in kids]
        for (_l1, r1), (l2, _r2) in zip(ranges, ranges[1:]):
            assert r1 <= l2
        px, _, pw, *_ = boxes[paths[id(parent)]]
        centre = (ranges[0][0] + ranges[0][1] + ranges[-1][0] + ranges[-1][1]) / 4
        assert px + pw / 2 == pytest.approx(centre, abs=0.2)  # coordinates have 1 decimal
        py = boxes[paths[id(parent)]][1]
        assert all(boxes[paths[id(k)]][1] > py for k in kids)
    # without statuses the fill is not a status colour for leaves with a level
    plain = svg_boxes(tree_to_svg(root))
    assert plain["mission/approach/drive#0"][4] == report.LEVEL_COLOURS["action"][0]


def test_tree_to_svg_large_tree_no_overlap():
    root = random_tree(300)
    nodes = node_list(root)
    assert len(nodes) >= 250
    svg = tree_to_svg(root, snapshot_statuses(root))
    doc = ET.fromstring(svg)
    vb = [float(v) for v in doc.get("viewBox").split()]
    boxes = svg_boxes(svg)
    assert len(boxes) == len(nodes)
    rows: dict[float, list[tuple[float, float]]] = {}
    for x, y, w, h, *_ in boxes.values():
        assert 0 <= x and x + w <= vb[2] and y + h <= vb[3]
        rows.setdefault(y, []).append((x, x + w))
    for ranges in rows.values():  # no two boxes of one depth overlap anywhere in the tree
        ranges.sort()
        for (_l1, r1), (l2, _r2) in zip(ranges, ranges[1:]):
            assert r1 <= l2


def test_tree_to_svg_wide_parent_over_narrow_child():
    # a parent wider than its children must push its band right, not overlap its neighbour
    long_name = "a_decorator_with_a_rather_long_name"
    root = py_trees.composites.Sequence("r", memory=True, children=[
        py_trees.behaviours.Success("y"),
        py_trees.decorators.Inverter(long_name, child=py_trees.behaviours.Success("x")),
        py_trees.behaviours.Success("z"),
    ])
    boxes = svg_boxes(tree_to_svg(root))
    row = sorted((boxes[p][0], boxes[p][0] + boxes[p][2])
                 for p in ("r/y", f"r/{long_name}", "r/z"))
    for (_l1, r1), (l2, _r2) in zip(row, row[1:]):
        assert r1 <= l2
    assert min(b[0] for b in boxes.values()) >= 0
    dec, child = boxes[f"r/{long_name}"], boxes[f"r/{long_name}/x"]
    assert dec[0] + dec[2] / 2 == pytest.approx(child[0] + child[2] / 2, abs=0.2)


def test_svg_escapes_markup_in_names():
    root = py_trees.composites.Sequence("<script>alert('x')</script> & co", memory=True,
                                        children=[py_trees.behaviours.Success("a\x01b")])
    svg = tree_to_svg(root)
    ET.fromstring(svg)  # still well-formed XML
    assert "<script>" not in svg and "&lt;script&gt;" in svg


# -- plots -----------------------------------------------------------------------------------
def _plot_inputs(n=300):
    res = 0.05
    yy, xx = np.mgrid[0:n, 0:n] * res
    heights = 0.2 * np.sin(xx / 2) + 0.1 * np.cos(yy / 3)
    square = np.array([[0.0, 0.0], [0.4, 0.0], [0.4, 0.4], [0.0, 0.4]])
    th = np.linspace(0, 6, 5000)
    driven = np.c_[th * np.cos(th) / 1.2, th * np.sin(th) / 1.2]
    return dict(
        terrain_heights=heights, terrain_resolution_m=res, terrain_origin_m=(-7.5, -7.5),
        rocks=[square + (2, 2), square + (-3, 1)], rock_heights=[0.3, 0.05],
        obstacle_height_m=0.1,
        soils=[("loose", np.array([[1.0, -1.0], [3.0, -1.0], [3.0, -3.0]]))],
        lander_xy_radius=(0.0, 0.0, 0.8),
        sites={"A": (3.0, 2.0, True), "B": (-4.0, 4.0, False)},
        planned=[np.array([[0.0, 0.0], [3.0, 2.0]]), np.array([[3.0, 2.0], [-4.0, 4.0]])],
        driven=driven, tether=np.array([[0.0, 0.0], driven[-1]]),
        events=[(2.0, 1.0, "fault: slip")],
    )


def test_plot_trajectory_writes_png_of_expected_size(tmp_path):
    out = tmp_path / "trajectory.png"
    result = plot_trajectory(out, **_plot_inputs(300), figsize=(8.0, 6.0), dpi=100)  # its time: bench report
    assert result == str(out)
    assert out.stat().st_size > 10_000
    assert png_size(out) == (800, 600)
    # default size, no terrain, nothing optional
    bare = plot_trajectory(tmp_path / "bare.png", terrain_heights=None, terrain_resolution_m=0.1,
                           terrain_origin_m=(0, 0), driven=np.zeros((0, 2)))
    assert png_size(bare) == (990, 880)


def test_plot_trajectory_draws_the_paths(tmp_path):
    # the driven path (orange-red) must actually be in the picture
    import matplotlib.image as mpimg

    inputs = _plot_inputs(30)
    inputs.update(terrain_heights=None, rocks=[], soils=[], sites={}, events=[], planned=[],
                  tether=None, lander_xy_radius=None)
    with_path = mpimg.imread(plot_trajectory(tmp_path / "p.png", **inputs))
    inputs["driven"] = np.zeros((0, 2))
    inputs["sites"] = {"A": (3.0, 2.0, True)}
    without = mpimg.imread(plot_trajectory(tmp_path / "q.png", **inputs))
    orange = np.array([0xd8, 0x43, 0x15]) / 255

    def n_orange(img):
        return int((np.abs(img[..., :3] - orange).sum(axis=-1) < 0.1).sum())

    assert n_orange(with_path) > 500
    assert n_orange(without) < 50


def test_report_import_is_light():
    # (pydot may appear: py_trees.display imports it; that is py_trees' business)
    code = ("import sys, nkauto.report; "
            "bad = [m for m in sys.modules if m == 'matplotlib' or m.startswith("
            "('nkauto.run', 'nkauto.sim', 'nkauto_'))]; print(bad)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=os.path.dirname(os.path.dirname(__file__)))
    assert out.stdout.strip() == "[]"


# -- HTML ------------------------------------------------------------------------------------
class _Collect(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags: list[str] = []
        self.stack: list[str] = []
        self.errors: list[str] = []
        self.void = {"meta", "img", "input", "br", "hr", "link", "rect", "path"}

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        if tag not in self.void:
            self.stack.append(tag)

    def handle_startendtag(self, tag, attrs):
        self.tags.append(tag)

    def handle_endtag(self, tag):
        if tag in self.void:
            return
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(tag)
        else:
            self.stack.pop()


def test_report_html_self_contained(tmp_path):
    root = small_tree()
    evil = py_trees.behaviours.Success("<script>alert(1)</script>")
    root.add_child(evil)
    s0 = snapshot_statuses(root)
    root.tick_once()
    s1 = snapshot_statuses(root)
    png = plot_trajectory(tmp_path / "trajectory.png", **_plot_inputs(20))
    out = write_report_html(
        tmp_path / "report.html", title="Run <1> & co",
        summary={"outcome": "failure", "sites": {"A": {"reached": True, "t_s": 12.25}},
                 "faults": [{"kind": "slip", "t_s": 3.0}, {"kind": "tether", "t_s": 5.5}],
                 "counts": np.array([1, 2, 3]), "note": "<b>bold?</b>"},
        snapshots=[(0.0, "start", s0), (12.5, "end <final>", s1), (13.0, "again", s1)],
        root=root, trajectory_png=png,
        extra_sections=[("Events", "t=3.0 fault <slip>"), ("Raw", report.Html("<p id='raw'>ok</p>"))],
    )
    text = open(out, encoding="utf-8").read()
    with open(png, "rb") as fh:
        uri = "data:image/png;base64," + base64.b64encode(fh.read()).decode("ascii")
    assert uri in text
    assert text.count("<svg") == 3 and text.count("</svg>") == 3
    assert "<script>alert" not in text  # names, titles, summary values are escaped
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in text
    assert "<title>Run &lt;1&gt; &amp; co</title>" in text
    assert "&lt;b&gt;bold?&lt;/b&gt;" in text and "end &lt;final&gt;" in text
    assert "fault &lt;slip&gt;" in text and "<p id='raw'>ok</p>" in text
    # nested summary values are readable: sub-table for the site, grid for the list of dicts
    assert "<th>reached</th>" in text and "12.25" in text and "<th>kind</th>" in text
    assert "1, 2, 3" in text
    assert not re.search(r"(src|href)=\"(https?:)?//", text)  # no external resources
    parser = _Collect()
    parser.feed(text)
    assert parser.errors == [] and parser.stack == []
    assert parser.tags.count("input") == 3
    assert tmp_leftovers(tmp_path) == []


def test_report_html_without_png_or_snapshots(tmp_path):
    root = small_tree()
    out = write_report_html(tmp_path / "r.html", title="t", summary={}, snapshots=[],
                            root=root, trajectory_png=None)
    text = open(out, encoding="utf-8").read()
    assert "data:image/png" not in text
    assert text.count("<svg") == 1  # the bare structure
    with pytest.raises(FileNotFoundError):
        write_report_html(tmp_path / "s.html", title="t", summary={}, snapshots=[], root=root,
                          trajectory_png=tmp_path / "missing.png")
    assert not (tmp_path / "s.html").exists() and tmp_leftovers(tmp_path) == []


def test_active_only_text_folds_subtrees_that_are_not_running():
    done = py_trees.composites.Sequence("done", memory=True, children=[py_trees.behaviours.Success("hidden_leaf")])
    busy = py_trees.composites.Sequence("busy", memory=True, children=[py_trees.behaviours.Running("working")])
    root = py_trees.composites.Sequence("root", memory=True, children=[done, busy])
    root.tick_once()
    statuses = snapshot_statuses(root)
    text = tree_to_text(root, statuses, active_only=True)
    assert "done" in text and "working" in text
    assert "hidden_leaf" not in text
    assert "hidden_leaf" in tree_to_text(root, statuses)
