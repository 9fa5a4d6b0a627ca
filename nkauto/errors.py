"""User-facing errors: one clear line, with a file:line:col location where one applies.

Everything a user can get wrong (a mission file, a CLI argument, a missing file) raises a
subclass of :class:`UserError`; the CLI prints ``str(err)`` and exits with status 2.
"""
from __future__ import annotations

import difflib
from collections.abc import Iterable
from typing import NamedTuple


class Mark(NamedTuple):
    """A place in a text file; line and column are 1-based, as editors count them."""

    file: str
    line: int
    col: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}"


class UserError(Exception):
    """An error caused by user input; never shown with a traceback."""


#: the longest message the CLI prints (a value echoed from a file can be megabytes long)
MAX_MESSAGE = 600


def one_line(text: str, limit: int = MAX_MESSAGE) -> str:
    """``text`` as one printable line: line breaks and other control characters escaped (a YAML
    value with a newline or a NUL would otherwise split or garble the message), the middle of an
    overlong message cut (its location at the start and its reason at the end are kept)."""
    if not text.isprintable():
        text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
    if len(text) > limit:
        half = (limit - 5) // 2
        text = f"{text[:half]} ... {text[-half:]}"
    return text


class MissionError(UserError):
    """A problem in a mission file, located at ``mark`` when known."""

    def __init__(self, message: str, mark: Mark | None = None, hint: str | None = None):
        self.message = message
        self.mark = mark
        self.hint = hint
        super().__init__(str(self))

    def __str__(self) -> str:
        text = self.message if self.hint is None else f"{self.message} ({self.hint})"
        return text if self.mark is None else f"{self.mark}: {text}"


def did_you_mean(name: str, known: Iterable[str]) -> str | None:
    """A "did you mean 'x'?" hint when ``name`` is close to one of ``known``."""
    close = difflib.get_close_matches(str(name), [str(k) for k in known], n=1, cutoff=0.6)
    return f"did you mean '{close[0]}'?" if close else None
