"""The DP is a lower bound of every causal run at equal final SOC (issue 10, finding 2).

Random R-ECMS and ECMS parameter sets within the tuning bounds are run on a cycle (the batch
loop); for the sets on the Pareto front of (least fuel, highest final SOC) the DP is solved to
"final SOC >= that set's final SOC" (less ``EDGE``) on the same plant with the same options.
A set off the front is dominated by a front set A (less fuel, higher final SOC), and the DP to
its own lower final SOC needs no more than the DP to A's, so checking the front checks every
set.

The DP is itself a replayed trajectory on a SOC grid, so it can exceed the true optimum by its
grid error: the bound is checked with a relative slack ``GRID_SLACK`` (stated, small).
"""

from __future__ import annotations

import numpy as np
import pytest

from ems.dp.strategy import run_dp
from ems.strategies import EnergyProblem
from ems.strategies.ecms import ECMS
from ems.strategies.loop import simulate
from ems.strategies.recms import RECMS
from ems.tuning.settings import DEFAULT_BOUNDS

#: Relative slack for the DP's grid error (2600 SOC nodes over the CS window).
GRID_SLACK = 1e-3
#: The DP is solved to "final SOC >= s - EDGE": a run can end on the very edge of the reachable
#: set (e.g. at the CS level just before the last braking), which the DP's interpolated level
#: set cannot certify; 1e-4 is the CS tolerance (0.01 % SOC, about 0.65 g of fuel).
EDGE = 1e-4


def _random_sets(strategy: str, n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {k: rng.uniform(lo, hi, n) for k, (lo, hi) in DEFAULT_BOUNDS[strategy].items()}


def _front(fuel: np.ndarray, soc: np.ndarray) -> np.ndarray:
    """Indices of the sets no other set beats on both fuel (lower) and final SOC (higher)."""
    order = np.lexsort((fuel, -soc))  # highest SOC first, then least fuel
    keep, best = [], np.inf
    for i in order:
        if fuel[i] < best:
            keep.append(i)
            best = fuel[i]
    return np.asarray(keep)


def _check(bevx, cycle: str, strategy: str, n: int, seed: int) -> dict:
    problem = EnergyProblem(bevx, cycle)
    params = _random_sets(strategy, n, seed)
    maker = RECMS if strategy == "recms" else ECMS
    out = simulate(problem, maker(**params), batch=n, keep_series=False)
    # a set the plant's safety layer corrected (an override or its own derate) is not the
    # strategy's own run: a derated vehicle needs less energy than the DP's
    fine = (out.window_violations == 0) & (out.interventions == 0)
    fuel, soc = out.fuel_g[fine], out.soc_final[fine]
    assert fine.sum() >= n // 2, "most random sets should keep the SOC window"
    front = _front(fuel, soc)
    worst = np.inf
    for i in front:
        dp = run_dp(problem, final_soc=float(soc[i]) - EDGE, final_tol=1.0).summary
        assert dp["soc_final"] >= soc[i] - EDGE - 1e-9
        ratio = fuel[i] / dp["fuel_g"]
        worst = min(worst, ratio)
        assert fuel[i] >= dp["fuel_g"] * (1 - GRID_SLACK), (
            cycle,
            strategy,
            {k: float(v[fine][i]) for k, v in params.items()},
            float(fuel[i]),
            float(soc[i]),
            dp["fuel_g"],
        )
    return {"sets": int(fine.sum()), "front": int(front.size), "closest_ratio": worst}


def test_dp_bounds_random_recms_sets(bevx):
    """The default run: HWFET (the shortest of the tuning cycles); every cycle and ECMS too in
    the slow run."""
    got = _check(bevx, "hwfet", "recms", 150, seed=10)
    assert got["front"] >= 2 and got["closest_ratio"] >= 1 - GRID_SLACK


@pytest.mark.slow
@pytest.mark.parametrize("strategy", ["recms", "ecms"])
@pytest.mark.parametrize("cycle", ["udds", "hwfet", "us06", "sc03"])
def test_dp_bounds_random_sets_every_cycle(bevx, cycle, strategy):
    got = _check(bevx, cycle, strategy, 400, seed=11)
    assert got["front"] >= 2
