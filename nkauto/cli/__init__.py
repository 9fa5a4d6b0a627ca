"""The ``nkauto`` command line: one module per command group, plus the commands plugins add.

Each built-in module has ``add_commands(commands)``, the same function a plugin implements as the
``nkauto_add_commands`` hook (:mod:`nkauto.contract.hookspecs`); a plugin's commands are added after
the built-in ones and may not take their names. Every user error ends in one line on stderr
(``FILE:LINE:COL: message`` for mission files) and exit status 2; nothing is written in that case.
Nothing imports this package: the commands' work is done by the modules they call.
"""
from __future__ import annotations

import os

# numpy asks the kernel for transparent huge pages for every array of 4 MiB or more. Where the
# kernel then compacts memory on the fault to find them (THP "madvise" with defrag on madvise, the
# default of many distributions), a terrain build's scratch volumes took 0.5-2 s of system time on
# some runs and none on others: nkauto's large arrays are short-lived scratch, which huge pages do
# not pay back. So its commands (and the processes they start) turn that off, unless
# NUMPY_MADVISE_HUGEPAGE is set already (docs/terrain.md, "Where the seed build's time goes").
os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")

import argparse
import importlib
import logging
import re
import sys
from collections.abc import Callable, Sequence
from typing import Any

from nkauto.errors import UserError, error_lines, one_line
from nkauto.host.registry import CURRENT_PLUGIN

EXIT_USAGE = 2

#: the built-in command groups, in the order ``nkauto --help`` lists them
BUILTIN_COMMAND_MODULES: tuple[str, ...] = (
    "nkauto.cli.mission", "nkauto.cli.plugins", "nkauto.cli.calibration", "nkauto.cli.terrain",
    "nkauto.cli.vision", "nkauto.cli.campaign", "nkauto.cli.qualify", "nkauto.cli.link",
    "nkauto.cli.mission_ui", "nkauto.cli.ops", "nkauto.cli.replay", "nkauto.cli.bench", "nkauto.cli.completion",
)


#: a negative number or comma-separated coordinates that start with one (``-2,0,0``, ``-1.5e-3``):
#: an option's value, not an option (argparse alone takes ``--start -2,0,0`` for a missing value)
NEGATIVE_VALUE = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?(,\s*-?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?)*$")


def seed_value(text: str) -> int:
    """A ``--seed``: a whole number from 0 to ``MAX_SEED``, as a mission file's seed (a negative
    or huge seed was a traceback from numpy)."""
    from nkauto.mission.format import MAX_SEED

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number from 0 to 2**63-1, got {text[:40]!r}") from None
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"must be from 0 to 2**63-1, got {text[:40]}")
    return value


def port_value(text: str) -> int:
    """A ``--port`` on 127.0.0.1: 0 (any free port) to 65535."""
    try:
        n = int(text)
    except ValueError:
        n = -1
    if not 0 <= n <= 65535:
        raise argparse.ArgumentTypeError(f"expected a port 0..65535, got {text!r}")
    return n


def listen(make: Callable[[], Any], port: int) -> Any:
    """``make()``'s server, or the one-line :class:`UserError` when 127.0.0.1:``port`` cannot be had."""
    try:
        return make()
    except OSError as exc:
        raise UserError(f"--port {port}: cannot listen on 127.0.0.1 ({exc.strerror})") from None


def serve_until_interrupted(httpd: Any) -> None:
    """Serve until Ctrl-C (which prints 'stopped'), then close the server."""
    try:
        httpd.serve_forever()
    except KeyboardInterrupt:
        print("stopped", file=sys.stderr)
    finally:
        httpd.server_close()


class Parser(argparse.ArgumentParser):
    """argparse with nkauto's usage errors (one line, exit status 2), negative values
    (``--start -2,0,0``) read as values, and every command's integer ``--seed`` checked
    (:func:`seed_value`)."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_VALUE

    def add_argument(self, *names: Any, **kwargs: Any) -> Any:
        if "--seed" in names and kwargs.get("type") is int:
            kwargs["type"] = seed_value
        return super().add_argument(*names, **kwargs)

    def error(self, message: str) -> Any:  # one line, exit 2, like every other user error
        self.exit(EXIT_USAGE, f"{self.prog}: {message} (see '{self.prog} --help')\n")


class CommandSet:
    """What ``add_commands`` / the ``nkauto_add_commands`` hook is given
    (:class:`nkauto.api.Commands`): subcommands and ``nkauto bench`` subcommands by name."""

    def __init__(self, sub: Any, bench: Any):
        self._sub, self._bench = sub, bench
        self.owners: dict[str, str] = {}  # "name" / "bench name" -> who added it
        self.conflicts: list[str] = []

    def _add(self, group: Any, key: str, name: str, help: str, run: Callable[[argparse.Namespace], int]) -> Any:
        if not callable(run):
            raise TypeError(f"command '{name}': run must be callable")
        owner = CURRENT_PLUGIN.get()
        owner = "nkauto" if owner == "?" else owner
        if key in self.owners:
            self.conflicts.append(f"command '{key}' from plugin '{owner}' ignored: already provided by "
                                  f"'{self.owners[key]}'")
            return Parser(prog=f"nkauto {key}", add_help=False)  # a parser nobody reaches
        self.owners[key] = owner
        parser = group.add_parser(name, help=help, description=help)
        parser.set_defaults(func=run)
        return parser

    def add(self, name: str, help: str, run: Callable[[argparse.Namespace], int]) -> argparse.ArgumentParser:
        return self._add(self._sub, name, name, help, run)

    def add_bench(self, name: str, help: str, run: Callable[[argparse.Namespace], int]) -> argparse.ArgumentParser:
        return self._add(self._bench, f"bench {name}", name, help, run)


def build_parser(host: Any = None) -> argparse.ArgumentParser:
    """The whole command line: the built-in groups, then every plugin's ``nkauto_add_commands``."""
    from nkauto import __version__

    parser = Parser(prog="nkauto", description="Behaviour-tree autonomy for a tethered micro-rover.")
    parser.add_argument("--version", action="version", version=f"nkauto {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log plugin warnings and details")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser, metavar="COMMAND")
    bench = sub.add_parser("bench", help="benchmarks (print tables; no pass/fail)")
    bench_sub = bench.add_subparsers(dest="bench", required=True, parser_class=Parser, metavar="BENCH")
    commands = CommandSet(sub, bench_sub)
    for name in BUILTIN_COMMAND_MODULES:
        importlib.import_module(name).add_commands(commands)
    if host is None:
        from nkauto.host import create_host

        host = create_host()
    host.pm.hook.nkauto_add_commands(commands=commands)
    return parser


def main(argv: Sequence[str] | None = None, host: Any = None) -> int:
    """Run one command; ``host`` (a :class:`~nkauto.host.PluginHost`) replaces the installed
    plugins' (for tests)."""
    try:
        parser = build_parser(host)
        args = parser.parse_args(argv)
    except UserError as err:
        print("\n".join(error_lines(err)), file=sys.stderr)
        return EXIT_USAGE
    logging.basicConfig(level=logging.INFO if args.verbose else logging.ERROR, format="%(name)s: %(message)s")
    try:
        return int(args.func(args))
    except UserError as err:
        print("\n".join(error_lines(err)), file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # e.g. `nkauto plugins | head`
        sys.stderr.close()
        return 0
    except OSError as err:
        if err.filename is None:   # not about a path the user gave: a real fault, shown whole
            raise
        # an output where nothing can be written (a missing or read-only folder, a file in the
        # way, a full disk) or an input that cannot be read: the path and the reason, one line
        print(one_line(f"{err.filename}: {err.strerror or err}"), file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
