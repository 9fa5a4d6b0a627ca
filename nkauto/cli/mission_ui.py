"""``nkauto mission-ui MISSION``: the Mission Interface, a local web page to pick the sites.

Registered by :mod:`nkauto.cli` through ``COMMAND_MODULES``. A bad mission file is one line on
stderr and exit status 2 (the loader's located error), before any server starts.
"""
from __future__ import annotations

from typing import Any

from nkauto.cli import port_value
from nkauto.contract.roles import Commands


def cmd_mission_ui(args: Any) -> int:
    from nkauto.cli import listen, serve_until_interrupted
    from nkauto.mission_ui.server import Session, make_server, url_of

    session = Session(args.mission, plan_enabled=not args.no_plan)
    httpd = listen(lambda: make_server(session, args.port), args.port)
    print(f"Mission Interface for {args.mission}: {url_of(httpd)}  (Ctrl-C to stop)")
    print(f"POSTs from scripts need the header X-NKAuto-Token: {httpd.token}", flush=True)
    serve_until_interrupted(httpd)
    return 0


def add_commands(commands: Commands) -> None:
    """Add ``nkauto mission-ui``."""
    p = commands.add("mission-ui", "serve the Mission Interface (pick sites on the ROG map) on 127.0.0.1",
                     cmd_mission_ui)
    p.add_argument("mission", help="the mission file whose sites: to edit")
    p.add_argument("--port", type=port_value, default=8765, help="port on 127.0.0.1 (0 = any free port; default 8765)")
    p.add_argument("--no-plan", action="store_true", help="turn the Plan button off (no ground planning)")
