"""``nkauto replay REPORT_DIR``: a dry run played back in one self-contained page.

Registered by :mod:`nkauto.cli` through ``BUILTIN_COMMAND_MODULES``. A missing folder, one that is
no report, or a corrupt ``telemetry.sqlite`` is one line on stderr and exit status 2.
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from nkauto.cli import port_value
from nkauto.contract.roles import Commands
from nkauto.errors import UserError


def cmd_replay(args: Any) -> int:
    from nkauto.cli import listen, serve_until_interrupted
    from nkauto.report.replay import make_replay_server, write_replay

    if args.output and Path(args.output).is_dir():
        raise UserError(f"-o {args.output}: is a folder; give the page's file name "
                        f"(e.g. {Path(args.output) / 'replay.html'})")
    out, data = write_replay(args.report_dir, args.output, max_frames=args.max_frames)
    print(f"wrote {out} ({len(data['frames']['tick'])} frames of {data['ticks_total']} ticks, "
          f"{len(data['nodes'])} nodes)")
    for note in data["notes"]:
        print(f"  note: {note}")
    if not args.serve:
        return 0
    httpd = listen(lambda: make_replay_server(out, args.port), args.port)
    print(f"serving {out} on http://127.0.0.1:{httpd.server_address[1]}/  (Ctrl-C to stop)", flush=True)
    serve_until_interrupted(httpd)
    return 0


def _frames(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 2:
        raise argparse.ArgumentTypeError(f"expected a whole number of at least 2, got {text!r}")
    return n


def add_commands(commands: Commands) -> None:
    """Add ``nkauto replay``."""
    from nkauto.report.replay import MAX_FRAMES

    p = commands.add("replay", "write a dry run's replay page (time slider: tree, map, blackboard, events)",
                     cmd_replay)
    p.add_argument("report_dir", metavar="REPORT_DIR", help="the folder 'nkauto dry-run MISSION --report DIR' wrote")
    p.add_argument("-o", "--output", metavar="FILE", help="where to write the page (default REPORT_DIR/replay.html)")
    p.add_argument("--max-frames", type=_frames, default=MAX_FRAMES,
                   help=f"slider stops at most; a longer run is thinned, keeping status changes (default {MAX_FRAMES})")
    p.add_argument("--serve", action="store_true", help="then serve the page on 127.0.0.1 (read-only) until Ctrl-C")
    p.add_argument("--port", type=port_value, default=8766, help="port for --serve (0 = any free port; default 8766)")
