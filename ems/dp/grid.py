"""Deterministic dynamic programming on state grids, in the spirit of ETH's ``dpm``.

Sundström & Guzzella (2009), "A generic dynamic programming Matlab function", and Sundström,
Ambühl & Guzzella (2010), "On implementation of dynamic programming for optimal control problems
with final state constraints" (the level-set method used here).

The problem: states on N-dimensional rectangular grids, a finite set of controls (the Cartesian
product of per-control grids), a stage model evaluated for all grid states and all controls at
once (numpy broadcasting), exogenous inputs per step, hard final-state bounds.

Backward pass, for k = N-1 ... 0:

* ``x_next, cost, infeasible = model(x, u, k)`` on arrays shaped ``(n_controls,) + grid_shape``
  (the model receives broadcastable arrays, the control axis leading: the controls are views
  ``(nu, 1, ..., 1)``, state ``i`` a view with its grid on axis ``i + 1``, e.g.
  ``(1, n0, 1, ..., 1)``; a model that ignores an axis stays cheap, and its outputs may stay
  broadcast: they are read in place, not materialised);
* the **level-set** function ``L_k(x) = min_u L_{k+1}(x_next)`` (``L_N`` is the distance outside
  the final bounds, infinite for infeasible controls) decides feasibility without the
  interpolation error that an infinite cost-to-go produces at the feasible boundary;
* the cost-to-go ``J_k(x) = min over feasible u of cost + J_{k+1}(x_next)``, where ``J_{k+1}`` is
  linearly interpolated; outside its feasible set it is extended by the value of the nearest
  feasible node, so that interpolation next to the boundary is not polluted;
* states with no feasible control keep the control that minimises ``L`` (closest approach).

States declared ``discrete`` must map onto their grid exactly (e.g. an engine speed shifted by a
grid step); they are indexed, not interpolated. The forward pass re-evaluates the model from the
initial state with the same interpolation and returns the trajectories.

Two backends compute the same stages with the same floating-point operations, so they give
the same solution (identical controls and costs): ``"numpy"``, the vectorised reference, and
``"numba"`` (:mod:`ems.dp._kernels`, needs the ``numba`` package, the ``ems`` extra): compiled
kernels that sweep the grid in lines and fuse, per grid point and control, locating the next
state, the out-of-grid and infeasibility tests, the interpolation of the level set and of the
extended cost-to-go and the minimum over controls, then extend the new cost-to-go along the
line; model outputs are read in place, broadcast or not. The kernels are compiled on first use
and cached on disk (numba ``cache=True``). ``solve(..., backend="auto")`` takes numba when it
is importable. Stages of at least :data:`PARALLEL_MIN_EVALUATIONS` state-control evaluations
run their kernel on the threads numba is set to, smaller ones on one thread; then, with a
second CPU, the model of the next stage is evaluated on a worker thread while the kernel runs
(``overlap``). Model outputs that vary along the swept axis with a stride are copied to a
layout contiguous along it first (on the model's thread).
"""

from __future__ import annotations

import abc
import functools
import itertools
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from drivelines.errors import InfeasibleError, ParameterError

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
                raise ParameterError(f"DP state grid {k}: must be 1-D, finite, strictly "
                                     f"increasing with at least 2 points")
        for k, g in enumerate(self.control_grids):
            if g.ndim != 1 or g.size < 1 or not np.all(np.isfinite(g)):
                raise ParameterError(f"DP control grid {k}: must be a non-empty finite 1-D array")
        if len(self.final_bounds) != n:
            raise ParameterError(f"DP: final_bounds needs one entry per state ({n}), "
                                 f"got {len(self.final_bounds)}")
        if not isinstance(self.n_steps, (int, np.integer)) or self.n_steps < 1:
            raise ParameterError(f"DP: n_steps must be a positive integer, got {self.n_steps!r}")
        for k, (g, b) in enumerate(zip(self.state_grids, self.final_bounds)):
            if b is None:
                continue
            lo, hi = b
            if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
                raise ParameterError(f"DP: final bounds of state {k} must be finite with "
                                     f"lo <= hi, got ({lo!r}, {hi!r})")
            if not np.any((g >= lo - 1e-12 * abs(lo)) & (g <= hi + 1e-12 * abs(hi))):
                raise ParameterError(
                    f"DP: the final window [{lo:g}, {hi:g}] of state {k} contains no grid node "
                    f"(grid step {np.min(np.diff(g)):g}); refine the grid or widen the window")
        self.discrete = list(self.discrete) if self.discrete is not None else [False] * n
        self.state_names = list(self.state_names or [f"x{k}" for k in range(n)])
        self.control_names = list(self.control_names or
                                  [f"u{k}" for k in range(len(self.control_grids))])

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
    corners: list[tuple[int, np.ndarray]]   # (flat stride, weight of the upper node)
    outside: np.ndarray


class _GridInterpolator:
    """Multilinear interpolation on the problem's grids, vectorised with flat indexing."""

    def __init__(self, grids, discrete):
        self.grids = grids
        self.discrete = discrete
        self.shape = tuple(g.size for g in grids)
        self.strides = [int(np.prod(self.shape[k + 1:])) for k in range(len(grids))]
        self.uniform = [bool(np.allclose(np.diff(g), g[1] - g[0], rtol=1e-9, atol=0))
                        for g in grids]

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
        shape = np.broadcast_shapes(shape, np.shape(base), *(np.shape(w) for _, w in corners),
                                    np.shape(outside))
        return _Located(np.broadcast_to(base, shape), corners, np.broadcast_to(outside, shape))

    def interpolate(self, table: np.ndarray, loc: _Located) -> np.ndarray:
        """Interpolate a grid-shaped ``table`` at located points."""
        flat = table.reshape(-1)
        if len(loc.corners) == 1:   # the common case: one continuous axis
            stride, w = loc.corners[0]
            lo = flat.take(loc.base)
            return lo + w * (flat.take(loc.base + stride) - lo)
        result = 0.0
        for corner in itertools.product((0, 1), repeat=len(loc.corners)):
            offset, weight = 0, 1.0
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
        nxt = np.flip(np.minimum.accumulate(np.flip(np.where(feasible, ar, n), axis=ax),
                                            axis=ax), axis=ax)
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
        raise ParameterError(f"DP: backend must be one of {', '.join(BACKENDS)}, "
                             f"got {backend!r}")
    if backend == "auto":
        return "numba" if numba_available() else "numpy"
    if backend == "numba" and not numba_available():
        raise ParameterError("DP: backend 'numba' needs the numba package "
                             "(pip install 'drivelines-ems[ems]'), or use backend='numpy'")
    return backend


def solve(problem: DPProblem, x0: Sequence[float], *, progress: bool = False,
          backend: str = "auto", overlap: bool | None = None,
          max_table_bytes: int | None = None) -> DPSolution:
    """Solve a DP problem from the initial state ``x0``.

    Parameters
    ----------
    problem : DPProblem
    x0 : sequence of float
        Initial state (within the grids).
    progress : bool
        Show a tqdm progress bar over the backward pass.
    backend : {"auto", "numpy", "numba"}
        ``"numba"``: compiled kernels (the first call in a fresh environment compiles them,
        about 8 s, then they load from numba's disk cache in about 0.5 s); ``"numpy"``: the
        vectorised reference; ``"auto"``: numba when importable. Both give the same solution.
    overlap : bool or None
        numba backend: evaluate the model of stage ``k - 1`` on a second thread while the
        kernel of stage ``k`` runs (the model must then not overwrite, in one call, an array
        it returned in an earlier one: new arrays, as numpy expressions give, or constant
        arrays are fine; a reused scratch buffer is not). ``None``
        (default): overlap when the kernels run on one thread and the process may use at
        least two CPUs. The solution is the same either way.
    max_table_bytes : int or None
        Memory for the cost-to-go and level-set tables of all stages (float32, two per grid
        node and stage) that the forward pass reads; ``None``:
        :data:`DEFAULT_TABLE_BUDGET_BYTES`. When they need more, only checkpoints are kept
        and the tables are recomputed segment by segment during the forward pass: the same
        solution with about twice the work (``DPSolution.segments`` > 1).

    Returns
    -------
    DPSolution

    Raises
    ------
    InfeasibleError
        The final bounds cannot be reached from ``x0``; the message names the first step where
        the feasible set no longer contains the trajectory and the best reachable final state.
    """
    backend = _resolve_backend(backend)
    grids = problem.state_grids
    shape = problem.grid_shape
    n = len(grids)
    x0 = np.asarray(x0, float)
    if x0.shape != (n,):
        raise ParameterError(f"DP: x0 must have {n} entries, got {x0.shape}")
    for k, (g, v) in enumerate(zip(grids, x0)):
        if not g[0] - 1e-12 <= v <= g[-1] + 1e-12:
            raise ParameterError(f"DP: initial {problem.state_names[k]} = {v:g} is outside its "
                                 f"grid [{g[0]:g}, {g[-1]:g}]")
    interp = _GridInterpolator(grids, problem.discrete)

    # final level set: signed distance outside the final bounds of the interpolated axes (< 0
    # inside), in grid units. A discrete axis is indexed, never interpolated: it only makes
    # nodes outside its bounds infeasible. (Letting it contribute its distance, 0 on a
    # degenerate bound such as "engine speed 0", would flatten L to 0 all over the feasible set
    # and interpolation would then erode it by a cell per step.)
    full = np.meshgrid(*grids, indexing="ij")
    L = np.full(shape, -np.inf)
    outside = np.zeros(shape)
    for k, b in enumerate(problem.final_bounds):
        if b is None:
            continue
        step = np.min(np.diff(grids[k]))
        dist = np.maximum(b[0] - full[k], full[k] - b[1]) / step
        if problem.discrete[k]:
            outside = np.maximum(outside, np.where(dist > 1e-9, 1.0 + dist, 0.0))
        else:
            L = np.maximum(L, dist)
    L = np.where(np.isfinite(L), L, -1.0)
    L = np.where(outside > 0, np.maximum(L, outside), L)
    del full
    N = problem.n_steps
    steps = range(N - 1, -1, -1)
    if progress:
        from tqdm import tqdm
        steps = tqdm(steps, total=N, desc="DP backward", unit="step")
    if backend == "numba":
        from ems.dp import _kernels as kernels
        grid = _KernelGrid(interp, _sweep_axis(problem))
        stages = _KernelStages(problem, L, grid, kernels)
        layout = _TableLayout(grid.layout_shape, grid.sweep)
        final_L = grid.to_layout(L)
    else:
        kernels = None
        stages = _NumpyStages(problem, L, interp)
        layout = _TableLayout(shape, None)
        final_L = L.reshape(-1)
    # cost-to-go and level set of every stage (float32) for the forward pass, which
    # re-optimises at the exact state with the same interpolation: all in memory when they fit
    # in the budget, else recomputed segment by segment from checkpoints
    budget = DEFAULT_TABLE_BUDGET_BYTES if max_table_bytes is None else max_table_bytes
    if not isinstance(budget, (int, np.integer)) or budget < 1:
        raise ParameterError(f"DP: max_table_bytes must be a positive integer, got "
                             f"{max_table_bytes!r}")
    per_stage = 2 * layout.size * np.dtype(np.float32).itemsize
    with _KernelThreads(stages, backend) as single:
        use_overlap = backend == "numba" and (
            overlap if overlap is not None else single and _usable_cpus() >= 2)
        if (N + 1) * per_stage <= budget:
            tables = _StoredTables(layout, N, final_L)
            _run_stages(stages, steps, tables.rows, use_overlap)
        else:
            segment = max(1, budget // per_stage - 1)
            tables = _SegmentedTables(layout, N, final_L, segment, stages, use_overlap)
            tables.first_pass(steps)
        pick = (_numba_picker(grid, kernels, tables) if backend == "numba"
                else _numpy_picker(interp, tables))
        evaluations = int(np.prod(shape)) * problem.n_controls * N
        return _forward(problem, x0, tables, interp, evaluations, pick, progress)


#: Memory the stored cost-to-go and level-set tables may take before :func:`solve` switches to
#: recomputing them segment by segment (bytes). The thesis configuration on the UDDS needs
#: 285 MB; the 5-cycle sequence (4703 steps) would need 978 MB.
DEFAULT_TABLE_BUDGET_BYTES = 512 * 2**20


class _TableLayout:
    """Shape of one stage's table as stored (the kernel layout for numba, else grid order)
    and how to view it in grid order."""

    def __init__(self, shape: tuple[int, ...], sweep: int | None):
        self.shape = tuple(shape)
        self.sweep = sweep
        self.size = int(np.prod(shape))

    def grid_view(self, table: np.ndarray) -> np.ndarray:
        return table if self.sweep is None else np.moveaxis(table, -1, self.sweep)


class _Tables(abc.ABC):
    """Every stage's float32 cost-to-go and level set for the forward pass: ``flat(k)`` (in the
    stored layout) and ``grid(k)`` (in grid order) give ``(J_k, L_k)``."""

    layout: _TableLayout
    segments = 1

    @abc.abstractmethod
    def flat(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """``(J_k, L_k)`` as flat float32 arrays in the stored layout."""

    def grid(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        J, L = self.flat(k)
        return (self.layout.grid_view(J.reshape(self.layout.shape)),
                self.layout.grid_view(L.reshape(self.layout.shape)))


class _StoredTables(_Tables):
    """All stages in memory."""

    def __init__(self, layout: _TableLayout, n_steps: int, final_L: np.ndarray):
        self.layout = layout
        self.data = np.empty((2, n_steps + 1, layout.size), dtype=np.float32)
        self.data[0, n_steps] = 0.0
        self.data[1, n_steps] = final_L

    def rows(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Where stage ``k`` writes its tables."""
        return self.data[0, k], self.data[1, k]

    def flat(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        return self.data[0, k], self.data[1, k]


class _SegmentedTables(_Tables):
    """The tables of ``segment + 1`` stages at a time, for problems whose tables exceed the
    budget.

    The first backward pass keeps only checkpoints: the stage state (float64 level set and
    extended cost-to-go) and tables every ``segment`` stages. A segment's tables are then
    recomputed from the checkpoint at its end when the forward pass (which runs forward, so
    each segment once) asks for them. The recomputed stages are the same computation from the
    same state, so the solution is identical to the all-in-memory one, at twice the model
    and kernel work.
    """

    def __init__(self, layout, n_steps, final_L, segment, stages, overlap):
        self.layout = layout
        self.n_steps = n_steps
        self.segment = int(segment)
        self.stages = stages
        self.overlap = overlap
        self.data = np.empty((2, self.segment + 1, layout.size), dtype=np.float32)
        self.scratch = np.empty((2, layout.size), dtype=np.float32)
        final = (np.zeros(layout.size, np.float32), np.asarray(final_L, np.float32))
        self.checkpoints = {n_steps: (stages.state(), final)}
        self.segments = -(-n_steps // self.segment)
        self.lo = self.hi = None

    def first_pass(self, steps) -> None:
        def rows(k):
            return self.scratch[0], self.scratch[1]

        def after(k):
            if k % self.segment == 0:
                self.checkpoints[k] = (self.stages.state(),
                                       (self.scratch[0].copy(), self.scratch[1].copy()))
        _run_stages(self.stages, steps, rows, self.overlap, after)

    def _load(self, k: int) -> None:
        m = min(k // self.segment, self.segments - 1)
        lo, hi = m * self.segment, min((m + 1) * self.segment, self.n_steps)
        state, (J_hi, L_hi) = self.checkpoints[hi]
        self.stages.restore(state)
        self.data[0, hi - lo], self.data[1, hi - lo] = J_hi, L_hi

        def rows(j):
            return self.data[0, j - lo], self.data[1, j - lo]
        _run_stages(self.stages, range(hi - 1, lo - 1, -1), rows, self.overlap)
        self.lo, self.hi = lo, hi

    def flat(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        if self.lo is None or not self.lo <= k <= self.hi:
            self._load(k)
        return self.data[0, k - self.lo], self.data[1, k - self.lo]


class _KernelThreads:
    """numba settings for the backward passes: stages below ``PARALLEL_MIN_EVALUATIONS`` run
    their kernel on one thread; work items are handed out one at a time (a thread slowed down
    by other load on the machine takes fewer of them). Yields whether the kernels run on one
    thread."""

    def __init__(self, stages, backend: str):
        self.numba = backend == "numba"
        self.single = (stages.size * stages.problem.n_controls < PARALLEL_MIN_EVALUATIONS
                       if self.numba else True)

    def __enter__(self) -> bool:
        if self.numba:
            import numba

            self.threads = numba.get_num_threads()
            if self.single:
                numba.set_num_threads(1)
            self.chunksize = numba.set_parallel_chunksize(1)
        return self.single

    def __exit__(self, *exc) -> None:
        if self.numba:
            import numba

            numba.set_num_threads(self.threads)
            numba.set_parallel_chunksize(self.chunksize)


def _run_stages(stages, steps, rows, overlap: bool, after=None) -> None:
    """Run the backward stages ``steps`` (in that order), stage ``k`` writing its float32
    tables into ``rows(k)``; ``after(k)`` is called once stage ``k`` is done.

    With ``overlap`` the model of each stage is evaluated on a worker thread while the kernel
    of the previous one runs here (both release the GIL in their compiled parts)."""
    if not overlap:
        for k in steps:
            stages.run(k, stages.prepare(k), *rows(k))
            if after is not None:
                after(k)
        return
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="dp-model") as pool:
        pending, current = None, None
        for k in steps:
            submitted = pool.submit(stages.prepare, k)
            if pending is not None:
                stages.run(current, pending.result(), *rows(current))
                if after is not None:
                    after(current)
            pending, current = submitted, k
        if pending is not None:
            stages.run(current, pending.result(), *rows(current))
            if after is not None:
                after(current)


def _usable_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:           # not on Linux
        return os.cpu_count() or 1


def _mesh(problem: DPProblem) -> tuple[np.ndarray, ...]:
    # the control axis leads so the minimum over controls runs over contiguous slabs
    n = len(problem.state_grids)
    return tuple(g.reshape((1,) * (k + 1) + (-1,) + (1,) * (n - k - 1))
                 for k, g in enumerate(problem.state_grids))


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
        self.previous, self.src = None, None   # extension map, reused while feasibility stays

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
        return int(np.prod(ls[:k])), ls[k], int(np.prod(ls[k + 1:]))

    def args(self) -> tuple:
        return (self.gsize, self.uniform, self.discrete, self.g0, self.inv_h, self.gpts,
                self.goff, self.tstride)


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
    if a.ndim > len(full_shape) or any(m != 1 and m != f for m, f in
                                       zip(a.shape[::-1], full_shape[::-1])):
        raise ParameterError(f"DP model: {what} has shape {a.shape}, which does not broadcast "
                             f"to (n_controls,) + grid_shape = {full_shape}")
    if len(_LAYOUTS) > 256:
        _LAYOUTS.clear()
    item = a.itemsize
    if any(st < 0 or st % item for st in a.strides):
        return None, 0                  # copy it first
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
        self.fused_extension = len(self.continuous) == 1   # the sweep runs along that axis
        # work items of whole lines: one line each when they are few (balanced threads),
        # else blocks of lines; handed out dynamically (parallel chunk size 1), so that a
        # thread slowed down by other load on the machine takes fewer of them
        n_lines = P // shape[self.sweep]
        self.chunks = n_lines if n_lines <= 64 else min(n_lines, 16 * self.threads)
        self.gargs = grid.args()
        # separate extension along each continuous axis, in grid order
        self.lines = ([grid.line_split(a) for a in self.continuous]
                      if len(self.continuous) > 1 else [])
        self.size = P
        self.L = grid.to_layout(L)
        self.L_new = np.empty(P)
        self.J_new = np.empty(P)
        self.J_ext = np.zeros(P)         # J_N = 0 everywhere, its own extension
        self.J_ext_new = np.empty(P)
        self.feasible = np.empty(P, bool)
        self.bufs = [(np.empty(P), np.empty(P, bool)), (np.empty(P), np.empty(P, bool))]
        self.names = ([f"next state {nm}" for nm in problem.state_names]
                      + ["cost", "infeasible"])

    def prepare(self, k: int) -> _StageInput:
        n = self.n
        x_next, cost, infeasible = self.problem.model(self.mesh, self.ctrl, k)
        if len(x_next) != n:
            raise ParameterError(f"DP model: returned {len(x_next)} next states, "
                                 f"expected {n}")
        outputs = [self._sweep_contiguous(np.asarray(v, float)) for v in x_next]
        outputs += [self._sweep_contiguous(np.asarray(cost, float)),
                    self._sweep_contiguous(np.asarray(infeasible, bool))]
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
        self.kernels.backward_step(item.ptrs, item.spans, item.strides, self.problem.n_controls,
                                   *self.gargs, self.L, self.J_ext, self.L_new, self.J_new,
                                   self.J_ext_new, L_row, J_row, self.sweep,
                                   self.fused_extension, self.chunks)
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
                self.kernels.extend_axis(src_J, src_F, dst_J, dst_F, outer, m, inner,
                                         self.threads)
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


def _numpy_picker(interp, tables):
    def pick(k, x_next, cost, bad):
        J_next, L_next_table = tables.grid(k + 1)
        loc = interp.locate(x_next)
        bad = bad | loc.outside
        L_next = np.where(bad, np.inf, interp.interpolate(L_next_table, loc))
        total = np.where(bad, np.inf, cost) + interp.interpolate(J_next, loc)
        ok = L_next <= _FEASIBLE
        return int(np.argmin(np.where(ok, total, np.inf))), bool(ok.any())
    return pick


def _numba_picker(grid, kernels, tables):
    gargs = grid.args()

    def pick(k, x_next, cost, bad):
        J_next, L_next = tables.flat(k + 1)
        j, ok = kernels.forward_candidates(x_next, cost, bad, *gargs, L_next, J_next)
        return int(j), bool(ok)
    return pick


def _forward(problem, x0, tables, interp, evaluations, pick, progress=False) -> DPSolution:
    n = len(problem.state_grids)
    N = problem.n_steps
    combos = np.array(list(itertools.product(*problem.control_grids)), float)
    nu = combos.shape[0]
    located0 = interp.locate([np.array([v]) for v in x0])
    J0, L0 = tables.grid(0)
    if interp.interpolate(L0.astype(float), located0)[0] > _FEASIBLE:
        raise InfeasibleError(_infeasible_message(problem, x0, tables, interp))
    cost_to_go0 = float(interp.interpolate(J0.astype(float), located0)[0])
    states = np.empty((N + 1, n))
    controls = np.empty((N, combos.shape[1]))
    stage = np.empty(N)
    x = x0.copy()
    states[0] = x
    shape = (nu,) + (1,) * n
    cand_u = tuple(combos[:, j].reshape(shape) for j in range(combos.shape[1]))
    # candidates of a stage: next states (n, nu), cost and infeasible flags (nu,)
    x_next = np.empty((n, nu))
    cost = np.empty(nu)
    bad = np.empty(nu, bool)
    x_view, cost_view, bad_view = (a.reshape(a.shape[:-1] + shape) for a in (x_next, cost, bad))
    steps = range(N)
    if progress and tables.segments > 1:      # the forward pass recomputes the segments
        from tqdm import tqdm
        steps = tqdm(steps, desc=f"DP forward ({tables.segments} segments)", unit="step")
    for k in steps:
        cand_x = tuple(np.full(shape, v) for v in x)
        out_x, out_cost, out_bad = problem.model(cand_x, cand_u, k)
        if len(out_x) != n:
            raise ParameterError(f"DP model: returned {len(out_x)} next states, expected {n}")
        for a, v in enumerate(out_x):
            np.copyto(x_view[a], v)
        np.copyto(cost_view, out_cost)
        np.copyto(bad_view, out_bad, casting="unsafe")
        bad |= ~np.isfinite(cost)
        j, ok = pick(k, x_next, cost, bad)
        if not ok:
            raise InfeasibleError(_infeasible_message(problem, x0, tables, interp, step=k))
        controls[k] = combos[j]
        stage[k] = cost[j]
        x = x_next[:, j].copy()
        states[k + 1] = x
    return DPSolution(states, controls, stage, float(stage.sum()), cost_to_go0, evaluations,
                      list(problem.state_names), list(problem.control_names),
                      tables.segments)


def _infeasible_message(problem, x0, tables, interp, step=None) -> str:
    bounds = ", ".join(f"{nm} in [{b[0]:g}, {b[1]:g}]" for nm, b in
                       zip(problem.state_names, problem.final_bounds) if b is not None)
    located = interp.locate([np.array([v]) for v in x0])
    reachable = [k for k in range(problem.n_steps + 1)
                 if interp.interpolate(tables.grid(k)[1].astype(float), located)[0]
                 <= _FEASIBLE]
    if step is not None:
        where = f"the trajectory leaves the feasible set at step {step}"
    elif reachable:
        where = (f"it is reachable from this state only from step {reachable[0]} on "
                 f"(of {problem.n_steps})")
    else:
        where = "no step of the horizon can reach it from this state"
    return (f"DP: final-state constraint ({bounds}) is unreachable from x0 = "
            f"({', '.join(f'{v:g}' for v in x0)}): {where}")


__all__ = [
    "DPProblem",
    "DPSolution",
    "BACKENDS",
    "numba_available",
    "solve",
    "DEFAULT_TABLE_BUDGET_BYTES",
    "PARALLEL_MIN_EVALUATIONS",
]
