"""The energy MPC (strategy ``mpc``): settings refused before any solve, the preview models, the
DP inside the horizon against the plant and the full DP, the soft end condition, the fallback,
and the CLI keys. Short cycle pieces and short horizons; the full-cycle goals are ``slow``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drivelines.cycles.cycles import Cycle, load_cycle
from drivelines.errors import ParameterError
from ems import cli
from ems.dp.reference import compare_with_dp
from ems.dp.strategy import run_dp
from ems.strategies.horizon_dp import INFEASIBLE_G, HorizonDP, HorizonPlan, Terminal
from ems.strategies.loop import simulate
from ems.strategies.mpc import EnergyMPC, decision_stages, horizon_steps
from ems.strategies.preview import NOISE_REFERENCE_S, NoisyPreview, PerfectPreview
from ems.strategies.problem import EnergyProblem
from ems.strategies.registry import make_strategy, run_strategy


def _piece(name: str, start: int, seconds: int) -> Cycle:
    c = load_cycle(name)
    sl = slice(start, start + seconds + 1)
    t = c.time_s[sl] - c.time_s[start]
    return Cycle(f"{name}_{start}_{seconds}", t, c.speed_mps[sl], c.grade[sl])


@pytest.fixture(scope="module")
def highway(bevx):
    """80 s of HWFET from rest (the engine must run to end at the target), ending stopped."""
    c = load_cycle("hwfet")
    t, v = c.time_s[:81], c.speed_mps[:81].copy()
    v[-12:] = np.linspace(v[-12], 0.0, 12)  # brake to rest over the last 11 s
    return EnergyProblem(bevx, Cycle("hwfet_80s_stop", t, v))


# ---- settings and vehicles: refused before any solve -----------------------------------------
@pytest.mark.parametrize(
    "params, match",
    [
        ({"horizon_s": 0}, r"'horizon_s' = 0 is outside its domain \[1, 600\]"),
        ({"horizon_s": float("nan")}, "horizon_s"),
        ({"lambda_scale": -1}, r"'lambda_scale' = -1 is outside"),
        ({"soc_weight": 1e9}, "soc_weight"),
        ({"end_weight": 0.5}, "end_weight"),
        ({"soc_points": 2}, "soc_points"),
        ({"soc_points": 30.5}, "must be a whole number"),
        ({"preview": "noisey"}, "did you mean 'noisy'"),
        ({"horizn_s": 3}, "did you mean 'horizon_s'"),
    ],
)
def test_bad_settings_are_refused_before_any_solve(params, match):
    with pytest.raises(ParameterError, match=match):
        make_strategy("mpc", params)
    with pytest.raises(ParameterError, match=match):
        EnergyMPC(**params)


def test_vehicle_without_an_engine_is_refused(spark):
    problem = EnergyProblem(spark, _piece("udds", 0, 20))
    with pytest.raises(ParameterError, match="vehicle 'spark_ev' has no APU; strategy 'mpc'"):
        run_strategy(problem, "mpc", {"horizon_s": 5})


def test_horizon_steps_cover_the_horizon_and_stop_at_the_end():
    n = horizon_steps(np.ones(10), 3.0)
    np.testing.assert_array_equal(n, [3, 3, 3, 3, 3, 3, 3, 3, 2, 1])
    np.testing.assert_array_equal(horizon_steps(np.full(4, 0.5), 1.0), [2, 2, 2, 1])


# ---- preview -----------------------------------------------------------------------------------
def test_perfect_preview_is_the_plant_demand(highway):
    dt, demand = PerfectPreview(highway).window(10, 20)
    np.testing.assert_array_equal(demand, highway.demand_w[10:30])
    np.testing.assert_array_equal(dt, highway.dt_s[10:30])
    assert PerfectPreview(highway).window(75, 20)[1].size == highway.n_steps - 75


def test_noisy_preview_is_seeded_exact_now_and_grows_with_distance(bevx):
    problem = EnergyProblem(bevx, "udds")
    a, b = NoisyPreview(problem, 0.2, seed=3), NoisyPreview(problem, 0.2, seed=3)
    np.testing.assert_array_equal(a.window(100, 30)[1], b.window(100, 30)[1])
    other = NoisyPreview(problem, 0.2, seed=4).window(100, 30)[1]
    assert not np.array_equal(other, a.window(100, 30)[1])
    assert a.window(100, 30)[1][0] == problem.demand_w[100]  # the current step is known
    errors = np.array([a.errors(k, 40) for k in range(0, 1200, 3)])
    std = errors.std(axis=0)
    assert std[0] == 0
    # a random walk: sigma at the reference distance, sqrt growth
    assert std[5] < std[20] < std[40]
    assert abs(std[int(NOISE_REFERENCE_S)] / 0.2 - 1) < 0.2
    assert abs(std[40] / std[10] - 2) < 0.4


# ---- the DP inside the horizon -----------------------------------------------------------------
def test_first_stage_is_the_plant_step_and_backends_agree(highway):
    k, soc, index = 20, 0.064, 5
    apu = highway.apu
    cand = apu.command_candidates(np.array([[index]]), highway.options.shifts()[None, :])[0]
    ok = np.ones(cand.shape, bool)
    dt, demand = PerfectPreview(highway).window(k, 10)
    term = Terminal(highway.soc_target, 5000.0, 2e5)
    plans = [
        HorizonDP(highway, 31, backend=b).solve(k, soc, index, cand, ok, dt, demand, term)
        for b in ("auto", "numpy")
    ]
    np.testing.assert_allclose(plans[0].cost, plans[1].cost, rtol=1e-12)
    plan = plans[0]
    step = highway.step(k, soc, index, apu.follow(index, cand[plan.column]))
    assert plan.soc[0] == pytest.approx(float(step.soc_next), abs=0)
    assert plan.nodes.size == 10 and plan.feasible


def test_terminal_costs():
    cs = Terminal(0.065, 5000.0, 1e5)
    c = cs.cost(np.array([0.064, 0.065, 0.066]), 3)
    assert c.shape == (3, 3) and c[1, 0] == 0 and c[0, 0] > 0 > c[2, 0]
    end = Terminal(0.065, 5000.0, end=True, tol=1e-4, end_g=1e5, engine_on_g=8.0)
    c = end.cost(np.array([0.06505, 0.0648]), 2)
    assert c[0, 0] == 0 and c[0, 1] == 8.0 and c[1, 0] == pytest.approx(1e5 * 1e-4)


def test_a_horizon_over_the_whole_piece_is_the_dp(highway):
    """With the cycle's end inside the horizon from the start the MPC solves the DP's own
    problem (on its local grid): the final SOC in the DP's window, the fuel within 2.5 %."""
    res = run_strategy(highway, "mpc", {"horizon_s": 90})
    dp = run_dp(highway, 600)
    s = res.summary
    assert abs(s["soc_deviation_pct"]) <= 0.01  # the soft end condition holds
    assert s["fuel_g"] > 0 and s["engine_starts"] >= 1
    assert s["fuel_g"] <= 1.025 * dp.summary["fuel_g"]  # 61 local nodes vs 600 (docs)
    assert s["mpc_fallbacks"] == 0 and s["window_violations"] == 0
    assert s["solve_time_ms_max"] >= s["solve_time_ms_median"] > 0
    assert res.speed_rpm[-1] == 0  # the engine off at the standstill end, as the DP's


def test_without_the_end_condition_the_run_misses_the_target(highway):
    """The end condition is what brings the SOC to the target: a weak one misses it."""
    weak = run_strategy(highway, "mpc", {"horizon_s": 90, "end_weight": 1.0})
    assert abs(weak.summary["soc_deviation_pct"]) > 0.01


def test_the_terminal_cost_keeps_the_soc_near_the_target(bevx):
    """Away from the cycle's end the terminal cost is what keeps the run charge sustaining:
    without its quadratic pull (or with half the fuel value of SOC) the SOC strays twice as far
    on the first 300 s of UDDS at a 10 s horizon."""
    problem = EnergyProblem(bevx, _piece("udds", 0, 300))

    def stray(**params) -> float:
        res = run_strategy(problem, "mpc", {"horizon_s": 10, **params})
        return float(np.max(np.abs(res.soc[:260] - problem.soc_target)))

    near = stray()
    assert near < 0.008
    assert stray(soc_weight=0.0) > 1.5 * near
    assert stray(lambda_scale=0.5) > 1.5 * near


# ---- fallback ----------------------------------------------------------------------------------
def test_failed_plans_fall_back_and_are_counted(highway):
    mpc = EnergyMPC(horizon_s=8)
    calls = {"n": 0}

    def flaky(k, soc, index, cand, ok, dt, demand, terminal):
        calls["n"] += 1
        if k % 3 == 1:
            raise FloatingPointError("solver failed")
        if k % 3 == 2:  # no feasible plan
            return HorizonPlan(np.full(cand.shape, np.inf), -1)
        return mpc.dp.solve(k, soc, index, cand, ok, dt, demand, terminal)

    mpc.solver_hook = flaky
    res = simulate(highway, mpc)
    report = mpc.report()
    assert report["mpc_fallbacks"] == len([k for k in range(highway.n_steps) if k % 3])
    assert np.all(np.isfinite(res.fuel_g)) and np.all(np.isfinite(res.soc))
    assert res.summary["window_violations"] == 0
    # every plan failing: the thermostat drives, still no NaN
    mpc2 = EnergyMPC(horizon_s=8)
    mpc2.solver_hook = lambda *a: HorizonPlan(np.full(a[3].shape, INFEASIBLE_G), 0)
    res2 = simulate(highway, mpc2)
    assert mpc2.report()["mpc_fallbacks"] == highway.n_steps
    rule = run_strategy(highway, "rule")
    np.testing.assert_array_equal(res2.soc, rule.soc)  # the thermostat's run, exactly


def test_fallback_takes_the_shifted_previous_plan(highway):
    mpc = EnergyMPC(horizon_s=10)
    seen = []

    def every_other(k, soc, index, cand, ok, dt, demand, terminal):
        if k % 2:
            seen.append((k, int(mpc.plans[0][1].nodes[1])))
            raise ValueError("failed")
        return mpc.dp.solve(k, soc, index, cand, ok, dt, demand, terminal)

    mpc.solver_hook = every_other
    res = simulate(highway, mpc)
    index = np.rint(res.speed_rpm / 500.0).astype(int)
    followed = [index[k + 1] == node for k, node in seen]
    assert np.mean(followed) > 0.9  # the plan's next node (unless the loop overrode it)


# ---- CLI ---------------------------------------------------------------------------------------
def test_cli_json_keys(capsys, tmp_path):
    c = _piece("udds", 0, 40)
    path = tmp_path / "piece.csv"
    path.write_text(
        "time_s,speed_mps\n"
        + "".join(f"{t:g},{v:.6f}\n" for t, v in zip(c.time_s, c.speed_mps, strict=True))
    )
    argv = ["run", "bevx", str(path), "--strategy", "mpc", "--horizon", "5", "--json"]
    code = cli.main([*argv, "--vs-dp", "--soc-grid", "300"])
    assert code == 0
    s = json.loads(capsys.readouterr().out)
    assert s["vs_dp"]["dp"]["fuel_g"] <= s["fuel_g"] + 1e-9  # the DP at the run's final SOC
    for key in ("fuel_g", "soc_deviation_pct", "engine_starts", "window_violations"):
        assert key in s
    assert s["horizon_s"] == 5 and s["preview"] == "perfect" and s["mpc_fallbacks"] == 0
    assert s["solve_time_ms_max"] >= s["solve_time_ms_median"] > 0
    code = cli.main(["run", "bevx", str(path), "--strategy", "mpc", "--preview", "noisy"])
    assert code == 0 and "noisy preview" in capsys.readouterr().out


def test_cs_procedures_take_the_mpc_and_check_its_settings_first(bevx, capsys):
    code = cli.main(["cs", "bevx", "--strategy", "mpc", "--set", "horizon_s=0"])
    err = capsys.readouterr().err
    assert code == 2 and "'horizon_s' = 0 is outside its domain" in err
    from ems.procedures import charge_sustaining as csp

    piece = _piece("udds", 0, 60)
    out = csp.charge_sustaining_test(bevx, piece, "mpc", params={"horizon_s": 10})
    assert out["strategy"] == "mpc" and out["mpc_solves"] > 0 and out["window_violations"] == 0


# ---- the goals (full cycles) -------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("cycle", ["udds", "hwfet"])
def test_goal_30s_perfect_preview_within_3_percent_of_dp(bevx, cycle):
    problem = EnergyProblem(bevx, cycle)
    s = run_strategy(problem, "mpc", {"horizon_s": 30}).summary
    assert abs(s["soc_deviation_pct"]) <= 0.01
    assert s["mpc_fallbacks"] == 0 and s["window_violations"] == 0
    assert compare_with_dp(problem, s)["fuel_ratio"] <= 1.03


def test_decision_stages_group_the_held_steps():
    dt = np.full(7, 0.5)
    demand = np.array([1.0, 3.0, 5.0, 7.0, 2.0, 4.0, 6.0]) * 1e3
    decide = np.array([1, 0, 1, 0, 1, 0, 1], bool)
    dt_st, dem_st, hold, starts = decision_stages(decide, dt, demand)
    assert starts.tolist() == [0, 2, 4, 6] and dt_st.tolist() == [0.5, 1.0, 1.0, 0.5]
    assert dem_st.tolist() == [1e3, 6e3, 3e3, 6e3]  # stage 0 is step k; then energy means
    assert hold[0].tolist() == [0.5] and hold[1].tolist() == [3e3]
    every = decision_stages(np.ones(7, bool), dt, demand)  # control period = step: no grouping
    assert np.array_equal(every[1], demand) and every[2][0].size == 0


def test_the_plan_decides_where_the_loop_decides(bevx):
    """At 0.5 s steps (1 s control period) the plan's stages are the loop's decisions: one
    solve per decision, the engine held in between, the run charge sustaining."""
    piece = _piece("udds", 0, 120)
    pr = EnergyProblem(bevx, piece.resample(0.5))
    mpc = make_strategy("mpc", {"horizon_s": 20})
    s = simulate(pr, mpc).summary | mpc.report()
    assert s["mpc_solves"] == int(np.sum(pr.options.decisions(pr.dt_s)))
    assert s["mpc_fallbacks"] == 0 and s["window_violations"] == 0
    k0, plan, starts = mpc.plans[0]
    assert starts.tolist() == list(range(0, 2 * starts.size, 2))  # a stage per 1 s decision
    assert plan.nodes.size == starts.size < int(mpc.steps[k0])  # not a stage per 0.5 s step
