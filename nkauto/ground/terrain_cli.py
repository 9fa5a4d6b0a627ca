"""Command-line entry points of this part (registered by nkauto.cli through COMMAND_MODULES)."""
from __future__ import annotations


def register(subparsers, bench_subparsers, parser_class) -> None:
    """Add this part's subcommands (none yet)."""
