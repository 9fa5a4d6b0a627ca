"""The files nkauto ships for missions to use by name from anywhere: ``include: [nkauto:standard]``
(the standard routine library and ISC strategy pool, ``standard.yaml``) and ``--faults
nkauto:catalogue`` (one fault of each kind, ``catalogue.yaml``)."""
from __future__ import annotations

from pathlib import Path

#: a file name that starts with this names a file shipped here: ``nkauto:NAME`` is ``NAME.yaml``
PREFIX = "nkauto:"
#: the folder of the shipped files (package data)
DIRECTORY = Path(__file__).resolve().parent


#: what each shipped file is: a routine library (``include:``) or a fault file (``--faults``)
KINDS = {"standard": "library", "catalogue": "faults"}


def names(kind: str | None = None) -> list[str]:
    """The shipped files' names, as ``nkauto:NAME`` (of one ``kind``: "library" or "faults")."""
    return sorted(PREFIX + p.stem for p in DIRECTORY.glob("*.yaml") if kind is None or KINDS.get(p.stem) == kind)


def kind_of(entry: str) -> str | None:
    """"library" or "faults" for a shipped file's name, None for any other."""
    return KINDS.get(entry[len(PREFIX):]) if is_packaged(entry) else None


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


def file_argument(value: str, kind: str | None = None) -> str:
    """A command line's file argument: ``nkauto:NAME`` becomes the shipped file's path, anything
    else stays as given (argparse ``type=``; an unknown name, or one of another ``kind``, is
    argparse's one-line error)."""
    if not is_packaged(value):
        return value
    import argparse

    path = packaged_path(value)
    if path is None:
        raise argparse.ArgumentTypeError(f"nkauto ships no file '{value}' (it ships {', '.join(names(kind))})")
    if kind is not None and kind_of(value) != kind:
        raise argparse.ArgumentTypeError(f"'{value}' is a {describe(kind_of(value))}, not a {describe(kind)} "
                                         f"(nkauto ships {', '.join(names(kind))})")
    return str(path)


def fault_file_argument(value: str) -> str:
    """:func:`file_argument` for ``--faults``: only a shipped fault file."""
    return file_argument(value, "faults")


def describe(kind: str | None) -> str:
    return {"library": "routine library (for include:)", "faults": "fault file (for --faults)"}.get(kind or "",
                                                                                                   "file")
