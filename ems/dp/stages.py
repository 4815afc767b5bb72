"""The backward DP stage, stage by stage, in its two backends (same floating-point operations).

:class:`_NumpyStages` is the vectorised reference; :class:`_KernelStages` describes the model's
outputs in place (addresses and element strides, :func:`_strided`) and runs the numba kernels
of :mod:`ems.dp._kernels` on the kernel layout (:class:`_KernelGrid`). Both offer
``prepare(k)`` (evaluate the model), ``run(k, item, J_row, L_row)`` (compute the stage and
write its float32 tables), ``state()`` / ``restore(state)`` (checkpoints).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from drivelines.errors import ParameterError
from ems.dp.problem import _FEASIBLE, _UNREACHABLE, DPProblem, _extension_map, _GridInterpolator


def _mesh(problem: DPProblem) -> tuple[np.ndarray, ...]:
    # the control axis leads so the minimum over controls runs over contiguous slabs
    n = len(problem.state_grids)
    return tuple(
        g.reshape((1,) * (k + 1) + (-1,) + (1,) * (n - k - 1))
        for k, g in enumerate(problem.state_grids)
    )


class _NumpyStages:
    """The vectorised reference backward pass, stage by stage (the interface of
    :class:`_KernelStages`): :meth:`prepare` evaluates the model, :meth:`run` computes the
    stage from the next stage's level set ``L`` and cost-to-go ``J`` (float64, grid order)."""

    def __init__(self, problem, L, interp):
        shape = problem.grid_shape
        n = len(shape)
        self.problem = problem
        self.interp = interp
        self.size = int(np.prod(shape))
        self.shape = shape
        self.mesh = _mesh(problem)
        self.ctrl = _control_arrays(problem, n)
        self.full_shape = (problem.n_controls,) + shape
        self.continuous_axes = [k for k in range(n) if not problem.discrete[k]]
        self.L = np.asarray(L, float)
        self.J = np.zeros(shape)
        self.feasible = np.empty(shape, bool)
        self.previous, self.src = None, None  # extension map, reused while feasibility stays

    def state(self):
        return self.L.copy(), self.J.copy()

    def restore(self, state) -> None:
        self.L, self.J = state[0].copy(), state[1].copy()
        self.previous, self.src = None, None

    def prepare(self, k: int):
        return _evaluate(self.problem, self.mesh, self.ctrl, k)

    def run(self, k: int, item, J_row: np.ndarray, L_row: np.ndarray) -> None:
        x_next, cost, infeasible = item
        interp, shape, full_shape = self.interp, self.shape, self.full_shape
        L, J = self.L, self.J
        loc = interp.locate(x_next, full_shape)
        bad = np.broadcast_to(infeasible | loc.outside, full_shape)
        L_next = interp.interpolate(L, loc)
        L_next[bad] = np.inf
        np.less_equal(L, _FEASIBLE, out=self.feasible)
        if self.previous is None or not np.array_equal(self.feasible, self.previous):
            self.src = _extension_map(self.feasible, self.continuous_axes)
            self.previous = self.feasible.copy()
        J_ext = J if self.src is None else J.reshape(-1).take(self.src).reshape(shape)
        total = interp.interpolate(J_ext, loc)
        total += cost
        np.copyto(total, np.inf, where=L_next > _FEASIBLE)
        J = _min_over_controls(total)
        L = _min_over_controls(L_next)
        np.minimum(L, _UNREACHABLE, out=L)
        # no feasible control: a large finite level keeps the interpolation NaN-free
        unreachable = ~np.isfinite(J)
        np.minimum(L, 0.0, out=L, where=~unreachable)
        J[unreachable] = 0.0
        self.L, self.J = L, J
        J_row[:] = J.reshape(-1)
        L_row[:] = L.reshape(-1)


def _sweep_axis(problem: DPProblem) -> int:
    """The axis the numba kernel sweeps in lines: the interpolated axis if it is alone (the
    nearest-feasible extension then runs along the same lines), else the longest."""
    shape = problem.grid_shape
    assert problem.discrete is not None  # filled in by DPProblem.__post_init__
    continuous = [a for a in range(len(shape)) if not problem.discrete[a]]
    if len(continuous) == 1:
        return continuous[0]
    return max(range(len(shape)), key=lambda a: (shape[a], a))


class _KernelGrid:
    """The grid description the numba kernels take (see :mod:`ems.dp._kernels`).

    The kernels keep their tables in a *layout* where the sweep axis is last (contiguous), so
    that a line of the sweep is a contiguous run: ``tstride`` are the flat strides of the grid
    axes in that layout, ``layout_shape`` its shape (the grid shape with the sweep axis moved
    last).
    """

    def __init__(self, interp: _GridInterpolator, sweep: int):
        grids = interp.grids
        n = len(grids)
        self.shape = interp.shape
        self.sweep = sweep
        self.order = [a for a in range(n) if a != sweep] + [sweep]
        self.layout_shape = tuple(self.shape[a] for a in self.order)
        self.size = int(np.prod(self.shape))
        self.gsize = np.array([g.size for g in grids], np.int64)
        self.uniform = np.array(interp.uniform, bool)
        self.discrete = np.array(interp.discrete, bool)
        self.g0 = np.array([g[0] for g in grids], float)
        self.inv_h = np.array([1.0 / (g[1] - g[0]) for g in grids], float)
        self.gpts = np.concatenate(grids).astype(float)
        self.goff = np.concatenate([[0], np.cumsum(self.gsize)[:-1]]).astype(np.int64)
        tstride = np.empty(n, np.int64)
        step = 1
        for a in reversed(self.order):
            tstride[a] = step
            step *= self.shape[a]
        self.tstride = tstride

    def to_layout(self, table: np.ndarray) -> np.ndarray:
        """A grid-shaped table as a flat array in the kernel layout (a copy)."""
        return np.ascontiguousarray(np.transpose(table, self.order)).reshape(-1)

    def line_split(self, axis: int) -> tuple[int, int, int]:
        """``(outer, n, inner)`` of the lines along ``axis`` in the kernel layout."""
        k = self.order.index(axis)
        ls = self.layout_shape
        return int(np.prod(ls[:k])), ls[k], int(np.prod(ls[k + 1 :]))

    def args(self) -> tuple:
        return (
            self.gsize,
            self.uniform,
            self.discrete,
            self.g0,
            self.inv_h,
            self.gpts,
            self.goff,
            self.tstride,
        )


def _strided(a: np.ndarray, full_shape: tuple[int, ...], what: str):
    """``(array, address, span, strides)`` of a model output for the kernels.

    The kernels read the output in place from ``address``: ``span`` elements of its memory and
    element strides over ``full_shape`` (0 along broadcast axes, left-padded with unit axes).
    Views are not copied: a broadcast output of shape ``(nu, 1, n1)``, a ``broadcast_to`` view
    or a transposed array is read as it is; only arrays with negative or unaligned strides are
    copied first. ``array`` is what must stay alive while the kernel runs.
    """
    key = (a.shape, a.strides, a.itemsize, full_shape)
    layout = _LAYOUTS.get(key)
    if layout is None:
        layout = _LAYOUTS[key] = _layout(a, full_shape, what)
    strides, span = layout
    if strides is None:
        return _strided(np.ascontiguousarray(a), full_shape, what)
    return a, a.__array_interface__["data"][0], span, strides


#: (shape, strides, itemsize, full shape) of model outputs -> (element strides, span)
_LAYOUTS: dict = {}


def _layout(a, full_shape, what):
    if a.ndim > len(full_shape) or any(
        m != 1 and m != f for m, f in zip(a.shape[::-1], full_shape[::-1])
    ):
        raise ParameterError(
            f"DP model: {what} has shape {a.shape}, which does not broadcast "
            f"to (n_controls,) + grid_shape = {full_shape}"
        )
    if len(_LAYOUTS) > 256:
        _LAYOUTS.clear()
    item = a.itemsize
    if any(st < 0 or st % item for st in a.strides):
        return None, 0  # copy it first
    pad = len(full_shape) - a.ndim
    strides = [0] * pad + [st // item if m > 1 else 0 for st, m in zip(a.strides, a.shape)]
    span = 1 + sum((m - 1) * st for m, st in zip(a.shape, strides[pad:]))
    return strides, span


#: Stages with fewer state-control evaluations than this run their kernel on one thread, the
#: larger ones on the threads numba is set to (``numba.set_num_threads``); 0: always parallel.
#: A parallel region per stage costs a worker wake-up, measured at 0.1-0.3 ms on a 2-vCPU
#: virtual machine, which is what a second thread saves on a stage of 1e5-3e5 evaluations
#: (one thread: about 5 ns each); the thesis configuration (78 000 per stage) ran faster on
#: one thread there (0.8 s against 0.95-1.1 s on two).
PARALLEL_MIN_EVALUATIONS = 1 << 20


@dataclass
class _StageInput:
    """One stage's model outputs as the kernels read them (the arrays stay referenced)."""

    ptrs: np.ndarray
    spans: np.ndarray
    strides: np.ndarray
    arrays: list


class _KernelStages:
    """The numba backward pass, stage by stage: :meth:`prepare` evaluates the model and
    describes its outputs, :meth:`run` runs the kernels of the stage (in stage order)."""

    def __init__(self, problem, L, grid, kernels):
        import numba

        self.problem = problem
        self.kernels = kernels
        shape = problem.grid_shape
        n = self.n = len(shape)
        P = grid.size
        self.full_shape = (problem.n_controls,) + shape
        self.mesh = _mesh(problem)
        self.ctrl = _control_arrays(problem, n)
        self.threads = numba.get_num_threads()
        self.continuous = [a for a in range(n) if not problem.discrete[a]]
        self.sweep = grid.sweep
        self.fused_extension = len(self.continuous) == 1  # the sweep runs along that axis
        # work items of whole lines: one line each when they are few (balanced threads),
        # else blocks of lines; handed out dynamically (parallel chunk size 1), so that a
        # thread slowed down by other load on the machine takes fewer of them
        n_lines = P // shape[self.sweep]
        self.chunks = n_lines if n_lines <= 64 else min(n_lines, 16 * self.threads)
        self.gargs = grid.args()
        # separate extension along each continuous axis, in grid order
        self.lines = (
            [grid.line_split(a) for a in self.continuous] if len(self.continuous) > 1 else []
        )
        self.size = P
        self.L = grid.to_layout(L)
        self.L_new = np.empty(P)
        self.J_new = np.empty(P)
        self.J_ext = np.zeros(P)  # J_N = 0 everywhere, its own extension
        self.J_ext_new = np.empty(P)
        self.feasible = np.empty(P, bool)
        self.bufs = [(np.empty(P), np.empty(P, bool)), (np.empty(P), np.empty(P, bool))]
        self.names = [f"next state {nm}" for nm in problem.state_names] + ["cost", "infeasible"]

    def prepare(self, k: int) -> _StageInput:
        n = self.n
        x_next, cost, infeasible = self.problem.model(self.mesh, self.ctrl, k)
        if len(x_next) != n:
            raise ParameterError(f"DP model: returned {len(x_next)} next states, expected {n}")
        outputs = [self._sweep_contiguous(np.asarray(v, float)) for v in x_next]
        outputs += [
            self._sweep_contiguous(np.asarray(cost, float)),
            self._sweep_contiguous(np.asarray(infeasible, bool)),
        ]
        ptrs = np.empty(n + 2, np.int64)
        spans = np.empty(n + 2, np.int64)
        strides = np.empty((n + 2, n + 1), np.int64)
        arrays = []
        for q, v in enumerate(outputs):
            arr, ptrs[q], spans[q], strides[q] = _strided(v, self.full_shape, self.names[q])
            arrays.append(arr)
        return _StageInput(ptrs, spans, strides, arrays)

    def _sweep_contiguous(self, a: np.ndarray) -> np.ndarray:
        """``a``, or a copy of it whose sweep axis is contiguous when it varies along that axis
        with a larger stride: the kernels read along the sweep, and a strided read there costs
        more than the copy (which, with ``overlap``, runs on the model's thread)."""
        axis = self.sweep + 1 - (len(self.full_shape) - a.ndim)
        if axis < 0 or a.shape[axis] == 1 or a.strides[axis] in (0, a.itemsize):
            return a
        return np.moveaxis(np.ascontiguousarray(np.moveaxis(a, axis, -1)), -1, axis)

    def state(self):
        """The stage state the next (earlier) stage starts from: level set and extended
        cost-to-go, float64, kernel layout (copies)."""
        return self.L.copy(), self.J_ext.copy()

    def restore(self, state) -> None:
        self.L[:], self.J_ext[:] = state

    def run(self, k: int, item: _StageInput, J_row: np.ndarray, L_row: np.ndarray) -> None:
        self.kernels.backward_step(
            item.ptrs,
            item.spans,
            item.strides,
            self.problem.n_controls,
            *self.gargs,
            self.L,
            self.J_ext,
            self.L_new,
            self.J_new,
            self.J_ext_new,
            L_row,
            J_row,
            self.sweep,
            self.fused_extension,
            self.chunks,
        )
        self.L, self.L_new = self.L_new, self.L
        if self.fused_extension:
            self.J_ext, self.J_ext_new = self.J_ext_new, self.J_ext
        elif not self.continuous:
            self.J_ext, self.J_new = self.J_new, self.J_ext
        else:
            np.less_equal(self.L, _FEASIBLE, out=self.feasible)
            src_J, src_F = self.J_new, self.feasible
            for t, (outer, m, inner) in enumerate(self.lines):
                dst_J, dst_F = self.bufs[t % 2]
                self.kernels.extend_axis(src_J, src_F, dst_J, dst_F, outer, m, inner, self.threads)
                src_J, src_F = dst_J, dst_F
            self.J_ext[:] = src_J


def _min_over_controls(a: np.ndarray) -> np.ndarray:
    out = a[0].copy()
    for j in range(1, a.shape[0]):
        np.minimum(out, a[j], out=out)
    return out


def _control_arrays(problem: DPProblem, n: int) -> tuple[np.ndarray, ...]:
    combos = np.array(list(itertools.product(*problem.control_grids)), float)
    shape = (combos.shape[0],) + (1,) * n
    return tuple(combos[:, j].reshape(shape) for j in range(combos.shape[1]))


def _evaluate(problem, mesh, ctrl, k):
    x_next, cost, infeasible = problem.model(tuple(mesh), ctrl, k)
    cost = np.asarray(cost, float)
    infeasible = np.asarray(infeasible, bool) | ~np.isfinite(cost)
    if infeasible.any():
        cost = np.where(infeasible, 0.0, cost)
    return tuple(np.asarray(v, float) for v in x_next), cost, infeasible


__all__ = ["PARALLEL_MIN_EVALUATIONS"]
