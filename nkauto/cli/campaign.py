"""``nkauto campaign MISSION --faults FILE --runs N [--workers K] [--scheduler ADDR] [--seed S] [--resume]``."""
from __future__ import annotations

import argparse
import dataclasses
import os
import re
import sys
from pathlib import Path
from typing import Any

from nkauto import library
from nkauto.contract.roles import Commands
from nkauto.errors import UserError

#: a Dask scheduler address: [PROTOCOL://]HOST:PORT, HOST a name, an IPv4 address or an [IPv6] one
SCHEDULER_ADDRESS = re.compile(r"^(?:(tcp|tls|ucx|ws|wss)://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9][A-Za-z0-9.-]*):(\d{1,5})$")


def scheduler_address(text: str) -> str:
    """A ``--scheduler`` value checked before anything runs (``tcp://``, ``tcp://host:99999``
    or a bare word were a traceback from inside Dask, after the campaign's store was made)."""
    m = SCHEDULER_ADDRESS.match(text.strip())
    if not m or not 1 <= int(m.group(3)) <= 65535:
        raise argparse.ArgumentTypeError(f"expected a Dask scheduler address tcp://HOST:PORT (PORT 1-65535), "
                                         f"got {text[:60]!r}")
    return text.strip()


def probe_scheduler(address: str, timeout_s: float = 5.0) -> None:
    """A TCP connection to the scheduler's port, before the campaign's store is made: a port where
    nothing listens was a minute of Dask retries and a half-made store in --out."""
    import socket

    m = SCHEDULER_ADDRESS.match(address)
    if m is None or m.group(1) == "ucx":   # (checked by scheduler_address; ucx is no TCP)
        return
    try:
        socket.create_connection((m.group(2).strip("[]"), int(m.group(3))), timeout=timeout_s).close()
    except OSError as exc:
        raise UserError(f"cannot reach the Dask scheduler at {address}: {exc.strerror or exc}") from None


def cmd_campaign(args: Any) -> int:
    from nkauto.campaign.execute import run_campaign, worker_count
    from nkauto.campaign.inputs import identity as campaign_identity
    from nkauto.campaign.runs import plan_runs
    from nkauto.campaign.store import CampaignStore
    from nkauto.campaign.summary import summarise, write_campaign_report
    from nkauto.run.prepare import load_prepared

    if args.runs < 1:
        raise UserError(f"--runs must be at least 1, not {args.runs}")
    if args.workers < 1:
        raise UserError(f"--workers must be at least 1, not {args.workers}")
    if args.scheduler:
        probe_scheduler(args.scheduler)
    prepared = load_prepared(args.mission, args.faults)  # every error before any run starts
    mission = prepared.mission
    kinds = [f[0].kind for f in prepared.faults[len(mission.faults):]]
    out = Path(args.out or f"out/campaign-{mission.name}")
    specs = plan_runs(args.runs, args.seed, kinds)
    mission_path = os.path.abspath(args.mission)
    faults_path = os.path.abspath(args.faults) if args.faults else None
    if args.rerun is not None and not 0 <= args.rerun < len(specs):
        raise UserError(f"--rerun {args.rerun}: the campaign's runs are #0 to #{len(specs) - 1}")
    if args.report and args.rerun is None:
        raise UserError("--report goes with --rerun INDEX (a campaign's own report is campaign.html in --out)")
    identity = campaign_identity(mission, prepared.host, args.faults, args.seed, args.runs)
    store = None if args.rerun is not None else CampaignStore(out / "campaign.sqlite", identity, args.resume)
    try:
        if store is not None:
            store.check_planned(specs)   # (a stored run of another plan: a damaged store)
        if any(f[0].start_frac is not None for f in prepared.faults[len(mission.faults):]):
            from nkauto.run.dry_run import fault_free_duration

            reference = fault_free_duration(prepared, args.seed)   # once, not per run
            print(f"start_frac faults placed against the fault-free run at seed {args.seed}: {reference:g} s",
                  file=sys.stderr)
            specs = [dataclasses.replace(s, reference_s=reference) for s in specs]
        if store is None:
            return _rerun(args, mission_path, faults_path, specs)
        workers = args.workers
        if not args.scheduler:
            done = store.done()
            left = sum(s.index not in done for s in specs)
            workers = worker_count(args.workers, left, os.cpu_count(), args.oversubscribe)
            if workers < args.workers and not args.quiet:
                why = "runs left" if workers == max(1, left) else "CPUs here (--oversubscribe for more)"
                print(f"{workers} worker(s), not {args.workers}: as many as there are {why}", file=sys.stderr)
        if not args.quiet:
            left = sum(s.index not in store.done() for s in specs)
            print(f"campaign {mission.name}: {len(specs)} runs, {left} to run, on "
                  f"{args.scheduler or f'{workers} local worker(s)'}", file=sys.stderr, flush=True)
        wall = run_campaign(store, mission_path, faults_path, specs, workers=workers,
                            scheduler=args.scheduler, progress=not args.quiet)
        results = store.results()
    finally:
        if store is not None:
            store.close()
    summary = summarise(results, [s.name for s in mission.strategies])
    rows = [{"run": r["index"], "seed": r["seed"], "fault": r["fault_kind"], "outcome": r["outcome"],
             "rerun": rerun_command(args.mission, args.faults, args.seed, args.runs, r["index"])}
            for r in sorted(results, key=lambda r: r["index"])]
    write_campaign_report(summary, out, mission.name, rows)
    ran = sum(1 for r in results)
    print(f"campaign {mission.name}: {ran} runs stored in {out / 'campaign.sqlite'}; "
          f"this invocation: {wall:.1f} s wall")
    for line in summary.lines():
        print(line)
    return 0


def _rerun(args: Any, mission_path: str, faults_path: str | None, specs: list[Any]) -> int:
    """``--rerun INDEX``: run #INDEX of the campaign again on its own, exactly as the campaign ran
    it (seed, fault, start), with a report when ``--report`` is given."""
    from nkauto.campaign.runs import prepare_run
    from nkauto.cli.mission import run_and_report

    spec = specs[args.rerun]
    print(f"run #{spec.index}: seed {spec.seed}, fault {spec.fault_kind}", file=sys.stderr)
    return run_and_report(prepare_run(mission_path, faults_path, spec), spec.seed, args.report,
                          quiet=args.quiet)


def rerun_command(mission: str, faults: str | None, seed: int, runs: int, index: int) -> str:
    """The command line that runs one run of a campaign again (the campaign's HTML lists it)."""
    return (f"nkauto campaign {mission}" + (f" --faults {faults}" if faults else "")
            + f" --runs {runs} --seed {seed} --rerun {index} --report out/rerun-{index}")


def add_commands(commands: Commands) -> None:
    p = commands.add("campaign", "many seeded dry runs with injected faults, in parallel", cmd_campaign)
    p.add_argument("mission")
    p.add_argument("--faults", type=library.fault_file_argument, help="fault file: run i injects entry i mod K")
    p.add_argument("--runs", type=int, required=True)
    p.add_argument("--workers", type=int, default=1,
                   help="local processes (default 1; at most one per run left and per CPU)")
    p.add_argument("--oversubscribe", action="store_true", help="allow more local workers than CPUs")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", type=scheduler_address,
                   help="run on this Dask cluster instead")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--resume", action="store_true", help="continue a killed campaign in --out")
    p.add_argument("--out", metavar="DIR", help="default: out/campaign-MISSION")
    p.add_argument("-q", "--quiet", action="store_true")
    p.add_argument("--rerun", type=int, metavar="INDEX",
                   help="run only run #INDEX again, exactly as the campaign ran it (campaign.html lists the command)")
    p.add_argument("--report", metavar="DIR", help="with --rerun: write that run's report here")

    from nkauto.bench.campaign import run as bench_campaign

    b = commands.add_bench("campaign", "campaign throughput: 1 and 2 workers, Dask LocalCluster", bench_campaign)
    b.add_argument("mission", nargs="?", default="missions/ring_survey.yaml")
    b.add_argument("--faults", type=library.fault_file_argument, default="nkauto:catalogue",
                   help="fault file ('' for none; default: the catalogue nkauto ships)")
    b.add_argument("--runs", type=int, default=8, help="runs per setting (the same runs each time)")
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--no-dask", action="store_true", help="skip the Dask LocalCluster row")
