"""The cost of each built-in strategy, written once.

Scalar numba functions (``inline="always"``): the compiled loop (:mod:`ems._fast_loop`) calls
them per candidate, and the numpy strategy classes (:class:`~ems.ecms.ECMS`,
:class:`~ems.recms.RECMS`, :class:`~ems.rule_based.Thermostat`, the DP plan replay) call the
array loops below, which call the same functions. Costs are compared within one step; the
candidate with the smallest cost among the feasible ones is chosen (first on ties).
"""

from __future__ import annotations

import numpy as np

from drivelines.components._jit import njit

__all__ = ["ecms_cost", "ecms_costs", "plan_cost", "plan_costs", "recms_cost", "recms_costs",
           "thermostat_cost", "thermostat_costs", "thermostat_on", "thermostat_on_many"]


@njit(cache=True, inline="always")
def ecms_cost(fuel_g, dt, p_batt, soc, soc_target, half_window, s_chg, s_dis, q_lhv, starting,
              start_penalty_g):
    """ECMS (thesis Eq. 5.12): ``m_f + s / Q_LHV * P_batt * p(SOC)`` [g/s], ``s = s_chg`` on
    charge, ``p(SOC) = 1 - x^3`` with ``x = (SOC - target) / half_window``, plus the start
    penalty [g] for a start while the SOC is above the target."""
    s = s_chg if p_batt < 0 else s_dis
    x = (soc - soc_target) / half_window
    corr = 1.0 - x * x * x
    cost = fuel_g / dt + s / q_lhv * p_batt * corr
    if soc > soc_target and starting:
        cost += start_penalty_g
    return cost


@njit(cache=True, inline="always")
def recms_cost(fuel_g, dt, soc_next, regen_soc, soc_target, energy_per_soc_j, r_chg, r_dis,
               q_lhv):
    """R-ECMS (thesis Eq. 5.7-5.9): ``m_f + r / Q_LHV * P_res`` [g/s] with the residual power
    ``P_res = (target - (SOC_next + ΔSOC_regen)) * E_soc / dt``, ``r = r_dis`` for a deficit."""
    final = soc_next + regen_soc
    p_res = (soc_target - final) * energy_per_soc_j / dt
    r = r_dis if p_res > 0 else r_chg
    return fuel_g / dt + r / q_lhv * p_res


@njit(cache=True, inline="always")
def thermostat_on(on, soc, soc_on, soc_off):
    """Thermostat state: on below ``soc_on``, off at or above ``soc_off``, else unchanged."""
    if soc < soc_on:
        return True
    if soc >= soc_off:
        return False
    return on


@njit(cache=True, inline="always")
def thermostat_cost(candidate, on, soc, soc_boost, full, best):
    """Distance of a candidate index from the thermostat's target: off when off; when on the
    best-efficiency index, or full power below ``soc_boost``."""
    target = 0
    if on:
        target = full if soc < soc_boost else best
    return float(abs(candidate - target))


@njit(cache=True, inline="always")
def plan_cost(candidate, planned):
    """Distance of a candidate index from a planned one (DP replay)."""
    return float(abs(candidate - planned))


# --- array loops for the numpy classes: (B, C) candidates, (B,) members ----------------------
@njit(cache=True)
def ecms_costs(fuel_g, dt, p_batt, soc, soc_target, half_window, s_chg, s_dis, q_lhv,
               starting, start_penalty_g):
    nb, nc = fuel_g.shape
    out = np.empty((nb, nc))
    for b in range(nb):
        for j in range(nc):
            out[b, j] = ecms_cost(fuel_g[b, j], dt, p_batt[b, j], soc[b], soc_target,
                                  half_window, s_chg[b], s_dis[b], q_lhv, starting[b, j],
                                  start_penalty_g)
    return out


@njit(cache=True)
def recms_costs(fuel_g, dt, soc_next, regen_soc, soc_target, energy_per_soc_j, r_chg, r_dis,
                q_lhv):
    nb, nc = fuel_g.shape
    out = np.empty((nb, nc))
    for b in range(nb):
        for j in range(nc):
            out[b, j] = recms_cost(fuel_g[b, j], dt, soc_next[b, j], regen_soc[b], soc_target,
                                   energy_per_soc_j, r_chg[b], r_dis[b], q_lhv)
    return out


@njit(cache=True)
def thermostat_on_many(on, soc, soc_on, soc_off):
    out = np.empty(on.size, dtype=np.bool_)
    for b in range(on.size):
        out[b] = thermostat_on(on[b], soc[b], soc_on, soc_off)
    return out


@njit(cache=True)
def thermostat_costs(candidates, on, soc, soc_boost, full, best):
    nb, nc = candidates.shape
    out = np.empty((nb, nc))
    for b in range(nb):
        for j in range(nc):
            out[b, j] = thermostat_cost(candidates[b, j], on[b], soc[b], soc_boost, full, best)
    return out


@njit(cache=True)
def plan_costs(candidates, planned):
    nb, nc = candidates.shape
    out = np.empty((nb, nc))
    for b in range(nb):
        for j in range(nc):
            out[b, j] = plan_cost(candidates[b, j], planned)
    return out


def f64(a, shape) -> np.ndarray:
    """Contiguous float64 array broadcast to ``shape``."""
    return np.ascontiguousarray(np.broadcast_to(np.asarray(a, float), shape))
