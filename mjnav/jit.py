"""numba, when installed (the `fast` extra): `njit` compiles a loop, else returns it unchanged.

Without numba the same loops run as plain Python, deciding about 8 times slower (the ideal-world
circle_15: 398 against 52 us per robot and step, the `control_us_median` of `mjnav run`).
`AVAILABLE` says which runs; the tests run the compiled loops' Python source against the compiled
ones (`test_the_compiled_loops_command_exactly_what_their_python_source_does`).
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
