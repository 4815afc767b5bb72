"""Dynamic programming for the BEVx: the thesis configuration (Table 5.5) on :mod:`ems.dp.grid`.

States: SOC on ``soc_points`` points over the problem's SOC window, engine speed on the APU
grid (a discrete axis: shifts land on grid points). Control: engine-speed shift within the DP's
plant options (:meth:`drivelines.sim.plant.PlantOptions.thesis_dp`: ``-1, 0, +1`` grid steps,
±500 rpm, stopping only through idle; the causal strategies keep ±1000 rpm and may stop from
any speed — both kept so no figure moves, to be unified in issue 10), through the same APU
start/stop rules as every other strategy (:meth:`ApuTable.next_index`). Stage cost: fuel [g]. Final state: SOC within
``±final_tol`` of the target (6.49-6.51 %), engine off. The optimal plan is then replayed through
:func:`ems.strategies.loop.simulate` so DP is accounted exactly like the causal strategies.
"""

from __future__ import annotations

import time

import numpy as np

from drivelines.errors import InfeasibleError
from drivelines.sim.plant import PlantOptions
from ems.dp.grid import DPProblem, solve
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
    """The DP's controls: grid-index shifts of the options' moves (default
    :meth:`PlantOptions.thesis_dp` on the problem's grid), plus a shift to "off" when the
    engine may stop from any speed."""
    opts = PlantOptions.thesis_dp(problem.speed_grid_rpm) if options is None else options
    shifts = opts.shifts()
    if opts.stop_from_any_speed:  # a command below idle from every node: off
        shifts = np.concatenate(([-(problem.speed_grid_rpm.size - 1)], shifts))
    return shifts.astype(float)


# long: the stage model is a closure over the transition tables built here (the solver calls
# it once per stage); split apart, the tables would travel through a dozen arguments
def build_dp(
    problem: EnergyProblem,
    soc_points: int = THESIS_SOC_POINTS,
    final_tol: float = 1.0e-4,
    backend: str = "auto",
    options: PlantOptions | None = None,
) -> DPProblem:
    """The DP problem of a BEVx energy problem (see module docstring).

    ``backend="auto"`` evaluates the battery over the SOC grid with the compiled kernel of
    :mod:`ems.strategies._fast_loop` when numba is available (same results as ``"numpy"``).
    ``options`` sets the engine-speed moves (default: :meth:`PlantOptions.thesis_dp`).
    """
    problem.require_apu("the DP")
    apu = problem.apu
    speed = problem.speed_grid_rpm
    step = float(np.min(np.diff(speed)))
    soc_grid = np.linspace(problem.soc_min, problem.soc_max, int(soc_points))
    shifts = dp_shifts(problem, options)
    fast = _fast_kernels() if backend != "numpy" else None
    if fast is not None:
        battery = problem.vehicle.battery
        _, _, _, _, lim, eta_c, cap = fast.battery_arrays(battery)
        tables = (battery.ocv(soc_grid), battery.r_discharge(soc_grid), battery.r_charge(soc_grid))
        limits = (lim, eta_c, cap)
        soc_lo, soc_hi = float(problem.soc_min), float(problem.soc_max)

    # the transitions do not depend on the step: engine node x shift -> next node, fuel rate,
    # APU power, and the few distinct powers the battery sees
    grid_index = np.arange(speed.size)[None, None, :]
    grid_shift = shifts.astype(np.intp)[:, None, None]
    grid_next = apu.next_index(grid_index, grid_shift)  # (n_shift, 1, n_speed)
    grid_fuel, grid_power, _ = apu.stage(grid_index, grid_next)
    powers, which = np.unique(grid_power, return_inverse=True)
    which = which.reshape(grid_power.shape[0], grid_power.shape[2]).astype(np.int64)
    grid_speed_next = speed[grid_next]

    def model(x, u, k):
        soc, spd = x  # (1, n_soc, 1), (1, 1, n_speed) on the grid
        (shift,) = u  # (n_shift, 1, 1)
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
                float(problem.dt_s[k]),
                *limits,
                soc_lo,
                soc_hi,
            )
            shape = soc.shape
            return (
                (soc_next.reshape(shape), grid_speed_next[:, 0, e].reshape(shape)),
                grid_fuel[:, 0, e].reshape(shape) * float(problem.dt_s[k]),
                ~ok.reshape(shape),
            )
        if not on_grid:  # any other shapes: the numpy energy model
            index = np.rint(spd / step).astype(np.intp)
            nxt = apu.next_index(index, shift.astype(np.intp))
            out = problem.step(k, soc, index, nxt)
            return (out.soc_next, speed[nxt]), out.fuel_g, ~out.feasible
        dt = float(problem.dt_s[k])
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
            ).transpose(0, 2, 1)  # (n_shift, n_soc, n_speed)
        else:
            soc_u, _, ok_u, _ = problem.advance(k, soc.reshape(-1, 1), powers[None, :])
            soc_u = np.where(ok_u, soc_u, np.nan)
            soc_next = np.moveaxis(soc_u[:, which], 0, 1)  # (n_shift, n_soc, n_speed)
        # infeasible steps are NaN next states: the feasibility flags stay one broadcast
        # value, which keeps the DP kernel on its fused line loop
        return (soc_next, grid_speed_next), grid_fuel * dt, _FEASIBLE_EVERYWHERE

    lo = max(problem.soc_target - final_tol, problem.soc_min)
    hi = min(problem.soc_target + final_tol, problem.soc_max)
    return DPProblem(
        [soc_grid, speed],
        [shifts * 1.0],
        problem.n_steps,
        model,
        [(lo, hi), (0.0, 0.0)],
        discrete=[False, True],
        state_names=["soc", "engine_speed_rpm"],
        control_names=["shift"],
    )


def run_dp(
    problem: EnergyProblem,
    soc_points: int = THESIS_SOC_POINTS,
    final_tol: float = 1.0e-4,
    progress: bool = False,
    options: PlantOptions | None = None,
) -> EmsResult:
    """Solve the DP and replay its plan; the summary adds the DP's own figures.

    ``options``: the DP's engine-speed moves (default :meth:`PlantOptions.thesis_dp`); the
    replay runs through :func:`ems.strategies.loop.simulate` with the problem's own options.
    """
    t0 = time.perf_counter()
    dp = build_dp(problem, soc_points, final_tol, options=options)
    try:
        sol = solve(dp, [problem.soc_initial, 0.0], progress=progress)
    except InfeasibleError as exc:
        step = (problem.soc_max - problem.soc_min) / (soc_points - 1)
        # the SOC change of a typical step on the battery alone
        typical = float(
            np.median(np.abs(problem.demand_w) * problem.dt_s) / problem.battery_energy_per_soc_j
        )
        if soc_points >= THESIS_SOC_POINTS or step <= typical:
            raise
        raise InfeasibleError(
            f"{exc} (with {soc_points} SOC points the grid step, {step * 100:.3g} % SOC, is "
            f"larger than the median one-step SOC change on the battery, {typical * 100:.3g} %; "
            f"a finer SOC grid, e.g. {THESIS_SOC_POINTS}, may solve it)"
        ) from None
    t_solve = time.perf_counter() - t0
    plan = np.rint(sol.states[:, 1] / float(np.min(np.diff(problem.speed_grid_rpm))))
    res = simulate(problem, PlannedStrategy("dp", plan.astype(np.intp)))
    res.summary.update(
        {
            "dp_cost_g": float(sol.total_cost),
            "dp_soc_points": int(soc_points),
            "dp_evaluations": int(sol.evaluations),
            "dp_solve_s": t_solve,
            "runtime_s": t_solve + res.summary["runtime_s"],
        }
    )
    return res


__all__ = [
    "THESIS_SOC_POINTS",
    "dp_shifts",
    "build_dp",
    "run_dp",
]
