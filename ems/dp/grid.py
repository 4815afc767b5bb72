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

The modules behind it: :mod:`ems.dp.problem` (problem, solution, interpolation, backends),
:mod:`ems.dp.stages` (one backward stage per backend), :mod:`ems.dp.tables` (stored or
segmented tables, the stage loop); this module is the solver and re-exports their names.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from drivelines.errors import InfeasibleError, ParameterError

# names marked F401 are the old module's helpers, still read from here (benchmarks/bench_dp.py)
from ems.dp.problem import (
    _FEASIBLE,
    BACKENDS,
    DPProblem,
    DPSolution,
    StageModel,
    _extend_from_feasible,  # noqa: F401
    _GridInterpolator,
    _resolve_backend,
    numba_available,
)
from ems.dp.stages import (
    PARALLEL_MIN_EVALUATIONS,
    _control_arrays,  # noqa: F401
    _evaluate,  # noqa: F401
    _KernelGrid,
    _KernelStages,
    _mesh,  # noqa: F401
    _NumpyStages,
    _sweep_axis,
)
from ems.dp.tables import (
    DEFAULT_TABLE_BUDGET_BYTES,
    _KernelThreads,
    _run_stages,
    _SegmentedTables,
    _StoredTables,
    _TableLayout,
    _usable_cpus,
)

#: Measured DP costs (docs/limits.md): the process with numpy and numba loaded, bytes; per
#: state-control evaluation and pass, s (numba kernels, 2-core machine); working memory per grid
#: state: the model's next state per control (float64, and a copy in the kernel layout) and the
#: float64 level set and extended cost-to-go of two stages, bytes.
DP_BASE_BYTES = 180e6
DP_SECONDS_PER_EVALUATION = 20e-9
_DP_STATE_BYTES_PER_CONTROL = 24
_DP_STATE_BYTES = 64


def estimate_solve(
    grid_shape: Sequence[int],
    n_controls: int,
    n_steps: int,
    max_table_bytes: int | None = None,
):
    """The memory and time a :func:`solve` of this size takes (nothing is allocated).

    Parameters
    ----------
    grid_shape : sequence of int
        Nodes per state.
    n_controls : int
        Control combinations.
    n_steps : int
        Stages.
    max_table_bytes : int or None
        The table budget of :func:`solve` (default :data:`DEFAULT_TABLE_BUDGET_BYTES`): above
        it the tables are segmented (checkpoints, twice the work).

    Returns
    -------
    drivelines.budget.Estimate
    """
    from drivelines.budget import Estimate

    n = float(np.prod([float(k) for k in grid_shape]))
    budget = float(DEFAULT_TABLE_BUDGET_BYTES if max_table_bytes is None else max_table_bytes)
    per_stage = 2 * 4 * n  # float32 cost-to-go and level set
    if (n_steps + 1) * per_stage <= budget:
        tables, passes = (n_steps + 1) * per_stage, 1
    else:  # segments of the tables plus a checkpoint (float64 state + tables) per segment
        segment = max(1.0, budget // per_stage - 1)
        tables = (segment + 1) * per_stage + math.ceil(n_steps / segment) * 3 * per_stage
        passes = 2
    working = n * (n_controls * _DP_STATE_BYTES_PER_CONTROL + _DP_STATE_BYTES)
    evaluations = n * n_controls * n_steps
    shape = " x ".join(str(int(k)) for k in grid_shape)
    return Estimate(
        f"DP of {n_steps} steps on a {shape} grid with {n_controls} controls",
        DP_BASE_BYTES + tables + working,
        passes * evaluations * DP_SECONDS_PER_EVALUATION,
        "a coarser grid (--soc-grid) or a shorter cycle",
    )


def check_size(
    grid_shape: Sequence[int], n_controls: int, n_steps: int, max_table_bytes: int | None = None
) -> None:
    """Refuse a DP beyond the size budget (:func:`drivelines.budget.check` of
    :func:`estimate_solve`); call it before the grids are built."""
    from drivelines.budget import check

    check(estimate_solve(grid_shape, n_controls, n_steps, max_table_bytes))


def solve(
    problem: DPProblem,
    x0: Sequence[float],
    *,
    progress: bool = False,
    backend: str = "auto",
    overlap: bool | None = None,
    max_table_bytes: int | None = None,
) -> DPSolution:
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
    x, budget = _checked_inputs(problem, x0, max_table_bytes)
    shape = problem.grid_shape
    check_size(shape, problem.n_controls, problem.n_steps, budget)
    interp = _GridInterpolator(problem.state_grids, problem.discrete)
    L = _final_level_set(problem)
    N = problem.n_steps
    steps = range(N - 1, -1, -1)
    if progress:
        from tqdm import tqdm

        steps = tqdm(steps, total=N, desc="DP backward", unit="step")
    stages: _KernelStages | _NumpyStages
    kernels: Any = None
    if backend == "numba":
        from ems.dp import _kernels as kernels

        grid = _KernelGrid(interp, _sweep_axis(problem))
        stages = _KernelStages(problem, L, grid, kernels)
        layout = _TableLayout(grid.layout_shape, grid.sweep)
        final_L = grid.to_layout(L)
    else:
        stages = _NumpyStages(problem, L, interp)
        layout = _TableLayout(shape, None)
        final_L = L.reshape(-1)
    # cost-to-go and level set of every stage (float32) for the forward pass, which
    # re-optimises at the exact state with the same interpolation: all in memory when they fit
    # in the budget, else recomputed segment by segment from checkpoints
    per_stage = 2 * layout.size * np.dtype(np.float32).itemsize
    with _KernelThreads(stages, backend) as single:
        use_overlap = backend == "numba" and (
            overlap if overlap is not None else single and _usable_cpus() >= 2
        )
        tables: _StoredTables | _SegmentedTables
        if (N + 1) * per_stage <= budget:
            tables = _StoredTables(layout, N, final_L)
            _run_stages(stages, steps, tables.rows, use_overlap)
        else:
            segment = max(1, budget // per_stage - 1)
            segmented = _SegmentedTables(layout, N, final_L, segment, stages, use_overlap)
            segmented.first_pass(steps)
            tables = segmented
        pick = (
            _numba_picker(grid, kernels, tables)
            if backend == "numba"
            else _numpy_picker(interp, tables)
        )
        evaluations = int(np.prod(shape)) * problem.n_controls * N
        return _forward(problem, x, tables, interp, evaluations, pick, progress)


def _checked_inputs(
    problem: DPProblem, x0: Sequence[float], max_table_bytes: int | None
) -> tuple[np.ndarray, int]:
    """The initial state as an array (checked against the grids) and the table budget."""
    grids = problem.state_grids
    assert problem.state_names is not None  # filled in by DPProblem.__post_init__
    n = len(grids)
    x = np.asarray(x0, float)
    if x.shape != (n,):
        raise ParameterError(f"DP: x0 must have {n} entries, got {x.shape}")
    for k, (g, v) in enumerate(zip(grids, x)):
        if not g[0] - 1e-12 <= v <= g[-1] + 1e-12:
            raise ParameterError(
                f"DP: initial {problem.state_names[k]} = {v:g} is outside its "
                f"grid [{g[0]:g}, {g[-1]:g}]"
            )
    budget = DEFAULT_TABLE_BUDGET_BYTES if max_table_bytes is None else max_table_bytes
    if not isinstance(budget, (int, np.integer)) or budget < 1:
        raise ParameterError(
            f"DP: max_table_bytes must be a positive integer, got {max_table_bytes!r}"
        )
    return x, int(budget)


def _final_level_set(problem: DPProblem) -> np.ndarray:
    """``L_N``: the signed distance outside the final bounds, in grid units (< 0 inside).

    Only interpolated axes contribute their distance. A discrete axis is indexed, never
    interpolated: it only makes nodes outside its bounds infeasible. (Letting it contribute
    its distance, 0 on a degenerate bound such as "engine speed 0", would flatten L to 0 all
    over the feasible set and interpolation would then erode it by a cell per step.)
    """
    grids = problem.state_grids
    shape = problem.grid_shape
    assert problem.discrete is not None  # filled in by DPProblem.__post_init__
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
    return L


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
    if progress and tables.segments > 1:  # the forward pass recomputes the segments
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
    return DPSolution(
        states,
        controls,
        stage,
        float(stage.sum()),
        cost_to_go0,
        evaluations,
        list(problem.state_names),
        list(problem.control_names),
        tables.segments,
    )


def _infeasible_message(problem, x0, tables, interp, step=None) -> str:
    bounds = ", ".join(
        f"{nm} in [{b[0]:g}, {b[1]:g}]"
        for nm, b in zip(problem.state_names, problem.final_bounds)
        if b is not None
    )
    located = interp.locate([np.array([v]) for v in x0])
    reachable = [
        k
        for k in range(problem.n_steps + 1)
        if interp.interpolate(tables.grid(k)[1].astype(float), located)[0] <= _FEASIBLE
    ]
    if step is not None:
        where = f"the trajectory leaves the feasible set at step {step}"
    elif reachable:
        where = (
            f"it is reachable from this state only from step {reachable[0]} on "
            f"(of {problem.n_steps})"
        )
    else:
        where = "no step of the horizon can reach it from this state"
    return (
        f"DP: final-state constraint ({bounds}) is unreachable from x0 = "
        f"({', '.join(f'{v:g}' for v in x0)}): {where}"
    )


__all__ = [
    "StageModel",
    "DPProblem",
    "DPSolution",
    "BACKENDS",
    "numba_available",
    "solve",
    "DEFAULT_TABLE_BUDGET_BYTES",
    "estimate_solve",
    "check_size",
    "PARALLEL_MIN_EVALUATIONS",
]
