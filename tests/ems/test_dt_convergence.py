"""Results of the causal strategies as the time step shrinks (issue 11, "Wrong results" 3).

Every rate is per second (engine-speed rate in rpm/s, the start's cost and the R-ECMS residual
spread over at least 1 s, the dwell time in s), and a strategy decides once per control period
(``PlantOptions.control_period_s``, 1 s): between decisions the engine holds its state and
speed, and a decision is judged over the interval it holds (``Plant.decision_span``). At 1 s
steps every figure is the thesis-step one. Measured on UDDS (BEVx, thesis parameters;
``docs/ems.md``), fuel and engine starts:

========  ================  ================  ================
strategy  1 s               0.5 s             0.1 s
========  ================  ================  ================
recms     369.93 g, 28      374.63 g, 31      377.71 g, 33
ecms      322.18 g, 7       322.86 g, 7       324.14 g, 8
rule      298.50 g, 6       314.40 g, 14      305.28 g, 11
========  ================  ================  ================

Fuel agrees within :data:`FUEL_TOL` at every step length; the thermostat's start count is the
least stable (its switching SOCs are crossed at different instants). The SOC window holds at
every step length.
"""

from __future__ import annotations

import pytest

from drivelines.cycles import load_cycle
from drivelines.sim.plant import PlantOptions
from ems.strategies import EnergyProblem, make_strategy, simulate

#: Fuel of a 0.5 s or 0.1 s run relative to the 1 s run, at most (measured: at most +5.3 %).
FUEL_TOL = 0.06
STRATEGIES = ("recms", "ecms", "rule")


@pytest.fixture(scope="module")
def udds_runs(bevx):
    base = load_cycle("udds")
    out = {}
    for dt in (1.0, 0.5, 0.1):
        pr = EnergyProblem(bevx, base if dt == 1.0 else base.resample(dt))
        for s in STRATEGIES:
            out[dt, s] = simulate(pr, make_strategy(s), check_trace=False).summary
    return out


@pytest.mark.parametrize("dt", [0.5, 0.1])
@pytest.mark.parametrize("strategy", STRATEGIES)
def test_shorter_steps_agree_with_one_second(udds_runs, strategy, dt):
    one, short = udds_runs[1.0, strategy], udds_runs[dt, strategy]
    assert short["fuel_g"] == pytest.approx(one["fuel_g"], rel=FUEL_TOL)
    assert short["window_violations"] == one["window_violations"] == 0
    assert abs(short["soc_final"] - one["soc_final"]) < 0.003


@pytest.mark.parametrize("strategy", ["recms", "ecms"])
def test_engine_starts_do_not_scale_with_one_over_dt(udds_runs, strategy):
    """Before the control period, R-ECMS started 566 times at 0.1 s steps (28 at 1 s)."""
    one = udds_runs[1.0, strategy]["engine_starts"]
    for dt in (0.5, 0.1):
        assert abs(udds_runs[dt, strategy]["engine_starts"] - one) <= max(3, 0.25 * one)


def test_one_second_figures_are_the_thesis_step_ones(udds_runs):
    """At 1 s the per-second rates are the per-step ones: the landed UDDS figures."""
    assert udds_runs[1.0, "recms"]["fuel_g"] == pytest.approx(369.9276, abs=1e-3)
    assert udds_runs[1.0, "recms"]["engine_starts"] == 28


def test_tenth_second_steps_keep_the_window(udds_runs):
    for s in STRATEGIES:
        summary = udds_runs[0.1, s]
        assert summary["window_violations"] == 0
        assert 0.05 - 1e-12 <= summary["soc_min_reached"] <= summary["soc_max_reached"] <= 0.9765


def test_decisions_follow_the_control_period():
    opts = PlantOptions()
    assert opts.decisions([1.0] * 4).all()
    d = opts.decisions([0.1] * 25)
    assert d.nonzero()[0].tolist() == [0, 10, 20]
    assert PlantOptions(control_period_s=0.5).decisions([0.2] * 6).nonzero()[0].tolist() == [
        0,
        3,
    ]
    with pytest.raises(Exception, match="control_period_s must be a number > 0 s"):
        PlantOptions(control_period_s=0.0)


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_both_loops_agree_at_short_steps(bevx, strategy):
    pr = EnergyProblem(bevx, load_cycle("udds").resample(0.5))
    fast = simulate(pr, make_strategy(strategy), check_trace=False, backend="numba").summary
    ref = simulate(pr, make_strategy(strategy), check_trace=False, backend="numpy").summary
    assert fast["fuel_g"] == pytest.approx(ref["fuel_g"], rel=1e-9)
    assert fast["engine_starts"] == ref["engine_starts"]
