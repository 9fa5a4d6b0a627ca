"""The fuzz harness (``nkauto bench fuzz``, :mod:`nkauto.bench.fuzz`) in the test suite: mutated
shipped missions and side files through the real commands end in exit 0 or in exit 2 with one
located line, never a traceback or a hang; and a regression test for each traceback it found.

Hypothesis draws the inputs, derandomized (the same examples every run) with a small budget; the
deeper run is ``nkauto bench fuzz --seed S --mutations N`` (docs/testing.md).
"""
from __future__ import annotations

import re
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nkauto.bench import fuzz
from nkauto.cli import main

ROOT = Path(__file__).resolve().parent.parent
#: a hang is an input over this (a guard, not a speed test: inputs take well under a second)
TIME_LIMIT_S = 60.0
SETTINGS = dict(derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """The unmutated inputs (shipped missions, library, a simulated SEQ_DIR, a campaign store, a
    panorama and its calibration) and a worker pool."""
    root = tmp_path_factory.mktemp("fuzz")
    (root / "base").mkdir()
    fuzz.build_base(root / "base", ROOT / "missions", main)
    pool = fuzz.Pool(main, 1, TIME_LIMIT_S, 4096 * 2 ** 20)
    yield root, pool
    pool.close()


def run_case(base, case: fuzz.Case) -> tuple[str, dict]:
    root, pool = base
    folder = fuzz.case_dir(root, root / "base", case)
    got: list = []
    pool.run([(case, folder)], lambda c, f, r: got.append((fuzz.classify(c, f, r), r)))
    shutil.rmtree(folder, ignore_errors=True)
    return got[0]


def assert_clean(case: fuzz.Case, outcome: str, result: dict) -> None:
    detail = f"{case.kind} #{case.index} {case.mutation[:120]}: {outcome}\n{result.get('traceback') or ''}" \
             f"{result.get('stderr', '')[:400]}"
    assert outcome in ("exit 0", "exit 1", "exit 2"), detail
    if outcome == "exit 1":
        assert 1 in case.ok_codes, detail
    if outcome == "exit 2":
        lines = result["stderr"].strip().splitlines()
        # one line, or one per independent problem of a checked file (the checks list them all)
        assert len(lines) == 1 or (lines and case.kind != "args"), detail
        if case.kind in ("mission", "library", "records", "dem"):   # names a file, at line:col for YAML
            for line in lines:
                assert re.match(r"^\S+\.(yaml|npy)(:\d+:\d+)?: \S", line) or "nkauto:" in line, detail
        if case.kind == "store":
            assert lines[0].startswith("store/camp/campaign.sqlite ") and len(lines) == 1, detail
        if case.kind in ("panorama", "calibration"):   # the file, at line:col when it is YAML
            for line in lines:
                assert re.match(r"^(\S+\.yaml(:\d+:\d+)?|\S+\.(png|npy)|headpano): \S", line), detail


@settings(max_examples=30, **SETTINGS)
@given(index=st.integers(0, 10 ** 9))
def test_mutated_missions_exit_0_or_2_with_a_located_line(base, index):
    case = fuzz.Inputs(base[0] / "base", 0, 1, 1).make("mission", index)
    assert_clean(case, *run_case(base, case))


@settings(max_examples=24, **SETTINGS)
@given(kind=st.sampled_from([k for k in fuzz.KINDS if k != "mission"]), index=st.integers(0, 10 ** 9))
def test_mutated_side_files_and_arguments_exit_0_1_or_2_never_a_traceback(base, kind, index):
    case = fuzz.Inputs(base[0] / "base", 0, 1, 1).make(kind, index)
    assert_clean(case, *run_case(base, case))


@settings(max_examples=9, **SETTINGS)
@given(kind=st.sampled_from(["store", "panorama", "calibration"]), index=st.integers(0, 10 ** 9))
def test_mutated_stores_panoramas_and_calibrations_are_exit_0_or_one_located_line(base, kind, index):
    """A campaign store (bytes or SQL damaged) under ``campaign --resume``, a PANORAMA_DIR's file
    under ``calibrate`` or ``terrain``, a calibration file under ``terrain`` or ``capture``."""
    case = fuzz.Inputs(base[0] / "base", 0, 1, 1).make(kind, index)
    assert_clean(case, *run_case(base, case))


DEMO_LINES = (ROOT / "missions" / "demo.yaml").read_text().splitlines()
VALUE_LINES = [k for k, line in enumerate(DEMO_LINES) if re.match(r"^\s*[\w.-]+:\s+[^#\s]", line)]


@settings(max_examples=20, **SETTINGS)
@given(line=st.sampled_from(VALUE_LINES), value=st.sampled_from(fuzz.NASTY_TEXT))
def test_an_odd_value_on_any_line_of_demo_is_located_on_that_file(base, line, value):
    """Hypothesis picks the line and the value (and shrinks a failure to them)."""
    lines = list(DEMO_LINES)
    key = lines[line].split(":", 1)[0]
    lines[line] = f"{key}: {value}"
    case = fuzz.Case(line, "mission", "missions/demo.yaml", f"line {line + 1} -> {value[:40]!r}",
                     ["validate", "missions/demo.yaml"], data="\n".join(lines).encode())
    outcome, result = run_case(base, case)
    assert_clean(case, outcome, result)
    if outcome == "exit 2":
        assert result["stderr"].startswith("missions/demo.yaml:"), result["stderr"][:300]


@pytest.mark.slow
@settings(max_examples=300, **SETTINGS)
@given(kind=st.sampled_from(fuzz.KINDS), index=st.integers(0, 10 ** 9))
def test_many_more_mutations(base, kind, index):
    case = fuzz.Inputs(base[0] / "base", 1, 1, 1).make(kind, index)
    assert_clean(case, *run_case(base, case))


def test_the_mutations_are_a_function_of_the_seed_and_index(base):
    a, b = (fuzz.Inputs(base[0] / "base", 5, 40, 5) for _ in range(2))
    assert [(c.mutation, c.data) for c in map(a.case, range(len(a)))] == \
        [(c.mutation, c.data) for c in map(b.case, range(len(b)))]
    other = fuzz.Inputs(base[0] / "base", 6, 40, 5)
    assert [c.data for c in map(a.case, range(10))] != [c.data for c in map(other.case, range(10))]
    assert len(a) == 40 + 5 * (len(fuzz.KINDS) - 1)


def test_a_traceback_and_a_hang_are_caught_and_told_apart(tmp_path):
    """The harness itself: an exception escaping main is a traceback, an input over the time
    limit a hang (the worker is killed and replaced), and the next input runs normally."""
    import time

    def fake_main(argv):
        if argv[0] == "raise":
            raise ZeroDivisionError("boom")
        if argv[0] == "sleep":
            time.sleep(30)
        return int(argv[0])

    pool = fuzz.Pool(fake_main, 1, 1.0, 0)
    cases = [fuzz.Case(k, "args", "", "", [a]) for k, a in enumerate(["raise", "sleep", "0", "3"])]
    got: dict[int, str] = {}
    pool.run([(c, tmp_path) for c in cases], lambda c, f, r: got.__setitem__(c.index, fuzz.classify(c, f, r)))
    pool.close()
    assert got == {0: "traceback", 1: "hang", 2: "exit 0", 3: "traceback"}


def test_bench_fuzz_counts_each_kind_and_saves_reproducers(tmp_path, capsys):
    rc = main(["bench", "fuzz", "--seed", "3", "--mutations", "4", "--side-mutations", "1", "--out",
               str(tmp_path / "fz"), "-q", "--kinds", "mission,npy,args"])
    out = capsys.readouterr().out
    assert rc == 0, out
    table = {line.split()[0]: line.split()[1:] for line in out.splitlines() if line.split()[:1]
             and line.split()[0] in ("mission", "npy", "args", "all")}
    assert table["mission"][0] == "4" and table["npy"][0] == "1" and table["all"][0] == "6"
    assert table["all"][4:8] == ["0", "0", "0", "0"]   # unlocated, tracebacks, hangs, crashes
    assert (tmp_path / "fz" / "summary.json").is_file()


# ------------------------------------------------------------------ regressions: what the fuzzer found

def run(argv, capsys) -> tuple[int, str]:
    rc = main(argv)
    err = capsys.readouterr().err
    return rc, err


@pytest.fixture
def missions(tmp_path):
    dst = tmp_path / "missions"
    shutil.copytree(ROOT / "missions", dst, ignore=shutil.ignore_patterns("*.py"))
    return dst


@pytest.mark.parametrize("address", ["tcp://", "tcp://host:99999", "garbage://x", "1,2", "x", "tcp://[::1"])
def test_a_bad_scheduler_address_is_one_line_before_anything_is_made(missions, tmp_path, capsys, address):
    """It was a ValueError from inside Dask, after the campaign's store had been created."""
    out = tmp_path / "camp"
    with pytest.raises(SystemExit) as info:
        main(["campaign", str(missions / "demo.yaml"), "--runs", "1", "--scheduler", address, "--out", str(out)])
    err = capsys.readouterr().err
    assert info.value.code == 2 and len(err.strip().splitlines()) == 1
    assert "expected a Dask scheduler address tcp://HOST:PORT" in err
    assert not out.exists()


def test_a_scheduler_where_nothing_listens_is_refused_before_the_store_is_made(missions, tmp_path, capsys):
    """A port where nothing listens was a minute of Dask retries, then a store left in --out."""
    import socket

    with socket.socket() as s:   # a port that was free a moment ago
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "camp"
    rc, err = run(["campaign", str(missions / "demo.yaml"), "--runs", "1", "--scheduler", f"tcp://127.0.0.1:{port}",
                   "--out", str(out), "-q"], capsys)
    assert rc == 2 and err.startswith(f"cannot reach the Dask scheduler at tcp://127.0.0.1:{port}: "), err
    assert not out.exists()


def test_plan_refuses_a_corridor_margin_beyond_its_range(missions, capsys):
    for margin in ("9" * 400, "-1"):
        rc, err = run(["plan", "--dem", str(missions / "terrain" / "demo_ground.yaml"), "--start=2,0.9,0",
                       "--goal=2.9,-0.6", "--no-validate", "--corridor-margin", margin], capsys)
        assert rc == 2 and "--corridor-margin must be from 0 to 10000 coarse cells" in err, err


def test_a_good_scheduler_address_passes_the_check():
    from nkauto.cli.campaign import scheduler_address

    assert scheduler_address("tcp://127.0.0.1:8786") == "tcp://127.0.0.1:8786"
    assert scheduler_address("[::1]:8786") == "[::1]:8786" and scheduler_address("tls://sched.local:1")


def forged_npy(path: Path, header: str) -> None:
    data = np.zeros((4, 4)).tobytes()
    path.write_bytes(fuzz.npy_bytes(header, data))


@pytest.mark.parametrize("header, expect", [
    ("{'descr': '<f8', 'fortran_order': False, 'shape': (200000, 200000), }", "more than the"),
    ("{'descr': '<f8', 'fortran_order': False, 'shape': (10**12,), }", "not a .npy array"),
    ("{" * 500 + "}" * 500, "not a .npy array"),
    ("{'descr': '<f8', 'fortran_order': False, 'shape': (4, 4", "not a .npy array"),   # TokenError
])
def test_a_forged_npy_header_of_a_dem_layer_is_one_line(missions, capsys, header, expect):
    forged_npy(missions / "terrain" / "demo_ground_heights.npy", header)
    rc, err = run(["plan", "--dem", str(missions / "terrain" / "demo_ground.yaml"), "--start=2,0.9,0",
                   "--goal=2.9,-0.6", "--no-validate"], capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and expect in err, err
    assert err.startswith(str(missions / "terrain" / "demo_ground_heights.npy"))


def test_a_header_length_numpy_refuses_is_one_line(missions, capsys):
    path = missions / "terrain" / "demo_ground_heights.npy"
    data = bytearray(path.read_bytes())
    data[8:10] = b"\xff\xff"   # numpy: "may not be safe to load securely", on three lines
    path.write_bytes(bytes(data))
    rc, err = run(["plan", "--dem", str(missions / "terrain" / "demo_ground.yaml"), "--start=2,0.9,0",
                   "--goal=2.9,-0.6", "--no-validate"], capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "not a .npy array" in err


@pytest.mark.parametrize("shape", ["(200000, 200000)", "(10**12,)", "(2000, 2000, 2000)"])
def test_a_heightmap_header_claiming_a_huge_array_of_any_shape_is_refused_unread(missions, capsys, shape):
    """A 1-D or 3-D header was read (np.load allocated what it claimed): only 2-D ones were bounded."""
    shape_text = str(eval(shape))   # noqa: S307 - the test's own literal
    forged_npy(missions / "terrain" / "demo.npy",
               f"{{'descr': '<f8', 'fortran_order': False, 'shape': {shape_text}, }}")
    rc, err = run(["validate", str(missions / "demo.yaml")], capsys)
    assert rc == 2 and re.match(rf"^{re.escape(str(missions / 'demo.yaml'))}:\d+:\d+: heightmap 'terrain/demo.npy' "
                                r"has \d+ cells; at most", err), err


@pytest.mark.parametrize("head, expect", [
    ("[0.0, 1e308, 1.4]", "imaging_head: expected numbers from -100000 to 100000; got 1e+308"),
    ("[0.0, 18446744073709551616, 1.4]", "imaging_head: expected numbers from -100000 to 100000"),
])
def test_a_dem_imaging_head_at_an_absurd_place_is_refused(missions, capsys, head, expect):
    """1e308 was an OverflowError in the viewshed, 2**64 a 'Maximum allowed size exceeded'."""
    dem = missions / "terrain" / "demo_ground.yaml"
    dem.write_text(re.sub(r"imaging_head:\n- .*\n- .*\n- .*\n", f"imaging_head: {head}\n", dem.read_text()))
    rc, err = run(["plan", "--dem", str(dem), "--start=2,0.9,0", "--goal=2.9,-0.6", "--no-validate"], capsys)
    assert rc == 2 and expect in err and len(err.strip().splitlines()) == 1, err


def test_the_viewshed_of_a_head_far_off_the_grid_costs_no_more_than_the_grid():
    """A head 100 km off the grid made rays sampled from the head outward: 61 GiB for the
    ground DEM of demo. The rays now start at the grid; a far, low head sees everything, and a
    head on the grid is unchanged by that (its rays start at the head)."""
    from nkauto.terrain.visibility import hidden_from_head

    h = np.zeros((60, 80))
    h[30:33, 40:43] = 0.5   # a block
    far = hidden_from_head(h, 0.05, (0.0, 0.0), (0.0, 1e5, 1.5), target_height_m=0.01)
    assert far.shape == h.shape and not far[:20].any()   # seen from 100 km north, nothing shades the south
    near = hidden_from_head(h, 0.05, (0.0, 0.0), (1.0, 1.5, 1.0), target_height_m=0.01)
    beside = hidden_from_head(h, 0.05, (0.0, 0.0), (1.0, -0.5, 1.0), target_height_m=0.01)
    assert near[30:33, 45:].any() and near.shape == h.shape   # the block's shadow, east of it
    assert beside[34:, 40:43].any()   # from 0.5 m south of the grid: the shadow lies north


def test_plan_refuses_a_start_or_goal_too_far_out_for_a_cell_index(missions, capsys):
    for arg in ("--start=1e308,1e308,0", "--goal=1e308,0"):
        argv = ["plan", "--dem", str(missions / "terrain" / "demo_ground.yaml"), "--start=2,0.9,0",
                "--goal=2.9,-0.6", arg, "--no-validate"]
        rc, err = run(argv, capsys)
        assert rc == 2 and "must be within 1e+06 m of the origin" in err, err


@pytest.mark.parametrize("dtype", ["<c16", "<f2", ">f8", "|b1"])
def test_an_odd_heights_dtype_is_one_line_without_a_warning(missions, capsys, dtype):
    """A complex DEM was cast to real with a ComplexWarning on stderr (two lines), and an
    unconvertible value in a world heightmap warned before it was reported."""
    a = np.load(ROOT / "missions" / "terrain" / "demo_ground_heights.npy").astype(dtype)
    np.save(missions / "terrain" / "demo_ground_heights.npy", a)
    np.save(missions / "terrain" / "demo.npy", np.load(ROOT / "missions" / "terrain" / "demo.npy").astype(dtype))
    for argv in (["plan", "--dem", str(missions / "terrain" / "demo_ground.yaml"), "--start=2,0.9,0",
                  "--goal=2.9,-0.6", "--no-validate"], ["validate", str(missions / "demo.yaml")]):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            rc = main(argv)
        err = capsys.readouterr().err
        assert rc in (0, 1, 2) and len(err.strip().splitlines()) <= 1, err
        if dtype == "<c16":
            assert rc == 2 and ("complex128" in err), err


def test_a_dem_naming_a_missing_layer_is_located_at_its_entry(missions, capsys):
    dem = missions / "terrain" / "demo_ground.yaml"
    dem.write_text(dem.read_text().replace("heights: demo_ground_heights.npy", "heights: nan"))
    rc, err = run(["plan", "--dem", str(dem), "--start=2,0.9,0", "--goal=2.9,-0.6"], capsys)
    assert rc == 2 and err.startswith(f"{dem}:1:10: heights nan: no such heights file"), err
    dem.write_text(dem.read_text().replace("heights: nan", "heights: ''"))
    rc, err = run(["plan", "--dem", str(dem), "--start=2,0.9,0", "--goal=2.9,-0.6"], capsys)
    assert rc == 2 and err.startswith(f"{dem}:1:10: heights '': not a regular file"), err
    dem.write_text(dem.read_text().replace("heights: ''", "heights: " + "x" * 5000))
    rc, err = run(["plan", "--dem", str(dem), "--start=2,0.9,0", "--goal=2.9,-0.6"], capsys)
    assert rc == 2 and err.startswith(f"{dem}:1:10: heights '{'x' * 80}': cannot be opened (File name too long)"), err


def test_an_overlong_or_multiline_value_is_echoed_short_on_one_line(missions, capsys):
    demo = missions / "demo.yaml"
    demo.write_text(demo.read_text().replace("resolution_m: 0.05", "resolution_m: " + "x" * 5000))
    rc, err = run(["validate", str(demo)], capsys)
    assert rc == 2 and len(err) < 400 and err.startswith(f"{demo}:") and "..." in err, err[:500]
    dem = missions / "terrain" / "demo_ground.yaml"
    dem.write_text("--- |\n  x\n  y\n")
    rc, err = run(["plan", "--dem", str(dem), "--start=2,0.9,0", "--goal=2.9,-0.6"], capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "x\\ny" in err, err


def test_one_line_escapes_control_characters_and_cuts_the_middle():
    from nkauto.errors import one_line

    assert one_line("a\nb\x00c") == "a\\nb\\x00c"
    long = one_line("f.yaml:1:2: " + "x" * 5000 + " the reason", limit=100)
    assert len(long) <= 100 and long.startswith("f.yaml:1:2: ") and long.endswith("the reason")


def test_a_mission_through_a_symlink_reads_its_side_files_beside_the_real_file(missions, tmp_path, capsys):
    """Includes were resolved beside the real file, the heightmap and ground DEM beside the link."""
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "demo.yaml").symlink_to(missions / "demo.yaml")
    rc = main(["validate", str(elsewhere / "demo.yaml")])
    out = capsys.readouterr()
    assert rc == 0, out.err
    assert "all 8 routines qualified" in out.out   # the records beside the real file, too


def test_qualify_saves_its_records_beside_the_real_file(missions, tmp_path, monkeypatch, capsys):
    """Through a symlink the records went beside the link, where validate never looks. (The
    scenarios themselves are replaced by a stub: only where the records land is tested.)"""
    import nkauto.qualify.run as qrun

    doc = {"nkauto_qualification": 1, "terrain": {"source": "stub"}, "routines": {},
           "worst_case": {"slope_deg": 0, "soil": {"name": "stub", "traction": 1.0}, "far_range_m": 0}}
    monkeypatch.setattr(qrun, "qualify_mission", lambda *a, **k: ([], doc))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "demo.yaml").symlink_to(missions / "demo.yaml")
    assert main(["qualify", str(elsewhere / "demo.yaml"), "-q"]) == 0, capsys.readouterr().err
    assert yaml.safe_load((missions / ".qualification" / "demo.yaml").read_text())["terrain"]["source"] == "stub"
    assert not (elsewhere / ".qualification").exists()


@pytest.mark.parametrize("key", ["K", "t"])
def test_absurd_numbers_in_a_rig_file_are_refused(base, tmp_path, capsys, key):
    seq = tmp_path / "seq"
    shutil.copytree(base[0] / "base" / "seq", seq)
    rig = yaml.safe_load((seq / "rig.yaml").read_text())
    rig["left"][key] = (np.array(rig["left"][key]) * 0 + 1e308).tolist()
    (seq / "rig.yaml").write_text(yaml.safe_dump(rig))
    rc, err = run(["localise", str(seq)], capsys)
    assert rc == 2 and f"left.{key}: expected numbers from -1e+06 to 1e+06" in err, err


# the known bugs, fixed earlier or here: each one line, exit 2
NON_UTF8 = b"# \xff\xfe not UTF-8\n"


@pytest.mark.parametrize("case, expect", [
    ("heightmap_resolution_1e-320", "demo.yaml:"),
    ("generate_negative_seed", "world.terrain.generate.seed: must be at least 0; got -2"),
    ("dem_non_utf8", "demo_ground.yaml:1:3: not UTF-8 text"),
    ("dem_resolution_1e-300", "resolution: must be at least 0.001 m; got 1e-300 m"),
    ("dem_origin_1e308", "origin[0]: must be at most 100000 m; got 1e+308 m"),
])
def test_known_bad_inputs_are_one_line_and_exit_2(missions, capsys, case, expect):
    demo, dem = missions / "demo.yaml", missions / "terrain" / "demo_ground.yaml"
    argv = ["validate", str(demo)]
    if case == "heightmap_resolution_1e-320":
        demo.write_text(demo.read_text().replace("resolution_m: 0.05", "resolution_m: 1e-320"))
    elif case == "generate_negative_seed":
        text = demo.read_text().replace(
            "    heightmap: terrain/demo.npy     # 240 x 240 cells of 5 cm\n    resolution_m: 0.05\n"
            "    origin_m: [-6, -6]\n", "    generate: {size_m: [12, 12], resolution_m: 0.05, seed: -2}\n")
        demo.write_text(text)
    else:
        argv = ["plan", "--dem", str(dem), "--start=2,0.9,0", "--goal=2.9,-0.6", "--no-validate"]
        if case == "dem_non_utf8":
            dem.write_bytes(NON_UTF8 + dem.read_bytes())
        elif case == "dem_resolution_1e-300":
            dem.write_text(dem.read_text().replace("resolution: 0.05", "resolution: 1e-300"))
        else:
            dem.write_text(dem.read_text().replace("- -1.0", "- 1e308"))
    rc, err = run(argv, capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and expect in err, err


@pytest.mark.parametrize("damage, expect", [
    (lambda p: p.write_bytes(NON_UTF8 + p.read_bytes()), ".qualification/demo.yaml:1:3: not UTF-8 text"),
    (lambda p: p.write_text("[unclosed\n"), ".qualification/demo.yaml:2:1: "),
    (lambda p: p.write_text("nkauto_qualification: 1\nroutines: {excursion: 5}\n"),
     ".qualification/demo.yaml:2:23: routines.excursion: expected a mapping"),
])
def test_damaged_qualification_records_are_a_one_line_warning_of_validate(missions, capsys, damage, expect):
    """validate still passes (records are advice); the warning names the record file and place."""
    damage(missions / ".qualification" / "demo.yaml")
    rc = main(["validate", str(missions / "demo.yaml")])
    out = capsys.readouterr().out.splitlines()
    assert rc == 0 and out[1].startswith("qualification: unreadable records (") and expect in out[1], out


@pytest.mark.parametrize("name", ["rig.yaml", "markers.yaml", "frames.yaml"])
def test_a_non_utf8_seqdir_file_is_one_line(base, tmp_path, capsys, name):
    seq = tmp_path / "seq"
    shutil.copytree(base[0] / "base" / "seq", seq)
    (seq / name).write_bytes(NON_UTF8 + (seq / name).read_bytes())
    rc, err = run(["localise", str(seq)], capsys)
    assert rc == 2 and err.startswith(f"{seq / name}:1:3: not UTF-8 text"), err


def test_a_damaged_png_is_one_line_on_the_real_stderr_too(base, tmp_path):
    """libpng printed its own 'libpng error: IHDR: CRC error' on file descriptor 2, a second
    line beside nkauto's; in-process capture never saw it, so this runs the command."""
    import os
    import subprocess
    import sys

    seq = tmp_path / "seq"
    shutil.copytree(base[0] / "base" / "seq", seq)
    png = sorted(seq.glob("left_00*.png"))[0]
    data = bytearray(png.read_bytes())
    data[16:24] = (100000).to_bytes(4, "big") * 2   # IHDR claims 100000 x 100000, its CRC now wrong
    png.write_bytes(bytes(data))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT)] + [str(p) for p in (ROOT / "plugins").iterdir()]))
    proc = subprocess.run([sys.executable, "-m", "nkauto", "localise", str(seq)], capture_output=True, text=True,
                          env=env, timeout=120)
    assert proc.returncode == 2 and proc.stderr == f"{png}: unreadable image\n", proc.stderr


# the side files of issue 16: campaign stores, panoramas, calibration files

def _store(base, tmp_path) -> tuple[list[str], Path]:
    """A copy of the base inputs' finished store (its mission and fault file beside it): the
    command that resumes it, and the store's file."""
    shutil.copytree(base[0] / "base" / "store", tmp_path / "store")
    argv = [str(tmp_path / a) if a.startswith("store/") else a for a in fuzz.STORE_ARGV] + ["--resume"]
    return argv, tmp_path / "store" / "camp" / "campaign.sqlite"


def _sql(db: Path, *statements: str) -> None:
    import sqlite3

    con = sqlite3.connect(db)
    for sql in statements:
        con.execute(sql)
    con.commit()
    con.close()


def _loose(db: Path) -> None:
    """The store's tables again without their types and constraints (for values they refuse)."""
    _sql(db, "ALTER TABLE meta RENAME TO m0", "CREATE TABLE meta (key, value)", "INSERT INTO meta SELECT * FROM m0",
         "DROP TABLE m0")


def test_a_finished_store_resumes_to_its_summary(base, tmp_path, capsys):
    argv, db = _store(base, tmp_path)
    assert main(argv) == 0, capsys.readouterr().err
    assert "runs: 2" in capsys.readouterr().out


@pytest.mark.parametrize("damage, expect", [
    # each was a traceback of campaign --resume (JSONDecodeError, TypeError, RecursionError,
    # DatabaseError, OperationalError), or a resume that took a damaged store for a good one
    (lambda db: _sql(db, "UPDATE meta SET value = '{' WHERE key = 'software'"), "(meta 'software' is not JSON)"),
    (lambda db: (_loose(db), _sql(db, "UPDATE meta SET value = NULL WHERE key = 'inputs'")),
     "(its columns' types or constraints differ)"),
    (lambda db: _sql(db, "UPDATE meta SET value = '" + "[" * 5000 + "' WHERE key = 'seed'"),
     "(meta 'seed' is not JSON)"),
    (lambda db: _sql(db, "UPDATE meta SET value = '[1, 2]' WHERE key = 'inputs'"),
     "(meta 'inputs' is not a mapping of names to text)"),
    (lambda db: _sql(db, "UPDATE runs SET result = '\"x\"' WHERE idx = 1"),
     "(run #1: result: expected a mapping (key: value); got the text 'x')"),
    (lambda db: _sql(db, "UPDATE runs SET result = json_set(result, '$.coverage.\"mission fuzz_store\"[0]', "
                         "json('[1]')) WHERE idx = 0"),
     "(run #0: result.coverage.mission fuzz_store[0]: expected text; got a list)"),
    (lambda db: _sql(db, "UPDATE runs SET result = json_set(result, '$.sim_time_s', 1.5) WHERE idx = 0"),
     "its result says 1.5)"),
    (lambda db: _sql(db, "UPDATE runs SET result = CAST(X'7B22696E646578223A20FF7D' AS TEXT) WHERE idx = 0"),
     "(its runs cannot be read: a run is not UTF-8 text)"),
    (lambda db: _sql(db, "UPDATE runs SET seed = 5 WHERE idx = 1"), "(run #1: column seed is 5, its result says "),
    (lambda db: _sql(db, "UPDATE runs SET idx = 5, result = json_set(result, '$.index', 5) WHERE idx = 1"),
     "(run #5 is not one of the campaign's runs #0 to #1)"),
    (lambda db: _sql(db, "UPDATE runs SET result = json_set(result, '$.seed', 7), seed = 7 WHERE idx = 1"),
     "(run #1 was run with seed 7, fault localisation_dropout; the campaign's run #1 has seed "),
    (lambda db: _sql(db, "DELETE FROM runs WHERE idx = 1", "CREATE TRIGGER t AFTER INSERT ON runs "
                         "BEGIN SELECT RAISE(ABORT, 'no'); END"), "(it has trigger t)"),
    (lambda db: db.write_bytes(db.read_bytes()[:4096 * 4] + bytes(4096) + db.read_bytes()[4096 * 5:]),
     "(SQLite finds it damaged: "),
])
def test_a_damaged_store_is_refused_in_one_line_and_left_as_it_was(base, tmp_path, capsys, damage, expect):
    argv, db = _store(base, tmp_path)
    damage(db)
    before = db.read_bytes()
    rc, err = run(argv, capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"{db} is not a campaign store nkauto wrote (") and expect in err, err
    assert db.read_bytes() == before and not (db.parent / "campaign.html").exists()


def test_a_number_beyond_any_float_is_refused_by_the_spec():
    """A 400-digit integer where a number goes was an OverflowError (a store's result: 10**400 s)."""
    from nkauto import spec
    from nkauto.errors import MissionError

    for value in (10 ** 400, -(10 ** 400)):
        with pytest.raises(MissionError, match="must be a finite number"):
            spec.Num().check(value)


def _calibration(base, tmp_path) -> tuple[Path, dict]:
    shutil.copytree(base[0] / "base" / "headpano", tmp_path / "headpano")
    cal = tmp_path / "headpano" / "calibration.yaml"
    return cal, yaml.safe_load(cal.read_text())


@pytest.mark.parametrize("camera, key, change, expect", [
    # the cameras one above the other: a rectified baseline of 0 m, a ZeroDivisionError in terrain
    ("left", "t", lambda t: [t[0], 254.0, t[2]], "rig: the cameras are not side by side"),
    ("right", "t", lambda t: [-t[0], t[1], t[2]], "rig: the cameras are not side by side"),   # swapped: a ValueError
    # a focal length of 1e-320 px: a singular matrix in calibrate, NaN casts in terrain
    ("right", "K", lambda K: [K[0], [0.0, 1e-320, K[1][2]], K[2]], "rig.right.K: the focal lengths"),
])
def test_a_calibration_that_is_no_stereo_head_is_located(base, tmp_path, capsys, camera, key, change, expect):
    cal, doc = _calibration(base, tmp_path)
    doc["rig"][camera][key] = change(doc["rig"][camera][key])
    cal.write_text(yaml.safe_dump(doc))
    rc, err = run(["terrain", str(tmp_path / "headpano"), "-o", str(tmp_path / "dem.yaml"), "--resolution", "0.1",
                   "--calibration", str(cal), "-q"], capsys)
    assert rc == 2 and re.match(rf"^{re.escape(str(cal))}:\d+:\d+: {re.escape(expect)}", err), err
    assert not (tmp_path / "dem.yaml").exists()


def test_a_head_model_under_which_nothing_matches_is_one_line_naming_the_panorama(base, tmp_path, capsys):
    """The right camera's principal point at x = 0: no valid disparity in any view, a ValueError
    from inside the terrain model. With -q (new) nothing else is on stderr."""
    cal, doc = _calibration(base, tmp_path)
    doc["rig"]["right"]["K"][0][2] = 0.0
    cal.write_text(yaml.safe_dump(doc))
    pano = tmp_path / "headpano"
    rc, err = run(["terrain", str(pano), "-o", str(tmp_path / "dem.yaml"), "--resolution", "0.1", "-q"], capsys)
    assert rc == 2 and err == f"{pano}: no terrain could be reconstructed (no valid disparities to build a DEM " \
                              "from: does the head model fit these images?)\n", err
    assert not (tmp_path / "dem.yaml").exists()


@pytest.mark.parametrize("key, value, expect", [
    ("right", "/dev/zero", "views[1].right '/dev/zero': not a regular file (an image beside panorama.yaml)"),
    ("left", "nothere.png", "views[1].left nothere.png: no such image file (relative to panorama.yaml)"),
])
def test_a_panorama_naming_no_image_is_located_at_its_entry(base, tmp_path, capsys, key, value, expect):
    """``/dev/zero`` as an image was 'the image file must be a regular file' naming /dev/zero only."""
    pano = tmp_path / "headpano"
    shutil.copytree(base[0] / "base" / "headpano", pano)
    doc = yaml.safe_load((pano / "panorama.yaml").read_text())
    doc["views"][1][key] = value
    (pano / "panorama.yaml").write_text(yaml.safe_dump(doc))
    rc, err = run(["calibrate", str(pano), "-o", str(tmp_path / "cal.yaml"), "-q"], capsys)
    assert rc == 2 and re.match(rf"^{re.escape(str(pano / 'panorama.yaml'))}:\d+:\d+: {re.escape(expect)}$",
                                err.strip()), err


def test_a_disparity_band_beyond_the_image_is_clipped_to_it(monkeypatch):
    """A calibration with the left principal point at y = 0 made the rectified focal length
    21 000 px and the disparity band 2 900-6 900 px for 128 px images: a minute of matching
    (a hang of the fuzzer) to find nothing. The band is clipped to the image's width."""
    import nkauto_terrain.stereo_match as sm

    sizes: list[int] = []
    volume = sm.ncc_volume
    monkeypatch.setattr(sm, "ncc_volume", lambda *a, **k: (sizes.append(a[3]), volume(*a, **k))[1])
    rng = np.random.default_rng(0)
    img = rng.uniform(0, 4095, (64, 96)).astype(np.float32)
    out = sm.match(img, img, 2900, 6900)
    assert sizes and max(sizes) <= 96 and not np.isfinite(out.left).any()


def test_too_few_stereo_correspondences_name_the_panorama(base, tmp_path, capsys):
    """The right camera's K[2][2] at 1e-300: no correspondence, and calibrate's message named no file."""
    pano = tmp_path / "headpano"
    shutil.copytree(base[0] / "base" / "headpano", pano)
    rig = yaml.safe_load((pano / "rig.yaml").read_text())
    rig["right"]["K"][2][2] = 1e-300
    (pano / "rig.yaml").write_text(yaml.safe_dump(rig))
    rc, err = run(["calibrate", str(pano), "-o", str(tmp_path / "cal.yaml"), "-q"], capsys)
    assert rc == 2 and err == f"{pano}: relative calibration: only 0 stereo correspondences in the panorama, " \
                              "need >= 8 (too little texture or overlap?)\n", err
    assert not (tmp_path / "cal.yaml").exists()
