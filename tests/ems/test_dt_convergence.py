"""Results of the causal strategies as the time step shrinks (issue 11, "Wrong results" 3).

Every rate is per second (engine-speed rate in rpm/s, the start's cost and the R-ECMS residual
spread over at least 1 s, the dwell time in s), so that at 1 s steps every figure is the
thesis-step one and the runs approach each other at shorter steps. Measured on UDDS (BEVx,
thesis parameters; ``docs/ems.md``):

========  ================  ================  ================
strategy  1 s               0.5 s             0.1 s
========  ================  ================  ================
recms     369.93 g, 28      374.82 g, 26      not converged
ecms      322.18 g, 7       343.21 g, 12      not converged
rule      298.50 g, 6       310.87 g, 17      ~321 g, ~25
========  ================  ================  ================

So 1 s -> 0.5 s agree within :data:`FUEL_TOL_05` in fuel; the start counts do not converge for
ECMS and the rule, and at 0.1 s ECMS and R-ECMS stop and restart the engine every few steps (a
speed change's kinetic energy over a 0.1 s step dwarfs the steady point the start is judged
by): that case is an expected failure here, stated, not hidden. The SOC window holds at every
step length.
"""

from __future__ import annotations

import pytest

from drivelines.cycles import load_cycle
from ems.strategies import EnergyProblem, make_strategy, simulate

#: Fuel of a 0.5 s run relative to the 1 s run, at most (measured: +1.3 %, +6.5 %, +4.1 %).
FUEL_TOL_05 = 0.08


@pytest.fixture(scope="module")
def udds_runs(bevx):
    base = load_cycle("udds")
    out = {}
    for dt in (1.0, 0.5):
        pr = EnergyProblem(bevx, base if dt == 1.0 else base.resample(dt))
        for s in ("recms", "ecms", "rule"):
            out[dt, s] = simulate(pr, make_strategy(s), check_trace=False).summary
    return out


@pytest.mark.parametrize("strategy", ["recms", "ecms", "rule"])
def test_half_second_steps_agree_with_one_second(udds_runs, strategy):
    one, half = udds_runs[1.0, strategy], udds_runs[0.5, strategy]
    assert half["fuel_g"] == pytest.approx(one["fuel_g"], rel=FUEL_TOL_05)
    assert half["window_violations"] == one["window_violations"] == 0
    assert abs(half["soc_final"] - one["soc_final"]) < 0.003


def test_one_second_figures_are_the_thesis_step_ones(udds_runs):
    """At 1 s the per-second rates are the per-step ones: the landed UDDS figures."""
    assert udds_runs[1.0, "recms"]["fuel_g"] == pytest.approx(369.9276, abs=1e-3)
    assert udds_runs[1.0, "recms"]["engine_starts"] == 28


@pytest.mark.slow
@pytest.mark.parametrize("strategy", ["recms", "ecms", "rule"])
def test_tenth_second_steps_keep_the_window(bevx, strategy):
    pr = EnergyProblem(bevx, load_cycle("udds").resample(0.1))
    s = simulate(pr, make_strategy(strategy), check_trace=False).summary
    assert s["window_violations"] == 0
    assert pr.soc_min - 1e-12 <= s["soc_min_reached"] <= s["soc_max_reached"] <= pr.soc_ceiling


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="ECMS/R-ECMS thrash at 0.1 s steps (see module doc)")
@pytest.mark.parametrize("strategy", ["recms", "ecms"])
def test_tenth_second_steps_converge(bevx, strategy):
    pr1 = EnergyProblem(bevx, "udds")
    pr = EnergyProblem(bevx, load_cycle("udds").resample(0.1))
    one = simulate(pr1, make_strategy(strategy)).summary
    tenth = simulate(pr, make_strategy(strategy), check_trace=False).summary
    assert tenth["fuel_g"] == pytest.approx(one["fuel_g"], rel=0.1)
