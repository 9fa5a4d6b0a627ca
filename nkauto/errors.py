"""User-facing errors: one clear line, with a file:line:col location where one applies.

Everything a user can get wrong (a mission file, a CLI argument, a missing file) raises a
subclass of :class:`UserError`; the CLI prints ``str(err)`` and exits with status 2.
"""
from __future__ import annotations

import difflib
from collections.abc import Callable, Iterable
from typing import Any, NamedTuple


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


class MissionErrors(MissionError):
    """Several independent problems found in one pass (different keys, list items, routines),
    each located: ``str()`` is one line per problem, so one ``validate`` run lists them all.
    ``mark``, ``message`` and ``hint`` are the first problem's."""

    #: at most this many problems are listed; the rest are counted
    LIMIT = 50
    errors: list[MissionError]

    def __init__(self, errors: Iterable[MissionError]):
        flat: list[MissionError] = []
        for err in errors:
            flat.extend(err.errors if isinstance(err, MissionErrors) else [err])
        self.errors = flat
        first = flat[0]
        super().__init__(first.message, first.mark, first.hint)

    def __str__(self) -> str:
        lines = [MissionError.__str__(e) for e in self.errors[:self.LIMIT]]
        if len(self.errors) > self.LIMIT:
            lines.append(f"... and {len(self.errors) - self.LIMIT} more problems")
        return "\n".join(lines)


def error_lines(err: UserError) -> list[str]:
    """What the CLI prints for ``err``: one line each (:func:`one_line`), one per problem of a
    :class:`MissionErrors`."""
    if isinstance(err, MissionErrors):
        return [one_line(line) for line in str(err).split("\n")]
    return [one_line(str(err))]


def raise_collected(errors: list[MissionError]) -> None:
    """Raise the problems collected in ``errors``, if any: the one itself, or all together."""
    if len(errors) == 1:
        raise errors[0]
    if errors:
        raise MissionErrors(errors)


class Collected:
    """Problems collected while checking independent parts: ``run(f, ...)`` calls ``f`` and
    keeps a :class:`MissionError` it raises (once per distinct text); ``raise_any()`` raises
    them all at the end."""

    def __init__(self) -> None:
        self.errors: list[MissionError] = []

    def run(self, function: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        try:
            return function(*args, **kwargs)
        except MissionError as err:
            seen = {str(e) for e in self.errors}
            self.errors.extend(e for e in (err.errors if isinstance(err, MissionErrors) else [err])
                               if str(e) not in seen)
            return None

    def raise_any(self) -> None:
        raise_collected(self.errors)


def did_you_mean(name: str, known: Iterable[str]) -> str | None:
    """A "did you mean 'x'?" hint when ``name`` is close to one of ``known``."""
    close = difflib.get_close_matches(str(name), [str(k) for k in known], n=1, cutoff=0.6)
    return f"did you mean '{close[0]}'?" if close else None
