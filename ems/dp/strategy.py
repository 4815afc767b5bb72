"""Dynamic programming for the BEVx on :mod:`ems.dp.grid`, on the same plant as every strategy.

States: SOC (:func:`dp_soc_grid`: ``soc_points`` nodes over the charge-sustaining window,
continued at the same spacing as high as regeneration can take the SOC on the cycle) and engine
speed on the APU grid (a discrete axis: shifts land on grid points). Control: engine-speed
shift within the plant options — by default the problem's own, the same the causal strategies
choose from (±1000 rpm at 500 rpm, stop from any speed); ``PlantOptions.thesis_dp()`` gives the
thesis' Table 5.5 configuration (±500 rpm, stop only through idle) for comparison with its
tables — through the same APU start/stop rules and the same plant step (start fuel, kinetic
energy, friction, battery) as every other strategy. Stage cost: fuel [g]. Final state
(:func:`final_soc_window`): SOC within ``±final_tol`` of the target, or in
``[final_soc, final_soc + final_tol]`` when solved to a given final SOC; the engine off, or
free when the cycle ends with the vehicle moving. The optimal plan is replayed through
:func:`ems.strategies.loop.simulate` so DP is accounted exactly like the causal strategies.
"""

from __future__ import annotations

import time

import numpy as np

from drivelines.errors import InfeasibleError, ParameterError
from drivelines.sim.plant import PlantOptions
from ems.dp.grid import DPProblem, check_size, solve
from ems.strategies.loop import EmsResult, PlannedStrategy, simulate
from ems.strategies.problem import EnergyProblem

#: Thesis Table 5.5 SOC grid size.
THESIS_SOC_POINTS = 2600
_FEASIBLE_EVERYWHERE = np.zeros((1, 1, 1), bool)


def _fast_kernels():
    from ems.strategies import _fast_loop

    return _fast_loop if _fast_loop.AVAILABLE else None


def _one_state(soc, spd, shift, shifts) -> bool:
    """Whether the model is asked for every control from one state (the DP forward pass)."""
    shape = (shifts.size, 1, 1)
    return bool(
        soc.shape == shape
        and spd.shape == shape
        and shift.shape == shape
        and np.all(soc == soc.flat[0])
        and np.all(spd == spd.flat[0])
        and np.array_equal(shift.reshape(-1), shifts)
    )


def dp_shifts(problem: EnergyProblem, options: PlantOptions | None = None) -> np.ndarray:
    """The DP's controls: grid-index shifts of the options' moves (default: the problem's own
    plant options, the same the causal strategies choose from), plus a shift to "off" when the
    engine may stop from any speed."""
    opts = problem.options if options is None else options
    shifts = opts.shifts(float(np.max(problem.dt_s)))  # per step: the rate over the step
    if opts.stop_from_any_speed:  # a command below idle from every node: off
        shifts = np.concatenate(([-(problem.speed_grid_rpm.size - 1)], shifts))
    return shifts.astype(float)


def dp_soc_top(problem: EnergyProblem, widen: int = 0) -> float:
    """The top of the DP's SOC range: the CS level plus ``2**widen`` times the largest SOC
    gain of one braking event (:attr:`Plant.largest_regen_soc`), at most the highest SOC the
    plant can reach on the cycle (:attr:`Plant.soc_reach_max`). :func:`run_dp` widens it
    when the optimal trajectory touches it, so the top never decides the optimum."""
    gain = problem.largest_regen_soc * 2.0**widen
    return float(min(problem.soc_reach_max, problem.soc_max + gain))


def dp_soc_grid(
    problem: EnergyProblem, soc_points: int = THESIS_SOC_POINTS, top: float | None = None
) -> np.ndarray:
    """The DP's SOC nodes: ``soc_points`` nodes over the charge-sustaining window
    ``[soc_min, soc_max]`` (thesis Table 5.5: 2600 over 5.0-6.5 %), continued at the same
    spacing up to ``top`` (default :func:`dp_soc_top`), so that regeneration may charge the
    battery above the CS level."""
    if not (isinstance(soc_points, (int, np.integer)) and soc_points >= 2):
        raise ParameterError(f"soc_points must be an integer >= 2, got {soc_points!r}")
    top = dp_soc_top(problem) if top is None else float(top)
    step = (problem.soc_max - problem.soc_min) / (int(soc_points) - 1)
    extra = int(np.ceil((top - problem.soc_max) / step - 1e-9))
    return problem.soc_min + step * np.arange(int(soc_points) + max(extra, 0))


def final_soc_window(
    problem: EnergyProblem, final_tol: float = 1.0e-4, final_soc: float | None = None
) -> tuple[float, float]:
    """The final-SOC bounds of the DP.

    Default: the target ``± tol``. With ``final_soc`` (equal-final-SOC comparisons: the DP
    solved to a causal run's final SOC): ``[final_soc, final_soc + tol]``, so the DP ends at
    least as charged as the run it is compared with. ``tol`` is ``final_tol``, widened to the
    SOC change of the last step on the battery alone when that is larger (a trace that ends
    moving), so the window can always be hit.
    """
    last = abs(float(problem.demand_w[-1])) * float(problem.dt_s[-1])
    tol = max(float(final_tol), last / problem.battery_energy_per_soc_j)
    top = float(problem.soc_ceiling)
    if final_soc is None:
        lo, hi = problem.soc_target - tol, problem.soc_target + tol
    else:
        if not (np.isfinite(final_soc) and problem.soc_min <= final_soc <= top):
            raise ParameterError(
                f"final_soc = {final_soc!r} is outside the DP's SOC range "
                f"[{problem.soc_min:g}, {top:g}]"
            )
        lo, hi = float(final_soc), float(final_soc) + tol
    return max(lo, problem.soc_min), min(hi, top)


def ends_moving(problem: EnergyProblem) -> bool:
    """Whether the cycle ends with the vehicle moving (then the final engine state is free)."""
    return bool(problem.speed_mps[-1] > 0.01)


# long: the stage model is a closure over the transition tables built here (the solver calls
# it once per stage); split apart, the tables would travel through a dozen arguments
def build_dp(
    problem: EnergyProblem,
    soc_points: int = THESIS_SOC_POINTS,
    final_tol: float = 1.0e-4,
    backend: str = "auto",
    options: PlantOptions | None = None,
    final_soc: float | None = None,
    soc_top: float | None = None,
) -> DPProblem:
    """The DP problem of a BEVx energy problem (see module docstring).

    ``backend="auto"`` evaluates the battery over the SOC grid with the compiled kernel of
    :mod:`ems.strategies._fast_loop` when numba is available (same results as ``"numpy"``).
    ``options`` sets the engine-speed moves (default: the problem's own plant options, as
    the causal strategies; :meth:`PlantOptions.thesis_dp` reproduces the thesis' Table 5.5).
    ``final_soc``: solve to that final SOC (:func:`final_soc_window`); ``soc_top``: the top
    of the SOC grid (default :func:`dp_soc_top`).
    """
    problem.require_apu("the DP")
    apu = problem.apu
    speed = problem.speed_grid_rpm
    step = float(np.min(np.diff(speed)))
    shifts = dp_shifts(problem, options)
    if isinstance(soc_points, (int, np.integer)) and soc_points >= 2:  # before the grid exists
        check_size((int(soc_points), speed.size), shifts.size, problem.n_steps)
    soc_grid = dp_soc_grid(problem, soc_points, soc_top)
    fast = _fast_kernels() if backend != "numpy" else None
    soc_lo, soc_hi = float(problem.soc_min), float(problem.soc_max)
    soc_ceil = float(problem.soc_ceiling)
    if fast is not None:
        battery = problem.vehicle.battery
        _, _, _, _, lim, eta_c, cap = fast.battery_arrays(battery)
        tables = (battery.ocv(soc_grid), battery.r_discharge(soc_grid), battery.r_charge(soc_grid))
        limits = (lim, eta_c, cap)

    # engine node x shift -> next node; fuel and APU power depend on the step length only
    # (start fuel, kinetic energy over the step), so they are tabulated once per distinct dt
    grid_index = np.arange(speed.size)[None, None, :]
    grid_shift = shifts.astype(np.intp)[:, None, None]
    grid_next = apu.next_index(grid_index, grid_shift)  # (n_shift, 1, n_speed)
    grid_speed_next = speed[grid_next]
    by_dt: dict[float, tuple] = {}

    # controls that repeat another's transition from the same engine node (from idle, "off",
    # -2 and -1 all stop the engine) and the nodes between rest and idle (never reached) get
    # an infinite stage cost: the kernel skips such (control, node) lines, and the minimum over
    # controls is unchanged (a repeat ties with the first, which the minimum keeps)
    unreachable = (speed > 0) & (speed < apu.speed_rpm[apu.idle_index])
    skip = np.zeros(grid_next.shape, bool)
    for e in range(speed.size):
        seen: set[int] = set()
        for c in range(shifts.size):
            n_next = int(grid_next[c, 0, e])
            skip[c, 0, e] = bool(unreachable[e]) or n_next in seen
            seen.add(n_next)

    def transitions(dt: float) -> tuple:
        """Fuel [g], APU power [W], the distinct powers and the map onto them, for ``dt``."""
        if dt not in by_dt:
            fuel, power, _ = apu.stage(grid_index, grid_next, dt)
            fuel = np.where(skip, np.inf, fuel)
            powers, which = np.unique(power, return_inverse=True)
            which = which.reshape(power.shape[0], power.shape[2]).astype(np.int64)
            by_dt[dt] = (fuel, power, powers, which)
        return by_dt[dt]

    def model(x, u, k):
        soc, spd = x  # (1, n_soc, 1), (1, 1, n_speed) on the grid
        (shift,) = u  # (n_shift, 1, 1)
        dt = float(problem.dt_s[k])
        grid_fuel, grid_power, powers, which = transitions(dt)
        on_grid = (
            soc.shape == (1, soc_grid.size, 1)
            and spd.shape == (1, 1, speed.size)
            and shift.shape == (shifts.size, 1, 1)
        )
        if not on_grid and fast is not None and _one_state(soc, spd, shift, shifts):
            # the forward pass: every control from one state, through the compiled battery
            e = int(np.rint(spd.flat[0] / step))
            s = np.array([float(soc.flat[0])])
            soc_next, ok = fast.advance_grid(
                s,
                battery.ocv(s),
                battery.r_discharge(s),
                battery.r_charge(s),
                grid_power[:, 0, e],
                float(problem.demand_w[k]),
                dt,
                *limits,
                soc_lo,
                soc_hi,
                soc_ceil,
            )
            shape = soc.shape
            return (
                (soc_next.reshape(shape), grid_speed_next[:, 0, e].reshape(shape)),
                grid_fuel[:, 0, e].reshape(shape),
                ~ok.reshape(shape),
            )
        if not on_grid:  # any other shapes: the numpy energy model
            index = np.rint(spd / step).astype(np.intp)
            nxt = apu.next_index(index, shift.astype(np.intp))
            out = problem.step(k, soc, index, nxt)
            return (out.soc_next, speed[nxt]), out.fuel_g, ~out.feasible
        if fast is not None:
            soc_next = fast.advance_transitions(
                soc_grid,
                *tables,
                powers,
                which,
                float(problem.demand_w[k]),
                dt,
                *limits,
                soc_lo,
                soc_hi,
                soc_ceil,
            ).transpose(0, 2, 1)  # (n_shift, n_soc, n_speed)
        else:
            soc_u, _, ok_u, _ = problem.advance(k, soc.reshape(-1, 1), powers[None, :])
            soc_u = np.where(ok_u, soc_u, np.nan)
            soc_next = np.moveaxis(soc_u[:, which], 0, 1)  # (n_shift, n_soc, n_speed)
        # infeasible steps are NaN next states: the feasibility flags stay one broadcast
        # value, which keeps the DP kernel on its fused line loop
        return (soc_next, grid_speed_next), grid_fuel, _FEASIBLE_EVERYWHERE

    lo, hi = final_soc_window(problem, final_tol, final_soc)
    if lo > problem.soc_reach_max:
        raise InfeasibleError(
            f"DP: the final SOC window [{lo:g}, {hi:g}] lies above {problem.soc_reach_max:g}, "
            f"the highest SOC the plant can reach on cycle '{problem.cycle.name}' (the APU "
            f"at full power below the CS level, every braking recovered)"
        )
    if lo > float(soc_grid[-1]):  # above this grid (run_dp then widens it)
        raise InfeasibleError(
            f"DP: the final SOC window [{lo:g}, {hi:g}] lies above the SOC grid's top "
            f"{float(soc_grid[-1]):g}"
        )
    hi = min(hi, float(soc_grid[-1]))
    engine_final = (0.0, float(speed[-1])) if ends_moving(problem) else (0.0, 0.0)
    return DPProblem(
        [soc_grid, speed],
        [shifts * 1.0],
        problem.n_steps,
        model,
        [(lo, hi), engine_final],
        discrete=[False, True],
        state_names=["soc", "engine_speed_rpm"],
        control_names=["shift"],
    )


def _solve_widening(problem, soc_points, final_tol, options, final_soc, progress):
    """Solve on the SOC grid of :func:`dp_soc_top`; while the optimal SOC trajectory comes
    within two nodes of the grid's top, or no trajectory under it reaches a final window
    above the CS level (and the top is below what the plant can reach), double the
    regeneration margin and solve again."""
    widen = 0
    while True:
        top = dp_soc_top(problem, widen)
        lo, _ = final_soc_window(problem, final_tol, final_soc)
        try:
            dp = build_dp(
                problem, soc_points, final_tol, options=options, final_soc=final_soc, soc_top=top
            )
            sol = solve(dp, [problem.soc_initial, 0.0], progress=progress)
        except InfeasibleError:
            # a window above the CS level is reached by braking alone: the path may have to
            # pass above the grid's top on the way, so try a taller grid
            if top >= problem.soc_reach_max or lo <= problem.soc_max:
                raise
            widen += 1
            continue
        grid = dp.state_grids[0]
        binding = float(np.max(sol.states[:, 0])) >= grid[-1] - 2.0 * (grid[1] - grid[0])
        if not binding or top >= problem.soc_reach_max:
            return dp, sol
        widen += 1


def run_dp(
    problem: EnergyProblem,
    soc_points: int = THESIS_SOC_POINTS,
    final_tol: float = 1.0e-4,
    progress: bool = False,
    options: PlantOptions | None = None,
    final_soc: float | None = None,
) -> EmsResult:
    """Solve the DP and replay its plan; the summary adds the DP's own figures.

    Parameters
    ----------
    problem : EnergyProblem
    soc_points : int
        SOC nodes over the charge-sustaining window (:func:`dp_soc_grid`).
    final_tol : float
        Final-SOC tolerance (a fraction; :func:`final_soc_window`).
    progress : bool
        Show a progress bar over the stages.
    options : PlantOptions, optional
        The DP's engine-speed moves (default: the problem's own, the causal strategies'
        options; :meth:`PlantOptions.thesis_dp` for the thesis configuration). The replay runs
        through :func:`ems.strategies.loop.simulate` with the problem's options.
    final_soc : float, optional
        Solve to this final SOC (equal-final-SOC comparisons), else to the target.

    Returns
    -------
    EmsResult
        With ``dp_*`` keys in the summary: the final-SOC window and engine state used.
    """
    t0 = time.perf_counter()
    try:
        dp, sol = _solve_widening(problem, soc_points, final_tol, options, final_soc, progress)
    except InfeasibleError as exc:
        step = (problem.soc_max - problem.soc_min) / (soc_points - 1)
        # the SOC change of a typical step on the battery alone
        typical = float(
            np.median(np.abs(problem.demand_w) * problem.dt_s) / problem.battery_energy_per_soc_j
        )
        if soc_points >= THESIS_SOC_POINTS:
            raise
        compare = "larger" if step > typical else "not much smaller"
        raise InfeasibleError(
            f"{exc} (with {soc_points} SOC points the grid step, {step * 100:.3g} % SOC, is "
            f"{compare} than the median one-step SOC change on the battery, "
            f"{typical * 100:.3g} %; a finer SOC grid, e.g. --soc-grid {THESIS_SOC_POINTS} "
            f"(soc_points=), may solve it)"
        ) from None
    t_solve = time.perf_counter() - t0
    plan = np.rint(sol.states[:, 1] / float(np.min(np.diff(problem.speed_grid_rpm))))
    res = simulate(problem, PlannedStrategy("dp", plan.astype(np.intp)))
    opts = problem.options if options is None else options
    (lo, hi), engine_final = dp.final_bounds[0], dp.final_bounds[1]
    res.summary.update(
        {
            "dp_cost_g": float(sol.total_cost),
            "dp_soc_points": int(soc_points),
            "dp_soc_nodes": int(dp.state_grids[0].size),
            "dp_soc_grid_max": float(dp.state_grids[0][-1]),
            "dp_final_soc_window": [float(lo), float(hi)],
            "dp_final_engine": "off" if engine_final[1] == 0 else "free (the cycle ends moving)",
            "dp_options": {
                "speed_move_rpm": opts.speed_move_rpm,
                "speed_resolution_rpm": opts.speed_resolution_rpm,
                "stop_from_any_speed": opts.stop_from_any_speed,
            },
            "dp_evaluations": int(sol.evaluations),
            "dp_solve_s": t_solve,
            "runtime_s": t_solve + res.summary["runtime_s"],
        }
    )
    return res


__all__ = [
    "THESIS_SOC_POINTS",
    "dp_shifts",
    "dp_soc_grid",
    "final_soc_window",
    "ends_moving",
    "build_dp",
    "run_dp",
]
