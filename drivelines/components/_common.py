"""Shared helpers for component models: validation, unit constants, table interpolation.

Private module; the public API is re-exported by :mod:`drivelines.components`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from drivelines.errors import ParameterError
from drivelines.units import J_PER_KWH, RADPS_TO_RPM, RPM_TO_RADPS  # noqa: F401  (re-exported)


def as_float(
    where: str,
    name: str,
    value: object,
    *,
    positive: bool = False,
    nonnegative: bool = False,
    finite: bool = True,
) -> float:
    """Validate a scalar and return it as ``float`` (raises :class:`ParameterError`)."""
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ParameterError(f"{where}: {name} must be a number, got {value!r}") from None
    if finite and not np.isfinite(v):
        raise ParameterError(f"{where}: {name} must be finite, got {v}")
    if positive and not v > 0.0:
        raise ParameterError(f"{where}: {name} must be > 0, got {v:g}")
    if nonnegative and not v >= 0.0:
        raise ParameterError(f"{where}: {name} must be >= 0, got {v:g}")
    return v


def as_axis(where: str, name: str, values: ArrayLike, *, min_size: int = 2) -> NDArray[np.float64]:
    """Validate a strictly increasing, finite 1-D breakpoint vector."""
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1 or arr.size < min_size:
        raise ParameterError(
            f"{where}: {name} must be a 1-D array with >= {min_size} points, got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{where}: {name} must be finite, got NaN or inf")
    if np.any(np.diff(arr) <= 0.0):
        i = int(np.argmax(np.diff(arr) <= 0.0))
        raise ParameterError(
            f"{where}: {name} must be strictly increasing, got "
            f"{arr[i]:g} then {arr[i + 1]:g} at index {i + 1}"
        )
    return arr


def as_table(
    where: str, name: str, values: ArrayLike, shape: tuple[int, ...]
) -> NDArray[np.float64]:
    """Validate a finite table of the given shape."""
    arr = np.asarray(values, dtype=float)
    if arr.shape != shape:
        raise ParameterError(
            f"{where}: {name} must have shape {shape} (axes lengths), got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{where}: {name} must be finite, got NaN or inf")
    return arr


def interp1(x: ArrayLike, xp: NDArray[np.float64], fp: NDArray[np.float64]) -> NDArray[np.float64]:
    """Piecewise-linear interpolation, clamped to the end values outside ``xp``."""
    return np.interp(np.asarray(x, dtype=float), xp, fp)


def bilinear(
    x: ArrayLike,
    y: ArrayLike,
    xp: NDArray[np.float64],
    yp: NDArray[np.float64],
    table: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Vectorised bilinear interpolation on a rectilinear grid, clamped at the edges.

    Parameters
    ----------
    x, y : array_like
        Query coordinates (broadcast against each other).
    xp, yp : numpy.ndarray
        Strictly increasing breakpoints (nx,), (ny,).
    table : numpy.ndarray
        Values, shape (nx, ny).

    Returns
    -------
    numpy.ndarray
        Interpolated values with the broadcast shape of ``x`` and ``y``. Queries outside the
        grid take the value on the nearest edge (no extrapolation).
    """
    x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    xc = np.clip(x, xp[0], xp[-1])
    yc = np.clip(y, yp[0], yp[-1])
    i = np.clip(np.searchsorted(xp, xc, side="right") - 1, 0, xp.size - 2)
    j = np.clip(np.searchsorted(yp, yc, side="right") - 1, 0, yp.size - 2)
    tx = (xc - xp[i]) / (xp[i + 1] - xp[i])
    ty = (yc - yp[j]) / (yp[j + 1] - yp[j])
    f00 = table[i, j]
    f10 = table[i + 1, j]
    f01 = table[i, j + 1]
    f11 = table[i + 1, j + 1]
    return f00 * (1 - tx) * (1 - ty) + f10 * tx * (1 - ty) + f01 * (1 - tx) * ty + f11 * tx * ty
