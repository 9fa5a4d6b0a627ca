"""The files nkauto ships for missions to use by name from anywhere: ``include: [nkauto:standard]``
(the standard routine library and ISC strategy pool, ``standard.yaml``) and ``--faults
nkauto:catalogue`` (one fault of each kind, ``catalogue.yaml``)."""
from __future__ import annotations

from pathlib import Path

#: a file name that starts with this names a file shipped here: ``nkauto:NAME`` is ``NAME.yaml``
PREFIX = "nkauto:"
#: the folder of the shipped files (package data)
DIRECTORY = Path(__file__).resolve().parent


def names() -> list[str]:
    """The shipped files' names, as ``nkauto:NAME``."""
    return sorted(PREFIX + p.stem for p in DIRECTORY.glob("*.yaml"))


def is_packaged(entry: str) -> bool:
    """True when ``entry`` names a shipped file (``nkauto:NAME``), not a path."""
    return entry.startswith(PREFIX)


def packaged_path(entry: str) -> Path | None:
    """The shipped file ``entry`` (``nkauto:NAME``) names, or None when there is none of that name."""
    name = entry[len(PREFIX):]
    if not name or "/" in name or "\\" in name or name.startswith("."):
        return None
    path = DIRECTORY / f"{name}.yaml"
    return path if path.is_file() else None


def file_argument(value: str) -> str:
    """A command line's file argument: ``nkauto:NAME`` becomes the shipped file's path, anything
    else stays as given (argparse ``type=``; an unknown name is argparse's one-line error)."""
    if not is_packaged(value):
        return value
    path = packaged_path(value)
    if path is None:
        import argparse

        raise argparse.ArgumentTypeError(f"nkauto ships no file '{value}' (it ships {', '.join(names())})")
    return str(path)
