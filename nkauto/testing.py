"""nkauto's pytest plugin: fixtures to load missions, inject faults, run and assert outcomes.

Installed with nkauto (entry point ``pytest11``), so any project's tests can use it::

    def test_stuck_in_loose_soil(nk_mission, nk_fault, nk_run):
        mission = nk_mission("missions/demo.yaml")
        outcome = nk_run(mission, faults=[nk_fault("loose_soil", center_m=[1.6, 0.4], radius_m=0.4)])
        assert not outcome.reached("A")
        outcome.assert_no_safety_violation()

See docs/testing.md.
"""
from __future__ import annotations

import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from nkauto.host.host import PluginHost, create_host
from nkauto.mission.model import FaultDef
from nkauto.run.dry_run import DryRun, RunResult
from nkauto.run.prepare import prepare
from nkauto.spec import Num


class Outcome:
    """A finished dry run with assertions that explain themselves when they fail."""

    def __init__(self, result: RunResult):
        self.result = result
        self.summary = result.summary
        self.ctx = result.ctx

    def __getattr__(self, name: str) -> Any:
        return getattr(self.result, name)

    @property
    def final_xy(self) -> tuple[float, float]:
        x, y = self.result.driven[-1]
        return float(x), float(y)

    def reached(self, site: str) -> bool:
        return site in self.ctx.sites_reached

    def strategies(self) -> list[str]:
        return [s["strategy"] for s in self.ctx.strategies_invoked]

    def isc_kinds(self) -> list[str]:
        return [e.kind for e in self.ctx.isc_events]

    def events(self, kind: str) -> list[tuple[float, str, str]]:
        return [e for e in self.result.events if e[1] == kind]

    def assert_reached(self, site: str, within_s: float | None = None, max_error_m: float | None = None) -> None:
        sites = self.ctx.mission.sites
        assert site in sites, f"the mission has no site {site!r} (its sites: {', '.join(sites) or 'none'})"
        assert self.reached(site), (f"site {site} not reached; outcome {self.summary['outcome']}, "
                                    f"ISC events {self.isc_kinds()}")
        if within_s is not None:
            t = next(t for t, k, d in self.result.events if k == "site_reached" and d.startswith(site + " "))
            assert t <= within_s, f"site {site} reached at {t:.0f} s, later than {within_s:.0f} s"
        if max_error_m is not None:
            err = self.ctx.sites_reached[site]
            assert err <= max_error_m, f"site {site} reached with {err:.3f} m error > {max_error_m} m"

    def assert_strategy_ran(self, name: str) -> None:
        assert name in self.strategies(), f"strategy {name} never ran; ran: {self.strategies()}"

    def assert_no_safety_violation(self) -> None:
        assert not self.summary["safety_violations"], f"safety violations: {self.summary['safety_violations']}"

    def distance_to(self, xy: Iterable[float]) -> float:
        x, y = self.final_xy
        px, py = xy
        return math.hypot(x - px, y - py)


def make_fault(kind: str, start_s: float | str = 0.0, duration_s: float | str | None = None, *,
               start_frac: float | None = None, **params: Any) -> FaultDef:
    """A fault as a test writes it: ``start_s``, ``duration_s`` and keyword parameters as the
    YAML would write them (a number in the name's unit, or a quantity: ``"2 min"``);
    ``start_frac`` places it by share of the fault-free run instead of ``start_s``."""
    seconds = Num("s", min=0)
    start = math.nan if start_frac is not None else seconds.check(start_s, path=f"fault '{kind}': start_s")
    duration = None if duration_s is None else seconds.check(duration_s, path=f"fault '{kind}': duration_s")
    return FaultDef(kind=kind, start_s=start, duration_s=duration, params=dict(params), start_frac=start_frac)


def on_test_double(mission: Any, sigma_m: float = 0.004, sigma_deg: float = 0.3) -> Any:
    """``mission`` localised by the ``truth_noise`` TEST DOUBLE (ground truth plus Gaussian
    noise, no images) instead of its own localiser: for a unit test of a tree or a plugin that
    needs a run in seconds and a known fix noise. Its runs say so (``summary["test_doubles"]``)."""
    old = mission.plugins.get("localiser")
    if old is not None:
        mission.plugin_options.pop(old, None)
    mission.plugins["localiser"] = "truth_noise"
    mission.plugin_options["truth_noise"] = {"sigma_m": sigma_m, "sigma_deg": sigma_deg}
    return mission


def run_mission(mission: Any, *, faults: Iterable[FaultDef] = (), seed: int | None = None,
                host: PluginHost | None = None, time_limit_s: float | None = None,
                telemetry: Any = None) -> Outcome:
    """Check and run ``mission`` with extra ``faults``; the outcome of the run."""
    if time_limit_s is not None:
        mission.control.time_limit_s = time_limit_s
    prepared = prepare(mission, host or create_host(), list(faults))
    return Outcome(DryRun(prepared, seed=seed, telemetry=telemetry).run())


@pytest.fixture(scope="session")
def nk_host() -> PluginHost:
    """The installed plugins, loaded once per test session."""
    return create_host()


@pytest.fixture
def nk_mission(request):
    """``nk_mission(path)``: a freshly loaded mission (tests may change it before running); a
    relative ``path`` is looked up beside the test file, then in pytest's rootdir, then in the
    current directory."""
    from nkauto.mission import load_mission

    def load(path: str | Path) -> Any:
        p = Path(path)
        if not p.is_absolute():
            bases = (Path(str(request.path)).parent, Path(str(request.config.rootpath)), Path.cwd())
            p = next((b / p for b in bases if (b / p).is_file()), p)
        return load_mission(p)

    return load


@pytest.fixture
def nk_mission_text(tmp_path):
    """``nk_mission_text(yaml_text, files={relpath: text or ndarray})``: a mission written into a
    temporary directory (with any files it includes or reads) and loaded."""
    from nkauto.mission import load_mission

    def write(text: str, files: dict[str, Any] | None = None, name: str = "mission.yaml") -> Any:
        for rel, content in (files or {}).items():
            target = tmp_path / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            if isinstance(content, np.ndarray):
                np.save(target, content)
            else:
                target.write_text(content)
        path = tmp_path / name
        path.write_text(text)
        return load_mission(path)

    return write


@pytest.fixture
def nk_fault():
    """``nk_fault(kind, start_s=0, duration_s=None, start_frac=None, **params)``: a fault to inject."""
    return make_fault


@pytest.fixture
def nk_run(nk_host, request, tmp_path_factory):
    """``nk_run(mission, faults=(), seed=None, time_limit_s=None)`` -> :class:`Outcome`. When the
    test fails, the report of every run it made is written (``--nk-keep-reports DIR``, default
    under pytest's temporary folder) and its path shown with the failure."""
    outcomes: list[Outcome] = request.node.stash.setdefault(_RUNS, [])
    request.node.stash[_BASE] = tmp_path_factory.getbasetemp()

    def run(mission: Any, **kwargs: Any) -> Outcome:
        outcome = run_mission(mission, host=nk_host, **kwargs)
        outcomes.append(outcome)
        return outcome

    return run


def catalogue_faults(path: str | Path = "nkauto:catalogue") -> list[Any]:
    """One ``pytest.param`` per fault of a fault file (default: the shipped catalogue), with the
    fault's kind as its id: ``@pytest.mark.parametrize("fault", catalogue_faults())``."""
    from nkauto import library
    from nkauto.mission import load_faults

    where = library.packaged_path(str(path)) if library.is_packaged(str(path)) else Path(path)
    if where is None:
        raise ValueError(f"nkauto ships no fault file {path!r} (it ships {', '.join(library.names('faults'))})")
    faults = load_faults(where)
    return [pytest.param(f, id=f"{f.kind}-{k}" if [g.kind for g in faults].count(f.kind) > 1 else f.kind)
            for k, f in enumerate(faults)]


_RUNS = pytest.StashKey[list]()
_BASE = pytest.StashKey[Path]()


def pytest_addoption(parser: Any) -> None:
    group = parser.getgroup("nkauto")
    group.addoption("--nk-keep-reports", metavar="DIR", default=None,
                    help="write the report of every nk_run of a failing test into DIR/TEST/run-N "
                         "(default: under pytest's temporary folder)")


def pytest_configure(config: Any) -> None:
    config.addinivalue_line("markers", "nk_run: the test runs whole simulated missions through the nk_run "
                                       "fixture (set on such tests by nkauto; deselect with -m 'not nk_run')")


def pytest_collection_modifyitems(items: list[Any]) -> None:
    for item in items:
        if "nk_run" in getattr(item, "fixturenames", ()):
            item.add_marker("nk_run")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: Any, call: Any) -> Any:
    result = yield
    report = result.get_result()
    runs = item.stash.get(_RUNS, [])
    if report.when != "call" or not report.failed or not runs:
        return
    written = [str(_keep_report(item, k, outcome)) for k, outcome in enumerate(runs)]
    report.sections.append(("nkauto reports", "\n".join(f"{path}/report.html" for path in written)))


def _keep_report(item: Any, k: int, outcome: Outcome) -> Path:
    """Write one run's report (summary, tree, plot, report.html) for a failing test."""
    from nkauto.run.outputs import ReportDir, write_run_report, write_tree_files

    base = item.config.getoption("nk_keep_reports")
    root = Path(base) if base else item.stash[_BASE] / "nk-reports"
    target = root / "".join(c if c.isalnum() or c in "-_." else "_" for c in item.nodeid) / f"run-{k + 1}"
    out = ReportDir(target)
    try:
        write_run_report(outcome.result, outcome.ctx.mission, out)
        write_tree_files(outcome.result.root, out)
    except BaseException:
        out.abort()
        raise
    return out.commit((".html",))
