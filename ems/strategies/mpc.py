"""Energy model predictive control (strategy ``mpc``): a receding-horizon DP on the plant.

At each decision (:meth:`PlantOptions.decisions`, every step at the default 1 s control
period) the strategy plans the next ``horizon_s`` seconds of the cycle on the demand its
preview gives (:mod:`ems.strategies.preview`: the plant's own, or a noisy prediction), with
the states SOC and engine node and the plant's own candidates, start/stop rules and start
costs, by dynamic programming inside the horizon (:class:`~ems.strategies.horizon_dp.HorizonDP`),
and applies the first decision. Stage cost: fuel. Terminal cost
(:class:`~ems.strategies.horizon_dp.Terminal`): the fuel value of the SOC at the APU's best
efficiency, ``lambda = E_soc / (Q_LHV * eta_best)`` times ``lambda_scale``, plus
``soc_weight`` g per (percentage point)² off the target; once the cycle's end is inside the
horizon, the DP's own final condition (SOC at the target within ±0.01 %, the engine off at a
standstill end) as a soft constraint of ``end_weight * lambda`` per unit SOC outside it.

It implements the loop's :class:`~ems.strategies.loop.Strategy` protocol and runs in
:func:`ems.strategies.loop.simulate` (numpy path; the safety layer, MDT and window rules are
the loop's, the first stage of each plan is restricted to the loop's allowed candidates). It
uses only the plant's interface (demand, step, APU table, battery), so any vehicle with an
engine can use it; a vehicle without one gets the loop's :class:`ParameterError`.

A plan that fails (no feasible first step, a numerical failure) falls back to the shifted
previous plan, else to the thermostat's action (:class:`~ems.strategies.rule_based.Thermostat`):
counted in ``mpc_fallbacks``, never an exception or a NaN.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any, cast

import numpy as np

from ems.strategies.horizon_dp import HorizonDP, HorizonPlan, Terminal, best_efficiency
from ems.strategies.preview import make_preview
from ems.strategies.rule_based import Thermostat
from ems.strategies.settings import MPCSettings

__all__ = ["EnergyMPC", "FINAL_SOC_TOL", "decision_stages", "horizon_steps"]

#: Final-SOC tolerance of the soft end condition: the DP's own (``final_soc_window``).
FINAL_SOC_TOL = 1.0e-4


def horizon_steps(dt_s: np.ndarray, horizon_s: float) -> np.ndarray:
    """Number of plant steps each step's horizon covers: the steps starting within
    ``horizon_s`` of it (at least one, at most to the cycle's end)."""
    start = np.concatenate(([0.0], np.cumsum(dt_s)[:-1]))
    end = np.searchsorted(start, start + float(horizon_s) - 1e-9, side="left")
    return np.maximum(end - np.arange(dt_s.size), 1)


def decision_stages(decide, dt, demand):
    """The horizon's steps grouped into the plan's stages: one stage per decision.

    Between decisions the loop holds the engine (:meth:`PlantOptions.decisions`), so the plan
    decides only where the loop will: stage 0 is the plant's own step ``k`` followed by the
    steps it holds (returned as ``hold``, stepped one by one at the held engine node); each
    later stage is the interval from one decision to the next, with its length and its
    energy-mean demand (as :attr:`Plant.decision_span`). At a control period equal to the step
    (the default 1 s) every step is a stage and nothing is held.

    Parameters
    ----------
    decide : ndarray of bool (n,)
        Whether the loop decides at each step of the horizon (``decide[0]`` is this decision).
    dt, demand : ndarray (n,)
        Step lengths [s] and previewed demand [W].

    Returns
    -------
    dt_stages, demand_stages : ndarray (S,)
        Stage lengths [s] and mean demands [W] (stage 0: step ``k`` itself).
    hold : tuple of ndarray
        Lengths and demands of the steps held after step ``k`` within stage 0.
    starts : ndarray of int (S,)
        First step of each stage, relative to ``k``.
    """
    decide = np.asarray(decide, bool).copy()
    decide[0] = True
    starts = np.flatnonzero(decide)
    counts = np.diff(np.append(starts, dt.size))
    dt_st = np.add.reduceat(dt, starts)
    mean = np.add.reduceat(dt * demand, starts) / dt_st
    dem_st = np.where(counts == 1, demand[starts], mean)  # single steps stay bit-for-bit
    dt_st[0], dem_st[0] = dt[0], demand[0]
    hold = (dt[1 : counts[0]], demand[1 : counts[0]])
    return dt_st, dem_st, hold, starts


class EnergyMPC:
    """Energy MPC over the plant's candidates (parameters: :class:`MPCSettings`).

    Parameters
    ----------
    **settings
        Any field of :class:`~ems.strategies.settings.MPCSettings` (``horizon_s``,
        ``preview``, ``noise``, ``noise_seed``, ``lambda_scale``, ``soc_weight``,
        ``end_weight``, ``soc_points``); validated against its domain here, before any solve.
    """

    name = "mpc"

    def __init__(self, **settings: Any) -> None:
        self.settings: MPCSettings = cast(MPCSettings, MPCSettings.from_overrides(settings))
        #: replaces the horizon solve (tests inject failures here)
        self.solver_hook = None

    def reset(self, problem, batch: int) -> None:
        st = self.settings
        self.problem = problem
        self.dp = HorizonDP(problem, int(st.soc_points))
        self.preview = make_preview(problem, st.preview, st.noise, int(st.noise_seed))
        self.steps = horizon_steps(np.asarray(problem.dt_s, float), st.horizon_s)
        self.decide = problem.options.decisions(problem.dt_s)
        eta = best_efficiency(problem)
        self.lam_g = (
            st.lambda_scale * problem.battery_energy_per_soc_j / (problem.q_lhv_j_per_g * eta)
        )
        self.cs_terminal = Terminal(float(problem.soc_target), self.lam_g, st.soc_weight * 1.0e4)
        standstill = bool(problem.speed_mps[-1] <= 0.01)
        self.end_terminal = Terminal(
            float(problem.soc_target),
            self.lam_g,
            end=True,
            tol=FINAL_SOC_TOL,
            end_g=st.end_weight * self.lam_g,
            engine_on_g=10.0 * float(problem.start_fuel_g) if standstill else 0.0,
        )
        self.regen = None
        if st.regen_credit > 0:
            from ems.strategies.recms import MIN_BRAKING_DECEL_MPS2, regen_predictor

            table = regen_predictor(problem.vehicle, float(problem.soc_target))
            self.regen = lambda v: st.regen_credit * float(table(v, MIN_BRAKING_DECEL_MPS2))
        self.rule = Thermostat()
        self.rule.reset(problem, batch)
        self.plans: list[tuple[int, HorizonPlan, np.ndarray] | None] = [None] * batch
        self._starts = np.zeros(1, np.intp)
        self.times_ms: list[float] = []
        self.fallbacks = 0
        self.fallback_steps: list[int] = []

    def _solve(self, k, soc, index, cand, ok) -> HorizonPlan:
        n = int(self.steps[k])
        dt, demand = self.preview.window(k, n)
        end = k + n >= self.problem.n_steps
        terminal = self.end_terminal if end else self.cs_terminal
        if not end and self.regen is not None:  # the kinetic energy that braking will return
            credit = self.regen(self.preview.end_speed(k, n))
            terminal = replace(terminal, target=terminal.target - credit)
        dt, demand, hold, self._starts = decision_stages(self.decide[k : k + n], dt, demand)
        if self.solver_hook is not None:
            return self.solver_hook(k, soc, index, cand, ok, dt, demand, terminal)
        return self.dp.solve(k, soc, index, cand, ok, dt, demand, terminal, hold=hold)

    def _fallback(self, b, k, soc, index, cand, predicted, ok, starting) -> int:
        """The shifted previous plan's next node among the allowed candidates, else the
        thermostat's choice."""
        self.fallbacks += 1
        self.fallback_steps.append(int(k))
        saved = self.plans[b]
        if saved is not None:
            k0, plan, starts = saved
            j = int(np.searchsorted(starts, k - k0, side="right")) - 1  # the stage of step k
            if 0 <= j < plan.nodes.size:
                target = int(plan.nodes[j])
                reach = self.problem.apu.follow(np.full(cand.shape, index), cand)
                good = ok & (reach == target)
                if good.any():
                    return int(np.argmin(np.where(good, np.abs(cand - target), np.inf)))
        col = self.rule.choose(
            k, np.array([soc]), np.array([index]), cand[None, :], predicted, ok[None, :], None
        )
        return int(col[0])

    def choose(self, k, soc, index, candidates, predicted, ok, starting) -> np.ndarray:
        cols = np.zeros(np.shape(soc)[0], np.intp)
        for b in range(cols.size):
            cand, allowed = candidates[b], ok[b]
            s, e = float(soc[b]), int(index[b])
            if not self.decide[k]:  # between decisions the loop holds the engine's state
                cols[b] = int(np.argmax(cand == e)) if np.any(cand == e) else 0
                continue
            t0 = time.perf_counter()
            try:
                plan = self._solve(k, s, e, cand, allowed)
                good = plan.feasible and bool(np.isfinite(plan.cost[plan.column]))
            except (ArithmeticError, ValueError, IndexError):
                plan, good = None, False
            self.times_ms.append(1e3 * (time.perf_counter() - t0))
            if good and plan is not None:
                self.plans[b] = (k, plan, self._starts)
                cols[b] = plan.column
            else:
                cols[b] = self._fallback(b, k, s, e, cand, predicted, allowed, starting[b])
        return cols

    def report(self) -> dict[str, Any]:
        """The MPC's keys of the run summary: solve times [ms], fallbacks, horizon, preview,
        and the terminal weights used."""
        t = np.asarray(self.times_ms, float)
        st = self.settings
        return {
            "solve_time_ms_median": float(np.median(t)) if t.size else 0.0,
            "solve_time_ms_p90": float(np.percentile(t, 90)) if t.size else 0.0,
            "solve_time_ms_max": float(np.max(t)) if t.size else 0.0,
            "mpc_solves": int(t.size),
            "mpc_fallbacks": int(self.fallbacks),
            "mpc_fallback_steps": self.fallback_steps[:20],
            "horizon_s": float(st.horizon_s),
            "preview": st.preview,
            "preview_noise": float(st.noise) if st.preview == "noisy" else 0.0,
            "mpc_lambda_g_per_pct_soc": self.lam_g / 100.0,
            "mpc_settings": st.as_dict(),
        }
