"""Thermostat rule-based baseline: engine on below a low SOC, off above a high SOC.

When on, the engine runs at its best point: the grid speed of highest APU efficiency
(electrical output per fuel energy), reached within the candidate window. Below a floor margin
(``soc_boost``, default 20 % of the window above its bottom) it runs at full APU power instead,
so that a long high-power demand (US06) cannot pull the SOC through the window's floor while
the engine sits at its efficient point.
"""

from __future__ import annotations

import numpy as np

from ems.strategies.costs import thermostat_cost, thermostat_on
from ems.strategies.problem import EnergyProblem


class Thermostat:
    """Parameters
    ----------
    soc_on : float, optional
        Start the engine below this SOC (default: 0.3 of the window above its bottom).
    soc_off : float, optional
        Stop above this SOC (default: the target).
    """

    name = "rule"

    def __init__(
        self,
        soc_on: float | None = None,
        soc_off: float | None = None,
        soc_boost: float | None = None,
    ):
        self.soc_on_arg, self.soc_off_arg, self.soc_boost_arg = soc_on, soc_off, soc_boost

    def reset(self, problem: EnergyProblem, batch: int) -> None:
        self.problem = problem
        lo, hi = problem.soc_min, problem.soc_target
        self.soc_on = lo + 0.3 * (hi - lo) if self.soc_on_arg is None else self.soc_on_arg
        self.soc_off = hi if self.soc_off_arg is None else self.soc_off_arg
        self.soc_boost = lo + 0.2 * (hi - lo) if self.soc_boost_arg is None else self.soc_boost_arg
        table = problem.apu
        eff = np.where(
            table.fuel_g_per_s > 0,
            table.power_w / np.maximum(table.fuel_g_per_s * problem.q_lhv_j_per_g, 1e-12),
            0.0,
        )
        self.best = int(np.argmax(eff))
        self.full = int(np.argmax(table.power_w))
        self.on = np.zeros(batch, bool)

    def fast_spec(self, batch: int):
        """Kernel kind and per-member parameters for :mod:`ems.strategies._fast_loop`."""
        from ems.strategies._fast_loop import RULE_KIND

        params = np.zeros((batch, 4))
        params[:, 0], params[:, 1], params[:, 2] = self.soc_on, self.soc_off, self.soc_boost
        params[:, 3] = self.full
        return RULE_KIND, params, np.zeros((1, 1)), self.best

    def choose(self, k, soc, index, candidates, out, ok, starting):
        self.on = thermostat_on(self.on, soc, self.soc_on, self.soc_off)
        dist = thermostat_cost(
            candidates, self.on[:, None], soc[:, None], self.soc_boost, self.full, self.best
        )
        return np.argmin(np.where(ok, dist, np.inf), axis=1)


__all__ = [
    "Thermostat",
]
