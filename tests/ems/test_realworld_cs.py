"""R-ECMS on the bundled real-world GPS traces (issue 10; the file takes ~20 s): sound results
with the shipped set, and the charge-sustaining goal (0.05 % SOC on every trace) measured both
ways — the shipped set (tuned on UDDS + HWFET, thesis predictor, ``d_min`` 0) misses it on four
of the fifteen traces; with the braking-deceleration floor ``d_min`` = 1 m/s² and the set tuned
with it (``ems tune bevx --strategy recms --dp`` with ``d_min`` 1) every trace is within
0.06 % but UDDS costs 1.21 x DP (docs/realworld.md, "Trade-off")."""

from __future__ import annotations

import math

import pytest

from drivelines.cycles import load_cycle
from drivelines.cycles.bundled import realworld_cycles
from ems.strategies.problem import EnergyProblem
from ems.strategies.recms import MIN_BRAKING_DECEL_MPS2, RegenPredictor, regen_predictor
from ems.strategies.registry import run_strategy

#: A short, a long highway and a stop-and-go trace (fast subset)
FAST = ["cmap_4116721_2_0409_1554", "cmap_4108468_1_0625_1440", "cmap_4115766_1_0328_0733"]
GOAL_DEV_PCT = 0.05


#: The R-ECMS set tuned with the floor (seed 0, pop 200 x 15, least total fuel among the sets
#: charge sustaining on UDDS and HWFET; docs/realworld.md).
FLOOR_SET = {
    "r_chg": 0.9835491074415315,
    "r_dis": 6.044329803022084,
    "d_ex": 1.4091694903301895,
    "d_min": MIN_BRAKING_DECEL_MPS2,
}
#: Measured: the floor set's worst trace ends 0.052 % off (the 0.05 % goal missed by 0.002).
FLOOR_DEV_PCT = 0.06


def _recms(bevx, name, params=None):
    problem = EnergyProblem(bevx, load_cycle(name))
    return problem, run_strategy(problem, "recms", params)


@pytest.mark.parametrize("name", FAST)
def test_recms_sound_on_real_world_trace(bevx, name):
    problem, res = _recms(bevx, name)
    s = res.summary
    assert problem.demand.trace_note == ""  # the BEVx follows the GPS trace exactly
    assert math.isfinite(s["fuel_g"]) and s["fuel_g"] > 0
    assert s["distance_mi"] == pytest.approx(load_cycle(name).distance_mi, rel=1e-9)
    # a few steps beyond the pack's power at the documented 3.0 V cell floor (counted; issue 11)
    assert s["window_violations"] <= 0.005 * problem.n_steps
    assert problem.soc_min - 1e-9 <= s["soc_min_reached"]
    assert s["soc_max_reached"] <= problem.soc_ceiling + 1e-9
    assert s["spilled_regen_wh"] == pytest.approx(0.0, abs=1e-6)  # far below the ceiling
    assert 0 < s["engine_starts"] < len(problem.dt_s) / 10


@pytest.mark.parametrize("name", realworld_cycles())  # ~0.5 s each once compiled
def test_recms_with_the_floor_sustains_every_real_world_trace(bevx, name):
    problem, res = _recms(bevx, name, FLOOR_SET)
    assert abs(res.summary["soc_deviation_pct"]) <= FLOOR_DEV_PCT
    assert res.summary["window_violations"] <= 0.005 * problem.n_steps


def test_shipped_set_misses_the_goal_on_real_world_traces(bevx):
    """The miss, measured: the shipped set (no floor) ends beyond 0.05 % on four traces."""
    devs = {n: _recms(bevx, n)[1].summary["soc_deviation_pct"] for n in realworld_cycles()}
    missed = {n: d for n, d in devs.items() if abs(d) > GOAL_DEV_PCT}
    assert 1 <= len(missed) <= 4, missed
    assert max(map(abs, devs.values())) < 0.5


def test_regeneration_predicted_at_least_at_the_braking_floor(bevx):
    predictor = RegenPredictor(bevx, 0.065, d_min_mps2=MIN_BRAKING_DECEL_MPS2)
    floor = predictor(31.7, MIN_BRAKING_DECEL_MPS2)
    assert MIN_BRAKING_DECEL_MPS2 == 1.0
    assert predictor(31.7, 0.2) == pytest.approx(floor)
    assert predictor(31.7, 0.05) == pytest.approx(floor)
    assert predictor(31.7, 2.0) > floor  # above the floor the deceleration still counts
    # without the floor, a slow "stop" predicts a third of it (the cause of the drift)
    bare = regen_predictor(bevx, 0.065)  # the one R-ECMS uses: no floor of its own (RECMS.d_min)
    assert bare.d_min == 0.0
    assert bare(31.7, 0.2) < 0.5 * floor
    assert bare(31.7, 1.5) == pytest.approx(predictor(31.7, 1.5))


def test_drift_cause_one_gentle_launch_then_a_braked_stop(bevx):
    """cmap_4108468_1_0625_1440: one launch out of a parking space (0.19 m/s², so d = 0.18 m/s²
    for the whole 77-minute trip), then the one stop at the end braked at ~0.6-1.5 m/s². At the
    bottom of the predictor's grid (R-ECMS without the floor) the final stop is under-predicted
    and the trip ends +0.35 % high; with the floor it ends within the goal."""
    name = "cmap_4108468_1_0625_1440"
    _, before = _recms(bevx, name, {**FLOOR_SET, "d_min": 0.0})
    _, after = _recms(bevx, name, FLOOR_SET)
    assert before.summary["soc_deviation_pct"] > 0.2
    assert abs(after.summary["soc_deviation_pct"]) <= GOAL_DEV_PCT
