"""numba, when installed (the `fast` extra): `njit` compiles a loop, else returns it unchanged.

Each compiled loop in mjnav has a numpy counterpart that runs without numba; `AVAILABLE` says
which one runs, and the tests check that the two agree.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

numba: Any
try:
    import numba
except ImportError:  # pragma: no cover - numba is an optional speed-up
    numba = None

AVAILABLE = numba is not None

F = TypeVar("F", bound=Callable[..., Any])


def njit(function: F) -> F:
    """`function` compiled (cached on disk, without the GIL) when numba is installed."""
    if numba is None:  # pragma: no cover
        return function
    compiled: F = numba.njit(cache=True, nogil=True)(function)
    return compiled
