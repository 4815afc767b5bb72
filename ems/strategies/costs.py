"""The cost of each built-in strategy, written once.

Plain functions: the numpy strategy classes (:class:`~ems.strategies.ecms.ECMS`, :class:`~ems.strategies.recms.RECMS`,
:class:`~ems.strategies.rule_based.Thermostat`, the DP plan replay) call them on (batch x candidate)
arrays, and the compiled loop (:mod:`ems.strategies._fast_loop`) compiles the same source per candidate
(see :mod:`drivelines.components._jit`). The candidate with the smallest cost among the feasible
ones is chosen (the first on ties).
"""

from __future__ import annotations

import numpy as np

from drivelines.components._jit import jitable, sel

__all__ = [
    "RESIDUAL_HORIZON_S",
    "ecms_cost",
    "plan_cost",
    "recms_cost",
    "thermostat_cost",
    "thermostat_on",
]


@jitable
def ecms_cost(
    fuel_g, dt, p_batt, soc, soc_target, half_window, s_chg, s_dis, q_lhv, starting, start_penalty_g
):
    """ECMS (thesis Eq. 5.12): ``m_f + s / Q_LHV * P_batt * p(SOC)`` [g/s], ``s = s_chg`` on
    charge, ``p(SOC) = 1 - x^3`` with ``x = (SOC - target) / half_window``, plus the start
    penalty [g] for a start while the SOC is above the target."""
    s = sel(p_batt < 0, s_chg, s_dis)
    x = (soc - soc_target) / half_window
    corr = 1.0 - x * x * x
    cost = fuel_g / dt + s / q_lhv * p_batt * corr
    return sel((soc > soc_target) & starting, cost + start_penalty_g, cost)


#: Horizon over which the R-ECMS spreads the state's SOC deficit [s]: the thesis' 1 s step
#: (Eq. 5.8 divides by the step, so at other steps the strategy would change with dt).
RESIDUAL_HORIZON_S = 1.0


@jitable
def recms_cost(
    fuel_g, dt, soc_next, regen_soc, soc_target, energy_per_soc_j, r_chg, r_dis, q_lhv, soc
):
    """R-ECMS (thesis Eq. 5.7-5.9): ``m_f + r / Q_LHV * P_res`` [g/s] with the residual power
    ``P_res = (target - (SOC_next + ΔSOC_regen)) * E_soc / dt``, ``r = r_dis`` for a deficit.

    Written per second so that it converges as ``dt`` shrinks: the state's deficit
    ``target - SOC - ΔSOC_regen`` over :data:`RESIDUAL_HORIZON_S` plus the candidate's own
    SOC change over the step, ``(SOC - SOC_next) / dt``; at ``dt`` equal to the horizon this is
    Eq. 5.8 itself (evaluated as written there)."""
    at_horizon = (soc_target - (soc_next + regen_soc)) * energy_per_soc_j / dt
    spread = (
        (soc_target - soc - regen_soc) / RESIDUAL_HORIZON_S + (soc - soc_next) / dt
    ) * energy_per_soc_j
    p_res = sel(dt == RESIDUAL_HORIZON_S, at_horizon, spread)
    r = sel(p_res > 0, r_dis, r_chg)
    return fuel_g / dt + r / q_lhv * p_res


@jitable
def thermostat_on(on, soc, soc_on, soc_off):
    """Thermostat state: on below ``soc_on``, off at or above ``soc_off``, else unchanged."""
    return sel(soc < soc_on, True, sel(soc >= soc_off, False, on))


@jitable
def thermostat_cost(candidate, on, soc, soc_boost, full, best):
    """Distance of a candidate index from the thermostat's target: off when off; when on the
    best-efficiency index, or full power below ``soc_boost``."""
    target = sel(on, sel(soc < soc_boost, full, best), 0)
    return 1.0 * np.abs(candidate - target)


@jitable
def plan_cost(candidate, planned):
    """Distance of a candidate index from a planned one (DP replay)."""
    return 1.0 * np.abs(candidate - planned)
