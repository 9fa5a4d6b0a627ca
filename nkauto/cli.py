"""The ``nkauto`` command line.

Every user error ends in one line on stderr (``FILE:LINE:COL: message`` for mission files)
and exit status 2; nothing is written in that case.
"""
from __future__ import annotations

import argparse
import importlib
import json
import logging
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from .errors import UserError

EXIT_USAGE = 2

#: modules adding their own subcommands: each has ``register(subparsers, bench_subparsers,
#: parser_class)`` and sets ``func`` (taking the parsed args, returning the exit status)
COMMAND_MODULES: tuple[str, ...] = ("nkauto.campaign.cli", "nkauto.ground.cli", "nkauto.ground.calib_cli",
                                     "nkauto.ground.terrain_cli", "nkauto.vision_cli", "nkauto.qualify.cli",
                                     "nkauto.link.cli", "nkauto.mission_ui.cli", "nkauto.ops.cli")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, like every other user error
        self.exit(EXIT_USAGE, f"{self.prog}: {message} (see '{self.prog} --help')\n")


def _load(mission_path: str, faults_path: str | None = None) -> Any:
    """Load and check a mission (and an extra fault file) against the installed plugins."""
    from .mission import load_faults, load_mission
    from .plugin_host import create_host
    from .runner import prepare

    path = Path(mission_path)
    if not path.is_file():
        raise UserError(f"{mission_path}: no such mission file")
    mission = load_mission(path)
    extra = []
    if faults_path is not None:
        if not Path(faults_path).is_file():
            raise UserError(f"{faults_path}: no such fault file")
        extra = load_faults(Path(faults_path))
    return prepare(mission, create_host(), extra)


def cmd_validate(args: argparse.Namespace) -> int:
    prepared = _load(args.mission, args.faults)
    m = prepared.mission
    print(f"{args.mission}: ok — {len(m.routines)} routines, {len(m.sites)} sites, "
          f"{len(m.plan)} plan step(s), {len(prepared.faults)} fault(s), "
          f"{len(m.strategies)} ISC strateg{'y' if len(m.strategies) == 1 else 'ies'}")
    from .qualify.run import stale_summary  # a warning only: validate still exits 0

    print(stale_summary(m, prepared.host))
    return 0


def _build_tree(prepared: Any) -> Any:
    from .tree.builder import TreeBuilder

    host = prepared.host
    return TreeBuilder(prepared.mission, host.registry("leaf type"), host.registry("strategy")).build()


def cmd_render(args: argparse.Namespace) -> int:
    from . import report

    out = Path(args.output)
    suffix = out.suffix.lower()
    if suffix not in (".txt", ".dot", ".svg"):
        raise UserError(f"{args.output}: output must end in .txt, .dot or .svg")
    root = _build_tree(_load(args.mission))
    if suffix == ".txt":
        text = report.tree_to_text(root, unicode=not args.ascii)
    elif suffix == ".dot":
        text = report.tree_to_dot(root)
    else:
        svg = report.dot_to_svg(report.tree_to_dot(root)) if report.dot_available() else None
        text = svg or report.tree_to_svg(root)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text if text.endswith("\n") else text + "\n")
    print(f"wrote {out} ({len(report.node_list(root))} nodes)")
    return 0


class _Progress:
    """A one-line progress display on a terminal, a line per reached site otherwise."""

    def __init__(self, live: bool, stream: Any = sys.stderr):
        self.live = live
        self.stream = stream
        self.tty = stream.isatty()
        self.last = 0.0
        self.reached = 0

    def __call__(self, run: Any) -> None:
        now = time.perf_counter()
        ctx = run.ctx
        if len(ctx.sites_reached) != self.reached:
            self.reached = len(ctx.sites_reached)
            if not self.tty and not self.live:
                site = list(ctx.sites_reached)[-1]
                print(f"  t={ctx.t_s:8.0f} s  reached {site} ({self.reached}/{len(run.sites_planned)})",
                      file=self.stream, flush=True)
        if now - self.last < (0.25 if self.live else 0.5):
            return
        self.last = now
        if self.live:
            from .report import snapshot_statuses, tree_to_text

            tree = tree_to_text(run.root, snapshot_statuses(run.root), active_only=True)
            print(f"\x1b[H\x1b[J{tree}\n t={ctx.t_s:.0f} s  sites {self.reached}/{len(run.sites_planned)}",
                  file=self.stream, flush=True)
        elif self.tty:
            print(f"\r  t={ctx.t_s:8.0f} s  sites {self.reached}/{len(run.sites_planned)}  "
                  f"ticks {run.tick_count}", end="", file=self.stream, flush=True)

    def close(self) -> None:
        if self.tty and not self.live:
            print(file=self.stream)


def cmd_dry_run(args: argparse.Namespace) -> int:
    from .outputs import ReportDir, write_run_report
    from .report import TelemetryWriter
    from .runner import DryRun

    prepared = _load(args.mission, args.faults)
    out = ReportDir(args.report) if args.report else None
    telemetry = TelemetryWriter(out.path("telemetry.sqlite")) if out else None
    progress = None if args.quiet else _Progress(args.live)
    try:
        run = DryRun(prepared, seed=args.seed, telemetry=telemetry, on_tick=progress)
        result = run.run()
        if progress:
            progress.close()
        if telemetry is not None:
            telemetry.meta("mission", prepared.mission.name)
            telemetry.meta("seed", str(run.seed))
            telemetry.close()
        if out is not None:
            write_run_report(result, prepared.mission, out)
            out.commit()
    except BaseException:
        if telemetry is not None and not telemetry.closed:
            telemetry.abort()
        if out is not None:
            out.abort()
        raise
    s = result.summary
    print(f"{s['mission']}: {s['outcome']}  sites {len(s['sites_reached'])}/{len(s['sites_planned'])}  "
          f"sim {s['sim_time_s']:.0f} s in {s['wall_s']:.2f} s wall ({s['realtime_factor']}x)  "
          f"path {s['path_length_m']:.2f} m  tether {s['tether_used_m']:.2f}/{s['tether_budget_m']:g} m")
    for site, err in s["final_position_error_m"].items():
        print(f"  {site}: final error {err * 1000:.1f} mm")
    if s["faults_injected"]:
        print(f"  faults: {', '.join(f['kind'] for f in s['faults_injected'])}")
    if s["strategies_invoked"]:
        print(f"  strategies: {', '.join(x['strategy'] for x in s['strategies_invoked'])}")
    print(f"  safety violations: {len(s['safety_violations'])}")
    if args.report:
        print(f"  report: {Path(args.report) / 'report.html'}")
    return 0 if s["success"] else 1


def cmd_plugins(args: argparse.Namespace) -> int:
    from .plugin_host import create_host

    host = create_host()
    rows = host.describe()
    if args.json:
        print(json.dumps({"plugins": rows, "errors": host.load_errors + host.conflicts()}, indent=2))
        return 0
    for row in rows:
        print(f"{row['name']} {row['version']}".rstrip())
        print(f"  hooks: {', '.join(row['hooks']) or '-'}")
        for kind, names in row["provides"].items():
            print(f"  {kind}: {', '.join(names)}")
    for err in host.load_errors + host.conflicts():
        print(f"warning: {err}", file=sys.stderr)
    return 0


def cmd_schema(args: argparse.Namespace) -> int:
    from .mission import mission_json_schema

    print(json.dumps(mission_json_schema(), indent=2))
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from .bench import run_bench

    return run_bench(args)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="nkauto", description="Behaviour-tree autonomy for a tethered micro-rover.")
    parser.add_argument("-v", "--verbose", action="store_true", help="log plugin warnings and details")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("validate", help="check a mission file against the installed plugins")
    p.add_argument("mission")
    p.add_argument("--faults", help="an extra fault file to check with it")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("render", help="draw a mission's behaviour tree (.txt, .dot or .svg)")
    p.add_argument("mission")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--ascii", action="store_true", help="plain ASCII instead of unicode in .txt")
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("dry-run", help="run a mission in the simulated world")
    p.add_argument("mission")
    p.add_argument("--seed", type=int, help="random seed (default: the mission's)")
    p.add_argument("--faults", help="a fault file to inject on top of the mission's own faults")
    p.add_argument("--live", action="store_true", help="draw the live tree in the terminal")
    p.add_argument("--report", metavar="DIR", help="write summary, telemetry, plots and report.html here")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=cmd_dry_run)

    p = sub.add_parser("plugins", help="list the installed plugins and the hooks they implement")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_plugins)

    p = sub.add_parser("schema", help="print the JSON Schema of mission files")
    p.set_defaults(func=cmd_schema)

    p = sub.add_parser("bench", help="benchmarks (print tables; no pass/fail)")
    bsub = p.add_subparsers(dest="bench", required=True, parser_class=_Parser)
    b = bsub.add_parser("sim", help="physics steps/s and the real-time factor of a ring_survey dry run")
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--mission", default=None, help="mission for the dry-run part (default: ring_survey)")
    b.add_argument("--steps", type=int, default=20000, help="physics steps per measurement")
    b.add_argument("--repeats", type=int, default=3)
    b.set_defaults(func=cmd_bench)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub, bsub, _Parser)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.ERROR, format="%(name)s: %(message)s")
    try:
        return args.func(args)
    except UserError as err:
        print(str(err), file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `nkauto plugins | head`
        sys.stderr.close()
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
