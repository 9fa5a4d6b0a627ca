"""``nkauto plugins``: every plugin, the API it declares, its hooks and what it provides."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from nkauto.contract.roles import Commands
from nkauto.contract.version import API_VERSION


def cmd_plugins(args: argparse.Namespace) -> int:
    from nkauto.host import create_host
    from nkauto.host.manifest import manifest, write_reference

    host = create_host()
    rows = host.describe()
    if args.doc:
        written = write_reference(host, Path(args.doc))
        print(f"wrote {len(written)} reference pages to {args.doc} ({', '.join(p.name for p in written)})")
        for err in host.problems():
            print(f"warning: {err}", file=sys.stderr)
        return 0
    if args.json:
        print(json.dumps({"api_version": API_VERSION, "plugins": rows, "nodes": manifest(host),
                          "errors": host.problems()}, indent=2))
        return 0
    print(f"nkauto plugin API {API_VERSION}")
    for row in rows:
        print(f"{row['name']} {row['version']}".rstrip() + (f"  (API {row['api']})" if row["api"] else ""))
        print(f"  hooks: {', '.join(row['hooks']) or '-'}")
        for kind, names in row["provides"].items():
            print(f"  {kind}: {', '.join(names)}")
    for err in host.problems():
        print(f"warning: {err}", file=sys.stderr)
    return 0


def add_commands(commands: Commands) -> None:
    p = commands.add("plugins", "list the installed plugins and the hooks they implement", cmd_plugins)
    p.add_argument("--json", action="store_true",
                   help="the plugins and the node manifest: every part's role, level, parameters (unit, "
                        "default, doc), blackboard reads and writes")
    p.add_argument("--doc", metavar="DIR", help="write a Markdown reference page per role into DIR")
