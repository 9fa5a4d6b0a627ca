"""``nkauto link send FILE`` (and the options of ``nkauto bench link``): the simulated space link.

Bad input raises :class:`~nkauto.errors.UserError` (one line on stderr, exit status 2).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from nkauto.contract.roles import Commands
from nkauto.errors import UserError
from nkauto.link.options import check_link_args, format_sim_s, run_one


def cmd_link_send(args: Any) -> int:
    path = Path(args.file)
    if not path.is_file():
        raise UserError(f"{args.file}: no such file")
    check_link_args(args)
    data = path.read_bytes()
    res, wall = run_one(data, args, args.seed)
    print(f"{args.file}: {len(data):,} B {'arrived byte-identical' if res.byte_identical else 'did NOT arrive intact'}"
          f" after {format_sim_s(res.arrival_s)} sim (ideal {res.ideal_raw_s:.0f} s, ratio {res.ratio_raw:.2f}); "
          f"{res.source['fd_pdus_retx']} file-data PDUs retransmitted; wall {wall:.2f} s")
    return 0 if res.byte_identical else 1


def _link_args(p, default_loss: float) -> None:
    p.add_argument("--seed", type=int, default=0, help="seed of the loss process (and of the test data)")
    p.add_argument("--delay-s", type=float, default=1200.0, help="one-way delay, s (<= 1200)")
    p.add_argument("--rate-bps", type=float, default=8000.0, help="bit rate each way, bit/s")
    p.add_argument("--loss", type=float, default=default_loss, help="frame loss probability each way")
    p.add_argument("--blackout", metavar="START:END,...", help="blackout windows in sim seconds")
    p.add_argument("--nak-timer-s", type=float, default=None,
                   help="CFDP NAK timer (default a quarter of the round trip, at least 60 s)")
    p.add_argument("--ack-timer-s", type=float, default=None,
                   help="CFDP positive-ACK timer (default an eighth of the round trip, at least 60 s)")


def add_commands(commands: Commands) -> None:
    """``nkauto link send FILE`` and ``nkauto bench link``."""
    p = commands.add("link", "the simulated space link (CFDP, PUS)", cmd_link_send)
    sub = p.add_subparsers(dest="link_cmd", required=True)
    s = sub.add_parser("send", help="downlink FILE by CFDP class 2 over the simulated link")
    s.add_argument("file")
    _link_args(s, 0.1)
    s.set_defaults(func=cmd_link_send)

    from nkauto.bench.link import cmd_bench_link

    b = commands.add_bench("link", "CFDP class 2 file downlink vs the link's ideal time", cmd_bench_link)
    _link_args(b, 0.1)
    b.add_argument("--size-mb", type=float, default=1.0, help="file size in MB (10^6 bytes)")
    b.add_argument("--seeds", type=int, default=1, help="number of seeds (from --seed)")
    b.add_argument("--nak-sweep", metavar="S,S,...", help="also sweep the NAK timer (seconds or 'auto')")
    b.add_argument("--json", metavar="FILE", help="also write the results as JSON")
