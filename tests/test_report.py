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
from pathlib import Path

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

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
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


def svg_rows(svg_text):
    """[(x, y, w, h, fill, group)] for every node box, in document order (a shared block's
    first row and the references to it may carry the same path)."""
    out = []
    for g in ET.fromstring(svg_text).iter(f"{SVG_NS}g"):
        if "node" in (g.get("class") or "").split():
            rect = g.find(f"{SVG_NS}rect")
            out.append((float(rect.get("x")), float(rect.get("y")), float(rect.get("width")),
                        float(rect.get("height")), rect.get("fill"), g))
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
    # indented layout: the root at the top left, each child one indent right of its parent
    # and below it, siblings top to bottom in child order
    assert boxes["mission"][0] <= 20 and boxes["mission"][1] <= 20
    for parent in node_list(root):
        kids = [boxes[paths[id(k)]] for k in getattr(parent, "children", [])]
        if not kids:
            continue
        px, py = boxes[paths[id(parent)]][:2]
        assert all(k[0] > px and k[1] > py for k in kids)
        assert len({k[0] for k in kids}) == 1
        assert [k[1] for k in kids] == sorted(k[1] for k in kids)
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
    assert len(boxes) == len(nodes)  # nothing here is a routine or a pool: nothing is shared
    spans = sorted((y, y + h) for x, y, w, h, *_ in boxes.values())
    for x, y, w, h, *_ in boxes.values():
        assert 0 <= x and x + w <= vb[2] and y + h <= vb[3]
    for (_t1, b1), (t2, _b2) in zip(spans, spans[1:]):  # one box a row: none overlap
        assert b1 < t2
    assert vb[2] < 1000  # an indented list grows down, not sideways


def _call(name, level, *children):
    node = py_trees.composites.Sequence(name, memory=True, children=list(children))
    node.nk_kind, node.nk_level = "routine", level
    return node


def _leaf(name, level="action"):
    leaf = py_trees.behaviours.Success(name)
    leaf.nk_kind, leaf.nk_level = "leaf", level
    return leaf


def _pool(reordered=False):
    strategies = [
        py_trees.composites.Sequence("wiggle_free", memory=True, children=[_leaf("stop_rover"), _leaf("wiggle")]),
        py_trees.composites.Sequence("ask_operator", memory=True, children=[_leaf("ask")])]
    pool = py_trees.composites.Selector("ISC strategy pool", memory=False,
                                        children=strategies[::-1] if reordered else strategies)
    pool.nk_kind = "isc_pool"
    return pool


def shared_tree():
    """mission -> 3 calls of visit_site(site=X), each a take_fix routine, a with_recovery
    (drive + its own ISC pool: B's strategies reordered, as a running pool reorders them by cost)
    and measure(site=X)."""
    def visit(site):
        recovery = py_trees.composites.Sequence("with recovery x3", memory=True,
                                                children=[_leaf(f"drive_to(site={site})"), _pool(site == "B")])
        recovery.nk_kind = "decorator"
        return _call(f"visit_site(site={site})", "activity",
                     _call("take_fix", "action", _leaf("localise")), recovery, _leaf(f"measure(site={site})"))
    root = py_trees.composites.Sequence("mission m", memory=True, children=[visit(s) for s in "ABC"])
    root.nk_kind = "mission"
    return root


def test_shared_subtrees_are_drawn_once_and_referenced():
    root = shared_tree()
    boxes = svg_rows(tree_to_svg(root))
    drawn = [b[5] for b in boxes if "ref" not in b[5].get("class").split()]
    refs = [b[5] for b in boxes if "ref" in b[5].get("class").split()]
    titles = [" ".join(t.text for t in g.iter(f"{SVG_NS}text")) for g in drawn]
    ref_titles = [" ".join(t.text for t in g.iter(f"{SVG_NS}text")) for g in refs]
    # the pool once (its strategies once), every visit_site call by reference, ×3 its calls
    assert sum("ISC strategy pool" in t for t in titles) == 1
    assert sum("stop_rover" in t for t in titles) == 1
    assert sum(t.startswith("→ visit_site(") for t in titles) == 1
    assert sorted(t for t in ref_titles if "visit_site" in t) == [
        f"→ visit_site(site={s}) ↗ activity, routine · ×3" for s in "ABC"]
    # a routine drawn in one place only (take_fix: once per visit_site) is not a reference
    assert sum("take_fix" in t for t in titles) == 1 and not any("take_fix" in t for t in ref_titles)
    # inside the drawn visit_site, the pool is a reference too
    assert sum("ISC strategy pool ↗" in t for t in ref_titles) == 1
    # far fewer boxes than nodes, and no two overlap
    assert len(boxes) < len(node_list(root)) / 2
    spans = sorted((b[1], b[1] + b[3]) for b in boxes)
    assert all(b1 < t2 for (_, b1), (t2, _) in zip(spans, spans[1:]))
    # share=False draws every node where it is
    assert len(svg_rows(tree_to_svg(root, share=False))) == len(node_list(root))


def test_shared_block_shows_the_running_call():
    root = shared_tree()
    paths = node_paths(root)
    statuses = {p: "SUCCESS" for p in paths.values()}
    for p in paths.values():
        if "visit_site(site=C)" in p:
            statuses[p] = "INVALID"
        if "visit_site(site=B)" in p:
            statuses[p] = "RUNNING"
    rows = svg_rows(tree_to_svg(root, statuses))
    block_rows = [b for b in rows if "ref" not in b[5].get("class").split() and "visit_site" in b[5].get("data-path")]
    assert len(block_rows) > 5 and all("visit_site(site=B)" in b[5].get("data-path") for b in block_rows)
    texts = " ".join(t.text for t in ET.fromstring(tree_to_svg(root, statuses)).iter(f"{SVG_NS}text"))
    assert "measure(site=B)" in texts and "measure(site=A)" not in texts  # its own names
    for b in block_rows:
        assert b[4] == STATUS_COLOURS["RUNNING"][0]
    # the pool block shows B's pool, each strategy mapped by what it is, not where it stands
    wiggle = [b for b in rows if b[5].get("data-path").endswith("ISC strategy pool/wiggle_free")
              and "ref" not in b[5].get("class").split()]
    assert len(wiggle) == 1 and "visit_site(site=B)" in wiggle[0][5].get("data-path")
    assert wiggle[0][1] < min(b[1] for b in rows if b[5].get("data-path").endswith("pool/ask_operator"))
    # the references keep their own call's status
    ref_c = [b for b in rows if b[5].get("data-path") == paths[id(root.children[2])]]
    assert [b[4] for b in ref_c] == [STATUS_COLOURS["INVALID"][0]]


def test_depth_folds_and_says_how_much():
    root = shared_tree()
    boxes = svg_boxes(tree_to_svg(root, depth=1, share=False))
    assert set(boxes) == {"mission m"} | {f"mission m/visit_site(site={s})" for s in "ABC"}
    tags = [t.text for t in boxes["mission m/visit_site(site=A)"][5].iter(f"{SVG_NS}text")]
    assert "+11 below" in tags[-1]
    text = tree_to_text(root, depth=1)
    assert text.count("\n") == 4 and "+11 below" in text
    shared = tree_to_text(root, share=True)
    assert "visit_site(site=B) ↗ [1]" in shared and shared.count("ISC strategy pool") == 3  # ref, heading, its row
    assert "[2] ISC strategy pool: used by 3 with_recovery, drawn once" in shared


def test_tree_to_png_matches_the_svg(tmp_path):
    from nkauto.report import tree_to_png

    root = shared_tree()
    doc = ET.fromstring(tree_to_svg(root))
    out = tree_to_png(tmp_path / "tree.png", root)
    w, h = png_size(out)
    assert (w, h) == (round(float(doc.get("width"))), round(float(doc.get("height"))))
    import matplotlib.image as mpimg

    img = mpimg.imread(out)[..., :3]
    dark = (img.sum(axis=-1) < 0.6).mean()  # text and outlines, not a blank canvas
    assert 0.005 < dark < 0.3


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
    assert text.count("<svg") == 1 and text.count("</svg>") == 1  # one tree, whatever the snapshots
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


def test_plot_trajectory_zooms_to_the_drive_and_marks_faults_and_strategies(tmp_path):
    import matplotlib.image as mpimg

    inputs = _plot_inputs(300)  # a 15 m terrain around a drive of about 6 x 5 m
    inputs.update(rocks=[], soils=[], sites={}, events=[], planned=[], tether=None)
    driven = inputs["driven"]
    zoomed = mpimg.imread(plot_trajectory(tmp_path / "z.png", **inputs))
    whole = mpimg.imread(plot_trajectory(tmp_path / "w.png", **inputs, view="terrain"))

    def n_colour(img, hex_colour):
        rgb = np.array([int(hex_colour[i:i + 2], 16) for i in (1, 3, 5)]) / 255
        return int((np.abs(img[..., :3] - rgb).sum(axis=-1) < 0.1).sum())

    assert n_colour(zoomed, "#d84315") > 1.3 * n_colour(whole, "#d84315")  # the path drawn larger
    marked = mpimg.imread(plot_trajectory(
        tmp_path / "f.png", **inputs,
        faults=[("slip 10–60 s", driven[100:600], None), ("loose_soil from 80 s", driven[800:900], (3.0, 1.0, 0.4))],
        strategies=[(float(driven[650, 0]), float(driven[650, 1]), "wiggle_free 65 s (stuck)")]))
    assert n_colour(marked, "#c2185b") > 300 and n_colour(zoomed, "#c2185b") < 20
    assert n_colour(marked, "#00695c") > 40 and n_colour(zoomed, "#00695c") < 20
    with pytest.raises(ValueError, match="view"):
        plot_trajectory(tmp_path / "x.png", **inputs, view="sideways")


def test_fault_marks_place_faults_where_and_while_they_acted():
    from types import SimpleNamespace

    from nkauto.run.outputs import fault_marks

    driven = np.c_[np.linspace(0, 9.9, 100), np.zeros(100)]  # 1 m/s along x, 10 ticks a second
    summary = {"faults": [
        {"kind": "degraded_track", "fired": True, "start_s": 2.0, "ended_s": 4.0, "params": {}},
        {"kind": "loose_soil", "fired": True, "start_s": 1.0, "ended_s": None,
         "params": {"placed_at_m": [6.0, 0.0], "radius_m": 1.0}},
        {"kind": "dead_led", "fired": False, "start_s": None, "ended_s": None, "params": {}}],
        "strategies_invoked": [{"t_s": 5.0, "strategy": "back_off", "event": "stuck"}]}
    faults, strategies = fault_marks(SimpleNamespace(driven=driven, summary=summary), rate_hz=10.0)
    assert [f[0] for f in faults] == ["degraded_track 2–4 s", "loose_soil from 1 s, driven in 5–7 s"]
    track, soil = faults[0][1], faults[1][1]
    assert track[0, 0] == pytest.approx(2.0) and track[-1, 0] == pytest.approx(4.0)
    assert faults[0][2] is None and faults[1][2] == (6.0, 0.0, 1.0)
    assert soil[:, 0].min() >= 4.95 and soil[:, 0].max() <= 7.05  # only the driving inside the patch
    assert strategies == [(5.0, 0.0, "back_off 5 s (stuck)")]


# -- the ring survey: the figures the tree pictures are judged by ----------------------------
def _ring_tree():
    """ring_survey's tree, built as `nkauto render` builds it (20 sites, 1965 nodes)."""
    from nkauto.run.prepare import load_prepared
    from nkauto.tree.builder import TreeBuilder

    prepared = load_prepared(os.path.join(ROOT, "missions", "ring_survey.yaml"))
    host = prepared.host
    tree = TreeBuilder(prepared.mission, host.registry("leaf type"), host.registry("strategy")).build()
    return prepared.mission, tree


def _site_by_site_snapshots(root, n=12):
    """What a dry run keeps (at most 12 snapshots): sites before the current one done, the
    current one running down to its drive, the rest not ticked."""
    paths = node_paths(root)
    nodes = node_list(root)
    visits = [paths[id(b)] for b in nodes if str(b.name).startswith("visit_site(")]
    out = []
    for k in range(n):
        cur = k * len(visits) // n
        statuses = {}
        for b in nodes:
            p = paths[id(b)]
            done = any(p.startswith(v + "/") or p == v for v in visits[:cur])
            running = (p + "/") in (visits[cur] + "/") or (p.startswith(visits[cur]) and "pool" not in p
                                                          and "measure" not in p)
            statuses[p] = "SUCCESS" if done else "RUNNING" if running else "INVALID"
        out.append((300.0 * k, f"visit {cur + 1}", statuses))
    return out


@pytest.mark.slow
def test_ring_survey_tree_fits_a_screen_and_its_report_stays_under_1_mb(tmp_path):
    mission, root = _ring_tree()
    assert len(node_list(root)) > 1500
    svg = tree_to_svg(root)
    doc = ET.fromstring(svg)
    width, height = float(doc.get("width")), float(doc.get("height"))
    assert width < 1000 and height < 5000  # was 285 304 x 744 px
    rows = svg_rows(svg)
    assert rows[0][5].get("data-path") == "mission ring_survey" and rows[0][0] < 50 and rows[0][1] < 50
    pools = [r for r in rows if "ISC strategy pool" in " ".join(t.text for t in r[5].iter(f"{SVG_NS}text"))]
    assert len([r for r in pools if "ref" not in r[5].get("class").split()]) == 1  # drawn once
    terrain = mission.world.terrain
    th = np.linspace(0, 2 * np.pi, 3000)
    png = plot_trajectory(tmp_path / "trajectory.png", terrain_heights=terrain.heights,
                          terrain_resolution_m=terrain.resolution_m, terrain_origin_m=terrain.origin_m,
                          sites={n: (*s.position_m[:2], True) for n, s in mission.sites.items()},
                          driven=np.c_[8 * np.cos(th), 8 * np.sin(th)])
    snapshots = _site_by_site_snapshots(root)
    out = write_report_html(tmp_path / "report.html", title="ring_survey", summary={"outcome": "SUCCESS"},
                            snapshots=snapshots, root=root, trajectory_png=png)
    size = os.path.getsize(out)
    assert size < 1_000_000, size  # was 22.9 MB (one tree per snapshot)
    text = open(out, encoding="utf-8").read()
    assert text.count("<details open") == 4 and text.count(">? ISC strategy pool</text>") == 1
    # each snapshot but the last (drawn inline) has rules recolouring what differs
    assert all(f"#snap-{i}:checked~.tree-one" in text for i in range(len(snapshots) - 1))


def test_the_report_says_why_first_and_keeps_real_events_above_the_noise(tmp_path):
    """The page opens with the outcome and the failure's reason; faults, ISC events and
    strategies are listed, the hypothesis chatter is counted and folded below them."""
    from nkauto.report import write_report_html
    from nkauto.run.outputs import event_sections

    events = [(1.0, "hypothesis", f"h{k}") for k in range(60)] + [
        (5.0, "fault", "loose_soil started"), (9.0, "isc_event", "no_progress: stuck"),
        (9.0, "strategy", "back_off_and_reroute for no_progress")]
    main, other = event_sections(events)
    assert [r["kind"] for r in main[1]] == ["fault", "isc_event", "strategy"]
    assert "hypothesis: 60" in other[1] and "<details>" in other[1]
    summary = {"outcome": "FAILURE", "sites_reached": ["A"], "sites_planned": ["A", "B"],
               "failure": {"reason": "FAILURE; at 9 s, no_progress: stuck; strategies tried: back_off_and_reroute"}}
    page = Path(write_report_html(tmp_path / "r.html", title="t", summary=summary, snapshots=[],
                                  root=py_trees.behaviours.Success("root"), trajectory_png=None,
                                  extra_sections=[main, other])).read_text()
    verdict = page.index('id="verdict"')
    assert verdict < page.index('id="summary"') and "FAILURE: 1/2 sites" in page
    assert "why: FAILURE; at 9 s, no_progress: stuck" in page
