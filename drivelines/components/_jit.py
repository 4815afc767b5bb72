"""numba decorators that fall back to plain Python when numba is absent.

The physical steps (battery, APU rules, strategy costs) are written once as scalar functions
decorated with :func:`njit`; the compiled loops call them directly and the numpy code calls them
through the array loops next to them. numba belongs to the ``ems`` extra: without it the same
functions run as Python (same numbers, slower), so ``drivelines`` keeps working.
"""

from __future__ import annotations

from typing import Any, Callable

try:
    from numba import njit as _numba_njit
    from numba import prange
    AVAILABLE = True
except ImportError:  # pragma: no cover - exercised when numba is absent
    AVAILABLE = False
    prange = range

__all__ = ["AVAILABLE", "njit", "prange"]


def njit(*args: Any, **kwargs: Any) -> Callable:
    """``numba.njit`` when numba is installed, else the undecorated function."""
    if AVAILABLE:
        return _numba_njit(*args, **kwargs)
    if args and callable(args[0]):
        return args[0]
    return lambda f: f
