"""The DP problem on state grids, its solution, and the grid interpolation both backends share.

:class:`DPProblem` (grids, controls, stage model, final bounds), :class:`DPSolution` (the
forward-pass trajectories), the multilinear interpolation on the grids and the
nearest-feasible extension of the cost-to-go (the numpy reference of what the kernels of
:mod:`ems.dp._kernels` fuse), and the choice of backend. The solver is :func:`ems.dp.grid.solve`.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from drivelines.errors import ParameterError

#: Level-set values at or below this count as feasible (grid units).
_FEASIBLE = 1e-6
#: Level-set value of states from which no control is admissible at all.
_UNREACHABLE = 1e9
#: The model: (states tuple, controls tuple, k) -> (next states tuple, stage cost, infeasible).
StageModel = Callable[[tuple, tuple, int], tuple[tuple, np.ndarray, np.ndarray]]


@dataclass
class DPProblem:
    """A finite-horizon optimal control problem on grids.

    Parameters
    ----------
    state_grids : sequence of 1-D arrays
        Grid of each state (strictly increasing).
    control_grids : sequence of 1-D arrays
        Candidate values of each control; the candidates are their Cartesian product.
    n_steps : int
        Number of stages N.
    model : callable
        ``model(x, u, k) -> (x_next, cost, infeasible)`` vectorised by broadcasting, see module
        docstring. ``cost`` is the stage cost, ``infeasible`` a boolean array (every output
        broadcastable to ``(n_controls,) + grid_shape``). A next state outside its grid, or NaN,
        and a non-finite cost make the control infeasible. The forward pass calls the model
        at one state: arrays shaped ``(n_controls, 1, ..., 1)``.
    final_bounds : sequence of (lo, hi) or None
        Hard bounds on each state at k = N (None: free).
    discrete : sequence of bool, optional
        States whose next values lie on their grid (indexed instead of interpolated).
    state_names, control_names : sequence of str, optional
    """

    state_grids: Sequence[np.ndarray]
    control_grids: Sequence[np.ndarray]
    n_steps: int
    model: StageModel
    final_bounds: Sequence[tuple[float, float] | None]
    discrete: Sequence[bool] | None = None
    state_names: Sequence[str] | None = None
    control_names: Sequence[str] | None = None

    def __post_init__(self):
        self.state_grids = [np.asarray(g, float) for g in self.state_grids]
        self.control_grids = [np.asarray(g, float) for g in self.control_grids]
        n = len(self.state_grids)
        for k, g in enumerate(self.state_grids):
            if g.ndim != 1 or g.size < 2 or np.any(np.diff(g) <= 0) or not np.all(np.isfinite(g)):
                raise ParameterError(
                    f"DP state grid {k}: must be 1-D, finite, strictly "
                    f"increasing with at least 2 points"
                )
        for k, g in enumerate(self.control_grids):
            if g.ndim != 1 or g.size < 1 or not np.all(np.isfinite(g)):
                raise ParameterError(f"DP control grid {k}: must be a non-empty finite 1-D array")
        if len(self.final_bounds) != n:
            raise ParameterError(
                f"DP: final_bounds needs one entry per state ({n}), got {len(self.final_bounds)}"
            )
        if not isinstance(self.n_steps, (int, np.integer)) or self.n_steps < 1:
            raise ParameterError(f"DP: n_steps must be a positive integer, got {self.n_steps!r}")
        for k, (g, b) in enumerate(zip(self.state_grids, self.final_bounds)):
            if b is None:
                continue
            lo, hi = b
            if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
                raise ParameterError(
                    f"DP: final bounds of state {k} must be finite with "
                    f"lo <= hi, got ({lo!r}, {hi!r})"
                )
            if not np.any((g >= lo - 1e-12 * abs(lo)) & (g <= hi + 1e-12 * abs(hi))):
                raise ParameterError(
                    f"DP: the final window [{lo:g}, {hi:g}] of state {k} contains no grid node "
                    f"(grid step {np.min(np.diff(g)):g}); refine the grid or widen the window"
                )
        self.discrete = list(self.discrete) if self.discrete is not None else [False] * n
        self.state_names = list(self.state_names or [f"x{k}" for k in range(n)])
        self.control_names = list(
            self.control_names or [f"u{k}" for k in range(len(self.control_grids))]
        )

    @property
    def grid_shape(self) -> tuple[int, ...]:
        return tuple(g.size for g in self.state_grids)

    @property
    def n_controls(self) -> int:
        return int(np.prod([g.size for g in self.control_grids]))


@dataclass
class DPSolution:
    """Optimal trajectories from the forward pass.

    Attributes
    ----------
    states : ndarray, shape (N + 1, n_states)
    controls : ndarray, shape (N, n_controls_dims)
    stage_cost : ndarray, shape (N,)
    total_cost : float
    cost_to_go0 : float
        ``J_0`` interpolated at the initial state (equals total_cost up to interpolation).
    evaluations : int
        Number of state-control model evaluations in the backward pass.
    segments : int
        1 when every stage's tables were kept in memory; otherwise the number of segments
        they were recomputed in (``max_table_bytes`` of :func:`solve`; twice the work).
    """

    states: np.ndarray
    controls: np.ndarray
    stage_cost: np.ndarray
    total_cost: float
    cost_to_go0: float
    evaluations: int
    state_names: list[str] = field(default_factory=list)
    control_names: list[str] = field(default_factory=list)
    segments: int = 1


@dataclass
class _Located:
    """Points located on the grid: flat index of the lower corner, per-axis weights, outside."""

    base: np.ndarray
    corners: list[tuple[int, np.ndarray]]  # (flat stride, weight of the upper node)
    outside: np.ndarray


class _GridInterpolator:
    """Multilinear interpolation on the problem's grids, vectorised with flat indexing."""

    def __init__(self, grids, discrete):
        self.grids = grids
        self.discrete = discrete
        self.shape = tuple(g.size for g in grids)
        self.strides = [int(np.prod(self.shape[k + 1 :])) for k in range(len(grids))]
        self.uniform = [
            bool(np.allclose(np.diff(g), g[1] - g[0], rtol=1e-9, atol=0)) for g in grids
        ]

    def locate(self, values: Sequence[np.ndarray], shape: tuple[int, ...] = ()) -> _Located:
        """Locate points (broadcast together and with ``shape``); NaN counts as outside."""
        base, corners, outside = 0, [], False
        for k, (g, v) in enumerate(zip(self.grids, values)):
            n = g.size
            if self.uniform[k]:
                pos = (v - g[0]) * (1.0 / (g[1] - g[0]))
            else:
                idx = np.clip(np.searchsorted(g, v, side="right") - 1, 0, n - 2)
                pos = idx + (v - g[idx]) / (g[idx + 1] - g[idx])
            outside = outside | ~((pos >= -1e-9) & (pos <= n - 1 + 1e-9))
            # fmin/fmax (not clip) so that NaN lands on a valid node; it is outside anyway
            if self.discrete[k]:
                i = np.fmax(np.fmin(np.rint(pos), n - 1.0), 0.0).astype(np.intp)
            else:
                pos = np.fmax(np.fmin(pos, n - 1.0), 0.0)
                i = np.minimum(pos.astype(np.intp), n - 2)
                corners.append((self.strides[k], pos - i))
            base = base + i * self.strides[k]
        shape = np.broadcast_shapes(
            shape, np.shape(base), *(np.shape(w) for _, w in corners), np.shape(outside)
        )
        return _Located(np.broadcast_to(base, shape), corners, np.broadcast_to(outside, shape))

    def interpolate(self, table: np.ndarray, loc: _Located) -> np.ndarray:
        """Interpolate a grid-shaped ``table`` at located points."""
        flat = table.reshape(-1)
        if len(loc.corners) == 1:  # the common case: one continuous axis
            stride, w = loc.corners[0]
            lo = flat.take(loc.base)
            return lo + w * (flat.take(loc.base + stride) - lo)
        result: Any = 0.0  # an array from the first corner on
        for corner in itertools.product((0, 1), repeat=len(loc.corners)):
            offset, weight = 0, cast(Any, 1.0)  # an array once multiplied by a weight
            for c, (stride, w) in zip(corner, loc.corners):
                offset += c * stride
                weight = weight * (w if c else 1.0 - w)
            result = result + weight * flat.take(loc.base + offset)
        return result


def _extend_from_feasible(J: np.ndarray, feasible: np.ndarray, axes: Sequence[int]) -> np.ndarray:
    """Give infeasible nodes the value of the nearest feasible node along each interpolated axis.

    Only interpolated (continuous) axes mix neighbouring values, so only they need it; nodes with
    no feasible node along an axis keep their value (they are never used as feasible). Along
    each axis in turn, ties go to the lower index; the next axis sees the extended mask.
    """
    src = _extension_map(feasible, axes)
    return J if src is None else J.reshape(-1).take(src).reshape(J.shape)


def _extension_map(feasible: np.ndarray, axes: Sequence[int]) -> np.ndarray | None:
    """Flat source node of every node for :func:`_extend_from_feasible` (None: identity)."""
    if feasible.all() or not feasible.any():
        return None
    src_flat = np.arange(feasible.size).reshape(feasible.shape)
    for ax in axes:
        n = feasible.shape[ax]
        shape = [1] * feasible.ndim
        shape[ax] = n
        ar = np.arange(n).reshape(shape)
        last = np.maximum.accumulate(np.where(feasible, ar, -1), axis=ax)
        nxt = np.flip(
            np.minimum.accumulate(np.flip(np.where(feasible, ar, n), axis=ax), axis=ax), axis=ax
        )
        use_last = (last >= 0) & ((nxt >= n) | (ar - last <= nxt - ar))
        src = np.where(use_last, last, np.where(nxt < n, nxt, ar))
        src_flat = np.take_along_axis(src_flat, src, axis=ax)
        feasible = np.take_along_axis(feasible, src, axis=ax)
    return src_flat.reshape(-1)


#: Backends of :func:`solve`.
BACKENDS = ("auto", "numpy", "numba")


@functools.cache
def numba_available() -> bool:
    """Whether the compiled backend can be used (the ``numba`` package imports)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def _resolve_backend(backend: str) -> str:
    if backend not in BACKENDS:
        raise ParameterError(f"DP: backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "auto":
        return "numba" if numba_available() else "numpy"
    if backend == "numba" and not numba_available():
        raise ParameterError(
            "DP: backend 'numba' needs the numba package "
            "(pip install 'drivelines-ems[ems]'), or use backend='numpy'"
        )
    return backend


__all__ = ["StageModel", "DPProblem", "DPSolution", "BACKENDS", "numba_available"]
