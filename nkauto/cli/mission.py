"""``nkauto validate``, ``render``, ``dry-run`` and ``schema``: the mission commands."""
from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from nkauto import library
from nkauto.contract.roles import Commands
from nkauto.errors import UserError
from nkauto.mission.loader import file_kind, load_library
from nkauto.run.prepare import load_prepared


def cmd_validate(args: argparse.Namespace) -> int:
    kind = file_kind(args.mission) if Path(args.mission).is_file() else "mission"
    if kind == "library":
        return _validate_library(args)
    if kind == "faults":
        return _validate_faults(args)
    prepared = load_prepared(args.mission, args.faults)
    m = prepared.mission
    print(f"{args.mission}: ok — {len(m.routines)} routines, {len(m.sites)} sites, "
          f"{len(m.plan)} plan step(s), {len(prepared.faults)} fault(s), "
          f"{len(m.strategies)} ISC strateg{'y' if len(m.strategies) == 1 else 'ies'}")
    from nkauto.qualify.run import (
        stale_summary,  # a warning only: validate still exits 0
    )

    print(stale_summary(m, prepared.host))
    for problem in prepared.host.problems():   # a plugin that failed to load, a name two provide
        print(f"warning: {problem}", file=sys.stderr)
    for note in _localiser_warnings(prepared):
        print(note, file=sys.stderr)
    return 0


def _localiser_warnings(prepared: Any) -> list[str]:
    """The notes the mission's localiser makes of itself that are warnings ("warning: ..."), such
    as ``stereo_pose`` without the calibration its disturbed simulated head needs; a localiser
    that cannot be made here says nothing (the dry run will say why)."""
    import numpy as np

    from nkauto.contract.build import Build

    name = prepared.mission.plugins.get("localiser")
    if not name:
        return []
    try:
        part = prepared.host.registry("localiser").make(
            name, Build(name, prepared.options[name], prepared.mission, np.random.default_rng(0)))
        notes = getattr(part, "notes", None)
    except Exception:  # noqa: BLE001 - a plugin's factory: validate reports only what it can
        return []
    return [str(n) for n in notes if str(n).startswith("warning:")] if isinstance(notes, list) else []


def _validate_library(args: argparse.Namespace) -> int:
    """A routine library on its own: its routines and strategies checked against the plugins,
    as a mission that includes it would check them."""
    from nkauto.host.host import create_host
    from nkauto.tree.builder import TreeBuilder

    if args.faults:
        raise UserError(f"{args.mission}: a routine library has no faults to check --faults with")
    lib = load_library(args.mission)
    host = create_host()
    TreeBuilder(lib, host.registry("leaf type"), host.registry("strategy"),
                hypotheses=host.registry("hypothesis")).check()
    print(f"{args.mission}: ok — routine library, {len(lib.routines)} routines, {len(lib.strategies)} ISC "
          f"strateg{'y' if len(lib.strategies) == 1 else 'ies'}, {len(lib.files)} file(s)")
    return 0


def _validate_faults(args: argparse.Namespace) -> int:
    """A fault file on its own (what ``--faults`` takes): every fault's kind and parameters
    checked against the installed fault types."""
    from nkauto.host.host import create_host
    from nkauto.mission import load_faults
    from nkauto.run.prepare import check_fault

    if args.faults:
        raise UserError(f"{args.mission}: a fault file is checked alone; give a mission to check --faults with")
    faults = load_faults(args.mission)
    host = create_host()
    for fdef in faults:
        check_fault(fdef, host)
    kinds = sorted({f.kind for f in faults})
    print(f"{args.mission}: ok — fault file (use it with --faults), {len(faults)} fault(s) of {len(kinds)} "
          f"kind(s): {', '.join(kinds)}")
    return 0


def _build_tree(prepared: Any) -> Any:
    from nkauto.tree.builder import TreeBuilder

    host = prepared.host
    return TreeBuilder(prepared.mission, host.registry("leaf type"), host.registry("strategy")).build()


_RENDER_FORMATS = ("txt", "dot", "svg", "png")


def cmd_render(args: argparse.Namespace) -> int:
    """Draw the tree (from a routine's first call with ``--routine``) to a file or stdout, in
    the format the file's suffix or ``--format`` names; shared subtrees once unless
    ``--no-share``."""
    from nkauto import report

    to_stdout = args.output in (None, "-")
    fmt = args.format or ("txt" if to_stdout else Path(args.output).suffix.lower().lstrip("."))
    if fmt not in _RENDER_FORMATS:
        raise UserError(f"{args.output}: output must end in .txt, .dot, .svg or .png (or give --format)")
    if fmt == "dot" and (args.depth is not None or args.no_share):
        raise UserError("--depth and --no-share are for txt, svg and png; a .dot file is the whole tree, for graphviz")
    if fmt == "png" and to_stdout and sys.stdout.isatty():
        raise UserError("a PNG is not for a terminal: give -o FILE.png, or pipe stdout to a file")
    root = _build_tree(load_prepared(args.mission))
    if args.routine:
        call = report.find_routine(root, args.routine)
        if call is None:
            raise UserError(f"{args.mission}: no routine '{args.routine}' in the tree "
                            f"(routines: {', '.join(report.routine_names(root))})")
        root = call
    share = not args.no_share
    data: bytes
    if fmt == "png":
        with tempfile.TemporaryDirectory() as tmp:
            data = Path(report.tree_to_png(Path(tmp) / "tree.png", root, depth=args.depth, share=share)).read_bytes()
    else:
        if fmt == "txt":
            text = report.tree_to_text(root, unicode=not args.ascii, depth=args.depth, share=share)
        elif fmt == "dot":
            text = report.tree_to_dot(root)
        else:
            text = report.tree_to_svg(root, depth=args.depth, share=share)
        data = (text if text.endswith("\n") else text + "\n").encode("utf-8")
    if to_stdout:
        sys.stdout.flush()
        sys.stdout.buffer.write(data)
        sys.stdout.buffer.flush()
        return 0
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(data)
    print(f"wrote {out} ({len(report.node_list(root))} nodes)")
    return 0


def _depth(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text[:40]!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {value}")
    return value


#: the most ticks one answer to ``--step`` runs on (a larger number is asked again)
MAX_STEP_TICKS = 1_000_000


class _Pacer:
    """``dry-run --pace X``: at most X simulated seconds per wall second; ``--step``: wait for the
    user after each tick (Enter: one tick, a number N: N ticks, ``c``: run on, ``q``: stop, the
    report still written)."""

    def __init__(self, pace: float | None, step: bool, progress: _Progress | None, stdin: Any = None):
        self.pace, self.step, self.progress = pace, step, progress
        self.stdin = sys.stdin if stdin is None else stdin
        self.wall0: float | None = None
        self.sim0 = 0.0
        self.ticks_left = 0

    def __call__(self, run: Any) -> None:
        if self.progress is not None:
            if self.step:
                self.progress.last = 0.0   # draw every tick while stepping
            self.progress(run)
        t = run.ctx.t_s
        if self.wall0 is None:
            self.wall0, self.sim0 = time.perf_counter(), t
        if self.pace:
            ahead = (t - self.sim0) / self.pace - (time.perf_counter() - self.wall0)
            if ahead > 0:
                time.sleep(ahead)
        if self.step:
            self._ask(run)

    def _ask(self, run: Any) -> None:
        if self.ticks_left > 0:
            self.ticks_left -= 1
            return
        tip = run.root.tip()
        print(f"\n t={run.ctx.t_s:.0f} s  tick {run.tick_count}  {run.paths.get(id(tip), '') if tip else ''}\n"
              " [Enter: next tick, N: N ticks, c: run on, q: stop] ", end="", file=sys.stderr, flush=True)
        while True:
            answer = (self.stdin.readline() or "q").strip().lower()
            if answer in ("", "c", "q") or (answer.isdigit() and 0 < int(answer) <= MAX_STEP_TICKS):
                break
            print(f" '{answer[:40]}'? Enter: next tick, N (1 to {MAX_STEP_TICKS}): N ticks, c: run on, "
                  "q: stop ", end="", file=sys.stderr, flush=True)
        if answer == "c":
            self.step = False
        elif answer == "q":   # the report is still written; the dry run exits 130 (interrupted)
            raise KeyboardInterrupt
        elif answer:
            self.ticks_left = int(answer) - 1


class _Progress:
    """A one-line progress display on a terminal; otherwise a line per reached site, per
    localisation note, change of mode, warning, ISC event and strategy, and a heartbeat every
    ``HEARTBEAT_S`` of wall time."""

    HEARTBEAT_S = 60.0

    def __init__(self, live: bool, stream: Any = None):
        self.live = live
        self.stream = sys.stderr if stream is None else stream
        self.tty = self.stream.isatty()
        self.last = 0.0
        self.beat = time.perf_counter()
        self.reached = 0
        self.notes_said = self.handovers_said = 0  # localisation notes and handovers printed
        self.events_seen = 0  # run events looked at (warnings are printed as they happen)

    def __call__(self, run: Any) -> None:
        now = time.perf_counter()
        ctx = run.ctx
        lines = not self.tty and not self.live
        if len(ctx.sites_reached) != self.reached:
            self.reached = len(ctx.sites_reached)
            if lines:
                site = list(ctx.sites_reached)[-1]
                print(f"  t={ctx.t_s:8.0f} s  reached {site} ({self.reached}/{len(run.sites_planned)})",
                      file=self.stream, flush=True)
        news = ctx.localisation_notes[self.notes_said:] + [
            f"localisation mode {h['from']} -> {h['to']}" for h in ctx.handovers[self.handovers_said:]
            if h["from"] is not None]
        self.notes_said, self.handovers_said = len(ctx.localisation_notes), len(ctx.handovers)
        said = {"warning": "warning: ", "isc_event": "ISC event ", "strategy": "strategy "}
        news += [said[kind] + detail for _, kind, detail in run.events[self.events_seen:] if kind in said]
        self.events_seen = len(run.events)
        for text in news if lines else []:
            print(f"  t={ctx.t_s:8.0f} s  {text}", file=self.stream, flush=True)
        if lines and now - self.beat >= self.HEARTBEAT_S:
            self.beat = now
            print(f"  t={ctx.t_s:8.0f} s  sites {self.reached}/{len(run.sites_planned)}  ticks {run.tick_count}"
                  f"  {self._mode(ctx)}", file=self.stream, flush=True)
        if now - self.last < (0.25 if self.live else 0.5):
            return
        self.last = now
        if self.live:
            from nkauto.report import snapshot_statuses, tree_to_text

            tree = tree_to_text(run.root, snapshot_statuses(run.root), active_only=True)
            print(f"\x1b[H\x1b[J{tree}\n t={ctx.t_s:.0f} s  sites {self.reached}/{len(run.sites_planned)}",
                  file=self.stream, flush=True)
        elif self.tty:
            print(f"\r  t={ctx.t_s:8.0f} s  sites {self.reached}/{len(run.sites_planned)}  "
                  f"ticks {run.tick_count}  {self._mode(ctx)}   ", end="", file=self.stream, flush=True)

    @staticmethod
    def _mode(ctx: Any) -> str:
        return f"localisation {ctx.handovers[-1]['to']}" if ctx.handovers else ""

    def close(self) -> None:
        if self.tty and not self.live:
            print(file=self.stream)


def cmd_dry_run(args: argparse.Namespace) -> int:
    if args.report and Path(args.report).exists() and not Path(args.report).is_dir():
        raise UserError(f"--report {args.report}: exists and is no folder (nothing was run)")
    if args.pace is not None and not (math.isfinite(args.pace) and args.pace > 0):
        raise UserError(f"--pace must be a positive number of simulated seconds per second, not {args.pace:g}")
    return run_and_report(load_prepared(args.mission, args.faults), args.seed, args.report,
                          quiet=args.quiet, live=args.live, pace=args.pace, step=args.step)


def run_and_report(prepared: Any, seed: int | None, report: str | None, *, quiet: bool = False,
                   live: bool = False, pace: float | None = None, step: bool = False) -> int:
    """Dry-run ``prepared`` at ``seed``, write its report into ``report`` (when given) and print
    its summary; the exit status (0 for a SUCCESS). ``nkauto campaign --rerun`` uses it too."""
    from nkauto.report import TelemetryWriter
    from nkauto.run.dry_run import DryRun
    from nkauto.run.outputs import ReportDir, write_error_report, write_run_report

    out = ReportDir(report) if report else None
    telemetry = TelemetryWriter(out.path("telemetry.sqlite")) if out else None
    progress = None if quiet else _Progress(live)
    on_tick = _Pacer(pace, step, progress) if (pace or step) else progress
    failed: BaseException | None = None
    try:
        run = DryRun(prepared, seed=seed, telemetry=telemetry, on_tick=on_tick)
        try:
            result = run.run()
        except BaseException as exc:  # the run broke: its report still says so (outcome ERROR)
            failed, result = exc, run.error_result(exc)
        if progress:
            progress.close()
        if telemetry is not None:
            telemetry.meta("mission", prepared.mission.name)
            telemetry.meta("seed", str(run.seed))
            telemetry.close()
        if out is not None:
            (write_run_report if failed is None else write_error_report)(result, prepared.mission, out)
            out.commit()
    except BaseException:
        if telemetry is not None and not telemetry.closed:
            telemetry.abort()
        if out is not None:
            out.abort()
        raise
    if failed is not None:
        return _run_failed(failed, result.summary, report)
    s = result.summary
    print(f"{s['mission']}: {s['outcome']}  sites {len(s['sites_reached'])}/{len(s['sites_planned'])}  "
          f"sim {s['sim_time_s']:.0f} s in {s['wall_s']:.2f} s wall ({s['realtime_factor']}x)  "
          f"path {s['path_length_m']:.2f} m  tether {s['tether_used_m']:.2f}/{s['tether_budget_m']:g} m")
    if s.get("failure"):
        print(f"  why: {s['failure']['reason']}")
    for d in s["test_doubles"]:
        print(f"  TEST DOUBLE: {d['role']} {d['plugin']} ({d['what']}): this run says nothing of the real chain")
    print(f"  plans made on {s['plans_on']}")
    for site, err in s["final_position_error_m"].items():
        print(f"  {site}: final error {err * 1000:.1f} mm")
    if s["faults_injected"]:
        print(f"  faults: {', '.join(f['kind'] for f in s['faults_injected'])}")
    for _, _, detail in (e for e in result.events if e[1] == "warning"):   # e.g. a fault that never fired
        print(f"warning: {detail}", file=sys.stderr)
    if s["strategies_invoked"]:
        print(f"  strategies: {', '.join(x['strategy'] for x in s['strategies_invoked'])}")
    print(f"  safety violations: {len(s['safety_violations'])}"
          + (" (UNSAFE: the tree succeeded, the truth says otherwise)" if s["outcome"] == "UNSAFE" else ""))
    if s["safety_stops"]:
        kinds = sorted({x["kind"] for x in s["safety_stops"]})
        first = s["safety_stops"][0]
        print(f"  safety stops: {len(s['safety_stops'])} ({', '.join(kinds)}); first at {first['t_s']:.0f} s: "
              f"{first['kind']}: {first['detail']}")
    if report:
        print(f"  report: {Path(report) / 'report.html'}")
    return 0 if s["success"] else 1


#: exit status of a dry run that an error ended (its report written, outcome ERROR)
EXIT_RUN_ERROR = 3


def _run_failed(exc: BaseException, summary: dict[str, Any], report: str | None) -> int:
    """After a run that ``exc`` ended: its report's place, then the error as every command shows
    it (a UserError: one line, exit 2; Ctrl-C: exit 130); anything else with its traceback, exit 3."""
    if report:
        print(f"{summary['mission']}: {summary['outcome']}  report: {Path(report) / 'summary.json'}", file=sys.stderr)
    if isinstance(exc, (UserError, KeyboardInterrupt)):
        raise exc
    import traceback

    traceback.print_exception(exc)
    print(f"{summary['mission']}: {summary['outcome']}: {summary['error']}", file=sys.stderr)
    return EXIT_RUN_ERROR


def cmd_schema(args: argparse.Namespace) -> int:
    """The JSON Schema of mission files (or, for a library FILE, of library files), its trees
    typed from the installed plugins and the routines of FILE (default: of nkauto:standard)."""
    from nkauto.host.host import create_host
    from nkauto.mission import load_mission, mission_json_schema
    from nkauto.mission.format import library_json_schema
    from nkauto.tree.schema import typed_schema

    path = args.file or str(library.packaged_path("nkauto:standard"))
    if not Path(path).is_file():
        raise UserError(f"{path}: no such file")
    kind = file_kind(path)
    if kind == "faults":
        raise UserError(f"{path}: a fault file has no routines to type a schema with")
    source = load_library(path) if kind == "library" else load_mission(path)
    base = library_json_schema() if (args.file and kind == "library") else mission_json_schema()
    host = create_host()
    routines = {name: dict(r.params) for name, r in source.routines.items()}
    from nkauto.run.prepare import ROLES

    parts = {role: host.registry(kind).names() for role, kind in ROLES.items()}
    schema = typed_schema(base, host.registry("leaf type"), host.registry("strategy"), routines, parts,
                          host.registry("fault type"))
    schema["title"] += f" (trees typed for the routines of {args.file or 'nkauto:standard'})"
    print(json.dumps(schema, indent=2))
    return 0



def add_commands(commands: Commands) -> None:
    p = commands.add("validate", "check a mission file (or a routine library, or a fault file) against the "
                                 "installed plugins",
                     cmd_validate)
    p.add_argument("mission", type=library.file_argument,
                   help="a mission file, a routine library or a fault file (nkauto:standard, nkauto:catalogue: "
                        "the shipped ones)")
    p.add_argument("--faults", type=library.fault_file_argument, help="an extra fault file to check with it")

    p = commands.add("render", "draw a mission's behaviour tree (text, DOT, SVG or PNG)", cmd_render)
    p.add_argument("mission")
    p.add_argument("-o", "--output", metavar="FILE",
                   help="FILE.txt, .dot, .svg or .png (default, or '-': stdout, as text unless --format)")
    p.add_argument("--format", choices=_RENDER_FORMATS, help="the format, whatever the file is called")
    p.add_argument("--depth", type=_depth, metavar="N", help="fold each block below N levels")
    p.add_argument("--routine", metavar="NAME", help="draw only routine NAME (its first call)")
    p.add_argument("--no-share", action="store_true",
                   help="draw every routine and ISC pool where it is called, not once with references")
    p.add_argument("--ascii", action="store_true", help="plain ASCII instead of unicode in text")

    p = commands.add("dry-run", "run a mission in the simulated world", cmd_dry_run)
    p.add_argument("mission")
    p.add_argument("--seed", type=int, help="random seed (default: the mission's)")
    p.add_argument("--faults", type=library.fault_file_argument,
                   help="a fault file to inject on top of the mission's own faults (nkauto:catalogue: the shipped one)")
    p.add_argument("--live", action="store_true", help="draw the live tree in the terminal")
    p.add_argument("--pace", type=float, metavar="X",
                   help="at most X simulated seconds per wall second (e.g. 10 with --live, to watch)")
    p.add_argument("--step", action="store_true",
                   help="wait after each tick: Enter one tick, N ticks, c run on, q stop (report kept, exit 130)")
    p.add_argument("--report", metavar="DIR", help="write summary, telemetry, plots and report.html here")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress output")

    p = commands.add("schema", "print the JSON Schema of mission files, trees typed from the installed plugins",
                     cmd_schema)
    p.add_argument("file", nargs="?", type=library.file_argument,
                   help="a mission or routine library whose routines the trees may call (default: "
                        "nkauto:standard's); a library gives the schema of library files")
