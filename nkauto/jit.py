"""Optional compiled hot loops: numba when it is there and not switched off, else nothing.

Why numba: a few of nkauto's inner loops (the passive fit's per-pixel model, the stereo
matcher's dynamic programme) are many small array passes, where numpy's per-call overhead and
not the arithmetic sets the time; a loop compiled by numba does the same arithmetic in one pass.
numba is a dependency that the README's commands install, but every compiled kernel keeps its
numpy twin: without numba (not installed, or ``NKAUTO_NUMBA=0`` in the environment) the numpy
code runs, and the tests check that the two agree.

:func:`kernel` compiles a function (nopython, cached on disk next to its module, so a new
process does not compile again) or returns None; :func:`enabled` says whether the compiled
kernels are to be used now, :func:`use_compiled` switches them for a block (benchmarks measure
both in one run).
"""
from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from typing import Any

_numba: Any
try:
    if os.environ.get("NKAUTO_NUMBA", "1").strip() in ("0", "off", "false", "no"):
        raise ImportError("NKAUTO_NUMBA=0")
    import numba as _numba
except ImportError:  # numba absent or switched off: the numpy code runs
    _numba = None

AVAILABLE = _numba is not None
_state = {"on": AVAILABLE}


def kernel(fn: Callable[..., Any]) -> Callable[..., Any] | None:
    """``fn`` compiled by numba (nopython, cached), or None when numba is absent or off."""
    if _numba is None:
        return None
    return _numba.njit(cache=True, nogil=True)(fn)


def enabled() -> bool:
    """Whether the compiled kernels run now."""
    return _state["on"]


@contextlib.contextmanager
def use_compiled(on: bool) -> Iterator[None]:
    """Run the block with the compiled kernels on or off (off always works; on needs numba)."""
    before = _state["on"]
    _state["on"] = bool(on) and AVAILABLE
    try:
        yield
    finally:
        _state["on"] = before
