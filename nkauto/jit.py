"""Optional compiled hot loops: numba when it is installed and not switched off, else nothing.

Why numba: a few of nkauto's inner loops (the passive fit's per-pixel model, the stereo
matcher's dynamic programme) are many small array passes, where numpy's per-call overhead and
not the arithmetic sets the time; a loop compiled by numba does the same arithmetic in one pass.
numba is a dependency that the README's commands install, but every compiled kernel keeps its
numpy twin: without numba (not installed, or ``NKAUTO_NUMBA=0`` in the environment) the numpy
code runs, and the tests check that the two agree.

:func:`kernel` wraps a function to be compiled (nopython, cached on disk next to its module, so
a new process loads it instead of compiling) or returns None; numba itself is imported at the
first call of a kernel, so commands that never run one do not pay its import (~0.4 s).
:func:`enabled` says whether the compiled kernels are to be used now, :func:`use_compiled`
switches them for a block (benchmarks measure both in one run).
"""
from __future__ import annotations

import contextlib
import importlib.util
import os
import warnings
from collections.abc import Callable, Iterator
from typing import Any

_OFF = os.environ.get("NKAUTO_NUMBA", "1").strip().lower() in ("0", "off", "false", "no")
AVAILABLE = not _OFF and importlib.util.find_spec("numba") is not None
_state = {"on": AVAILABLE}


class KernelError(RuntimeError):
    """numba could not compile this kernel: it raises this from then on (one warning says why), and
    its caller runs the numpy twin. Other kernels are not affected."""


class _Kernel:
    """A function compiled by numba at its first call (for each new combination of argument types)."""

    def __init__(self, fn: Callable[..., Any]):
        self.fn = fn
        self._compiled: Any = None
        self.broken = False  # numba failed on it once: it raises KernelError from then on
        self.__doc__ = fn.__doc__

    def __call__(self, *args: Any) -> Any:
        if self.broken:
            raise KernelError(f"{self.fn.__name__} did not compile")
        if self._compiled is None:
            import numba

            try:
                self._compiled = numba.njit(cache=True, nogil=True)(self.fn)
            except RuntimeError:  # no file to cache next to (a notebook, exec'd code): compile every process
                self._compiled = numba.njit(cache=False, nogil=True)(self.fn)
        try:
            return self._compiled(*args)
        except Exception as exc:
            import numba

            if not isinstance(exc, numba.core.errors.NumbaError):
                raise  # the kernel's own error (an index out of range...): as the numpy code would
            self.broken = True
            warnings.warn(f"nkauto: numba could not compile {self.fn.__name__} ({type(exc).__name__}); "
                          "its numpy twin runs from now on", RuntimeWarning, stacklevel=2)
            raise KernelError(str(exc)) from exc


def kernel(fn: Callable[..., Any]) -> Callable[..., Any] | None:
    """``fn`` to be compiled by numba (nopython, cached) at its first call, or None when numba
    is absent or off. ``fn`` may use loops, arithmetic and the numpy functions numba supports; it
    cannot call other Python functions (kernels included: write helpers inline). The kernel runs
    compiled whenever it is called: :func:`enabled` is the caller's switch, not the kernel's."""
    return _Kernel(fn) if AVAILABLE else None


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
