"""Input checks of the MPC layer, run before anything is built or solved (ParameterError)."""

from __future__ import annotations

import numbers

import numpy as np

from drivelines.errors import ParameterError

__all__ = ["check_bounds", "check_horizon", "check_weight"]


def check_horizon(horizon: object, max_horizon: int, name: str = "horizon") -> int:
    """A horizon [steps] (or another count ``name``): a positive integer no larger than
    ``max_horizon``."""
    if isinstance(horizon, bool) or not isinstance(horizon, numbers.Integral):
        raise ParameterError(f"{name}: must be a positive integer number of steps, got {horizon!r}")
    horizon = int(horizon)
    if horizon < 1:
        raise ParameterError(f"{name}: must be >= 1 step, got {horizon}")
    if horizon > max_horizon:
        raise ParameterError(
            f"{name}: {horizon} steps is beyond the dense-QP budget of {max_horizon} steps"
        )
    return horizon


def check_weight(name: str, value: object):
    """A weight: a finite scalar >= 0, or a finite symmetric positive semidefinite matrix."""
    try:
        w = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: must be a number or a matrix, got {value!r}") from None
    if not np.all(np.isfinite(w)):
        raise ParameterError(f"{name}: must be finite, got {value!r}")
    if w.ndim == 0:
        if w < 0:
            raise ParameterError(f"{name}: must be >= 0, got {float(w):g}")
        return float(w)
    if w.ndim != 2 or w.shape[0] != w.shape[1]:
        raise ParameterError(f"{name}: a weight matrix must be square, got shape {w.shape}")
    if not np.allclose(w, w.T, rtol=1e-10, atol=1e-12):
        raise ParameterError(f"{name}: a weight matrix must be symmetric")
    lo = float(np.min(np.linalg.eigvalsh(w)))
    if lo < -1e-10 * max(1.0, float(np.max(np.abs(w)))):
        raise ParameterError(
            f"{name}: a weight matrix must be positive semidefinite (smallest eigenvalue {lo:g})"
        )
    return w


def check_bounds(name: str, lo: object, hi: object, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Bounds ``(lo, hi)`` broadcast to ``size``: no NaN, ``lo <= hi`` (``-inf``/``inf`` allowed)."""
    try:
        a = np.broadcast_to(np.asarray(lo, dtype=float), (size,)).copy()
        b = np.broadcast_to(np.asarray(hi, dtype=float), (size,)).copy()
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: bounds must be numbers (or {size} of them)") from None
    if np.any(np.isnan(a)) or np.any(np.isnan(b)):
        raise ParameterError(f"{name}: bounds must not be NaN, got ({lo!r}, {hi!r})")
    if np.any(a > b):
        raise ParameterError(f"{name}: lower bound above upper bound, got ({lo!r}, {hi!r})")
    return a, b
