"""``nkauto localise SEQ_DIR``: the rover's pose from a recorded flashing sequence.

The algorithms are the plugins': the localiser (a :class:`nkauto.api.SequenceLocaliser`) and the
perception are taken from the plugin registries by name, so the core never imports a plugin.
"""
from __future__ import annotations

import argparse
import json
from typing import Any

from nkauto.camera import load_seqdir
from nkauto.contract.build import Build
from nkauto.contract.roles import Commands, SequenceLocaliser
from nkauto.errors import UserError
from nkauto.host import create_host
from nkauto.spec import check_args


def _make(host: Any, kind: str, name: str) -> Any:
    """The part ``name`` of ``kind`` with its default options (as a mission without options
    would have it)."""
    entry = host.registry(kind).get(name)
    options = check_args(f"options of {kind} '{name}'", entry.params, None, None,
                         lambda pspec, v, m: pspec.check(v, m))
    return host.registry(kind).make(name, Build(name, options))


def cmd_localise(args: argparse.Namespace) -> int:
    seq = load_seqdir(args.seq_dir)
    host = create_host()
    localiser = _make(host, "localiser", args.localiser)
    if not isinstance(localiser, SequenceLocaliser):
        raise UserError(f"localiser '{args.localiser}' cannot localise a sequence directory: it localises "
                        "a running rover only (it has no localise_sequence); stereo_pose can")
    perception = _make(host, "perception", args.plugin)
    loc = localiser.localise_sequence(seq, perception, inclinometer=not args.no_inclinometer)
    out = loc.as_json()
    out["plugin"] = args.plugin
    print(json.dumps(out, indent=None if args.compact else 2))
    return 0 if loc.ok else 1


def add_commands(commands: Commands) -> None:
    p = commands.add("localise", "localise the rover from a flashing sequence directory (JSON)", cmd_localise)
    p.add_argument("seq_dir", metavar="SEQ_DIR")
    p.add_argument("--plugin", default="active_marker", help="perception: active_marker (default) or passive_feature")
    p.add_argument("--localiser", default="stereo_pose")
    p.add_argument("--no-inclinometer", action="store_true", help="ignore the gravity entry of frames.yaml")
    p.add_argument("--compact", action="store_true", help="one-line JSON")
