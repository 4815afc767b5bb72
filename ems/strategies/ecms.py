"""Equivalent consumption minimisation strategy (thesis Eq. 5.12, §5.3.6).

Cost of each candidate (:func:`ems.strategies.costs.ecms_cost`, shared with the compiled loop):
``m_f + s / Q_LHV * P_batt * p(SOC)`` [g/s] with ``s = s_chg`` when the
battery is charged (``P_batt < 0``) and ``s_dis`` otherwise, and the SOC correction
``p(SOC) = 1 - ((SOC - SOC_target) / (ΔSOC / 2))**3`` over the SOC window ΔSOC (Onori, Serrao &
Rizzoni 2016, §5.4). In charge depletion (SOC above the target) an engine start costs
``start_penalty_g`` extra — the correction the thesis adds so the ECMS does not start the
engine above the CS level (§5.4.3).

All parameters may be arrays over a batch of parameter sets.
"""

from __future__ import annotations

import numpy as np

from ems.strategies.costs import ecms_cost
from ems.strategies.problem import EnergyProblem
from ems.strategies.settings import ECMSSettings


class ECMS:
    """ECMS over candidate engine speeds.

    Parameters (defaults, domains and help: :class:`~ems.strategies.settings.ECMSSettings`)
    ----------
    s_chg, s_dis : float or array
        Equivalence factors for charging and discharging [-].
    start_penalty_g : float
        Extra cost of an engine start while the SOC is above the target [g].
    """

    name = "ecms"

    def __init__(
        self,
        s_chg=ECMSSettings.s_chg,
        s_dis=ECMSSettings.s_dis,
        start_penalty_g: float = ECMSSettings.start_penalty_g,
    ):
        self.s_chg = np.atleast_1d(np.asarray(s_chg, float))
        self.s_dis = np.atleast_1d(np.asarray(s_dis, float))
        self.start_penalty_g = float(start_penalty_g)

    def reset(self, problem: EnergyProblem, batch: int) -> None:
        self.problem = problem
        self.s_chg_b = np.broadcast_to(self.s_chg, (batch,))[:, None]
        self.s_dis_b = np.broadcast_to(self.s_dis, (batch,))[:, None]
        self.half_window = 0.5 * (problem.soc_max - problem.soc_min)

    def fast_spec(self, batch: int):
        """Kernel kind and per-member parameters for :mod:`ems.strategies._fast_loop`."""
        from ems.strategies._fast_loop import ECMS_KIND

        params = np.zeros((batch, 3))
        params[:, 0], params[:, 1] = self.s_chg_b[:, 0], self.s_dis_b[:, 0]
        params[:, 2] = self.start_penalty_g
        return ECMS_KIND, params, np.zeros((1, 1)), 0

    def choose(self, k, soc, index, candidates, out, ok, starting):
        pr = self.problem
        cost = ecms_cost(
            out.fuel_g,
            pr.decision_span[0][k],
            out.battery_power_w,
            soc[:, None],
            pr.soc_target,
            self.half_window,
            self.s_chg_b,
            self.s_dis_b,
            pr.q_lhv_j_per_g,
            starting,
            self.start_penalty_g,
        )
        return np.argmin(np.where(ok, cost, np.inf), axis=1)


__all__ = [
    "ECMS",
]
