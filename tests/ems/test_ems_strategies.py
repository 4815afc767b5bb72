"""The energy-management strategies on real cycles: SOC window, optimality against DP, DP grid
convergence, infeasible problems, R-ECMS modes of operation (thesis §5.5.5) and the dwell rule.

DP runs use 800 SOC points (the thesis' 2600 only in the slow tests): 600 points do not solve
HWFET because of the level-set defect described in ``test_dp_level_set_keeps_interior_...``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from _shared import SHARED_CYCLES
from drivelines.cycles.cycles import Cycle, load_cycle, repeat
from drivelines.errors import InfeasibleError, ParameterError
from drivelines.vehicle.vehicle import get_vehicle
from ems.procedures.charge_sustaining import (
    CYCLE_AUX_W,
    apu_best_efficiency,
    corrected_fuel_g,
    dwell_episodes,
    short_dwells,
)
from ems.strategies.loop import candidate_shifts
from ems.strategies.problem import EnergyProblem
from ems.strategies.registry import THESIS_PARAMETERS, make_strategy, run_strategy

SHARED = SHARED_CYCLES
CAUSAL = ("ecms", "recms", "rule")
DP_POINTS = 800
CS_TOL_PCT = 0.01  # |final SOC deviation| of a charge-sustaining run, SOC points


_problems: dict = {}


def problem_for(vehicle, name: str) -> EnergyProblem:
    """Cached CS problem of a standard cycle with its Table 5.18 auxiliary load."""
    if name not in _problems:
        if name == "sc03":
            if not (SHARED / "sc03.csv").is_file():
                pytest.skip(
                    f"SC03 is not in the shared cycle folder {SHARED} (it is not "
                    "bundled; set DRIVELINES_SHARED_CYCLES)"
                )
            cycle = load_cycle("sc03", SHARED)
        else:
            cycle = load_cycle(name)
        _problems[name] = EnergyProblem(vehicle, cycle, aux_w=CYCLE_AUX_W[name])
    return _problems[name]


_runs: dict = {}


def run_cached(vehicle, cycle: str, strategy: str, **kw):
    key = (cycle, strategy, tuple(sorted(kw.items())))
    if key not in _runs:
        _runs[key] = run_strategy(problem_for(vehicle, cycle), strategy, **kw)
    return _runs[key]


# ---- SOC window, finite results -------------------------------------------------------------
@pytest.mark.parametrize("strategy", CAUSAL)
@pytest.mark.parametrize("cycle", ["udds", "hwfet", "us06", "sc03"])
def test_causal_strategies_keep_the_soc_window(bevx, cycle, strategy):
    problem = problem_for(bevx, cycle)
    res = run_cached(bevx, cycle, strategy)
    s = res.summary
    for name in (
        "time_s",
        "soc",
        "speed_rpm",
        "fuel_g",
        "apu_power_w",
        "battery_power_w",
        "engine_torque_nm",
    ):
        arr = np.asarray(getattr(res, name), float)
        assert np.all(np.isfinite(arr)), f"{name} has NaN/inf"
    assert res.soc.size == problem.n_steps + 1 and res.fuel_g.size == problem.n_steps
    for key in (
        "fuel_g",
        "soc_final",
        "soc_deviation_pct",
        "net_energy_change_wh",
        "distance_mi",
        "engine_on_s",
    ):
        assert math.isfinite(s[key]), key
    assert np.all(res.fuel_g >= 0) and s["fuel_g"] > 0
    assert np.all(res.soc >= problem.soc_min - 1e-12), res.soc.min()
    assert np.all(res.soc <= problem.soc_ceiling + 1e-12), res.soc.max()
    # above the CS level only by braking: no step with the engine charging ends above it
    engine_charges = (res.apu_power_w > 0) & (res.battery_power_w < 0)
    assert not np.any(engine_charges & (res.soc[1:] > problem.soc_max + 1e-12))
    if cycle in ("udds", "hwfet") and strategy != "rule":
        assert s["window_violations"] == 0
    else:
        # at the documented 3.0 V cell floor the pack cannot always add its share at US06 and
        # SC03 peaks (and a thermostat that is off at a UDDS peak): the steps are counted, not
        # hidden (docs/validation.md, "Calibrations and limits"); issue 11 makes them an error
        assert s["window_violations"] <= 25


# ---- DP is the optimum ----------------------------------------------------------------------
def test_dp_at_equal_final_soc_uses_least_fuel(bevx):
    """The shipped R-ECMS against the DP solved to its own final SOC (no SOC correction); the
    DP itself is charge sustaining and its replay costs what the DP computed. Random parameter
    sets on every cycle: tests/ems/test_dp_lower_bound.py."""
    from ems.dp.reference import compare_with_dp

    problem = problem_for(bevx, "udds")
    dp = run_cached(bevx, "udds", "dp", soc_points=DP_POINTS)
    assert dp.summary["window_violations"] == 0
    assert abs(dp.summary["soc_deviation_pct"]) <= CS_TOL_PCT
    assert dp.summary["fuel_g"] == pytest.approx(dp.summary["dp_cost_g"], rel=1e-6)
    s = run_cached(bevx, "udds", "recms").summary
    cmp = compare_with_dp(problem, s)
    lo, hi = cmp["dp"]["final_soc_window"]
    assert lo == pytest.approx(s["soc_final"] - cmp["dp"]["relaxed_by"]) and hi > lo
    assert cmp["dp"]["soc_final"] >= lo - 1e-9
    assert cmp["fuel_ratio"] >= 1.0 and cmp["fuel_ratio"] == s["fuel_g"] / cmp["dp"]["fuel_g"]


def test_soc_correction_sign_and_size(bevx):
    problem = problem_for(bevx, "udds")
    s = {"fuel_g": 100.0, "soc_final": 0.064}
    up = corrected_fuel_g(problem, s, 0.065)  # ended 0.1 points low: pay for it
    down = corrected_fuel_g(problem, s, 0.063)  # ended 0.1 points high: credited
    grams = (
        0.001
        * problem.battery_energy_per_soc_j
        / (apu_best_efficiency(problem) * problem.q_lhv_j_per_g)
    )
    assert up == pytest.approx(100.0 + grams) and down == pytest.approx(100.0 - grams)
    assert 5.0 < grams < 8.0  # 0.1 % of a 66 Ah pack at ~31 % APU efficiency


@pytest.mark.slow
@pytest.mark.parametrize("cycle", ["udds", "hwfet"])
def test_dp_grid_refinement_converges(bevx, cycle):
    problem = problem_for(bevx, cycle)
    coarse = run_strategy(problem, "dp", soc_points=1300).summary["fuel_g"]
    fine = run_strategy(problem, "dp", soc_points=2600).summary["fuel_g"]
    assert abs(coarse - fine) / fine < 0.01, (coarse, fine)


def test_dp_level_set_keeps_interior_with_a_degenerate_final_bound():
    """A DP with a feasible final window must solve it whatever the other state's bound.

    Regression test of a fixed bug (ems/dp/grid.py, ``solve``): the final level set was ``max`` over
    the axes of the distance outside each bound, starting from -1. A degenerate bound
    (``lo == hi``, here the engine speed ``[0, 0]`` of the BEVx DP) gives distance 0 on its
    node, so ``L_N = 0`` everywhere in the feasible set instead of negative inside it.
    Interpolating ``L`` between a feasible node (0) and an infeasible one (> 0) then gives a
    positive value for next states that are truly inside the window, and the feasible set erodes
    by up to one SOC cell per step. On the BEVx this makes
    ``run_strategy(EnergyProblem(bevx, "hwfet"), "dp", soc_points=600)`` (and 500, 700; UDDS at
    300-400) raise "final-state constraint ... is unreachable" although 800 points and every
    causal strategy reach it.
    """
    from ems.dp.grid import DPProblem, solve

    grid = np.linspace(0.0, 1.0, 11)

    def model(x, u, k):
        s, e = x
        shape = np.broadcast_shapes(np.shape(s), np.shape(e), np.shape(u[0]))
        return (s - 0.03 + 0 * u[0], e + 0 * u[0]), np.ones(shape), np.zeros(shape, bool)

    problem = DPProblem(
        [grid, np.array([0.0, 1.0])],
        [np.array([0.0])],
        2,
        model,
        [(0.85, 1.0), (0.0, 0.0)],
        discrete=[False, True],
    )
    sol = solve(problem, [0.95, 0.0])  # 0.95 -> 0.92 -> 0.89, inside [0.85, 1]
    assert sol.states[-1][0] == pytest.approx(0.89)


def test_dp_solves_the_same_problem_with_a_finer_grid(bevx):
    """The defect above is a grid artefact: HWFET at 800 points is solved and sustains."""
    s = run_cached(bevx, "hwfet", "dp", soc_points=DP_POINTS).summary
    assert abs(s["soc_deviation_pct"]) <= CS_TOL_PCT and s["engine_starts"] >= 1


def test_dp_stage_model_compiled_and_numpy_agree(bevx):
    """The BEVx DP stage model: the compiled battery pass (grid and forward pass, infeasible
    steps as NaN next states) and the numpy energy model give the same DP solution."""
    pytest.importorskip("numba")
    from ems.dp.grid import solve
    from ems.dp.strategy import build_dp

    problem = problem_for(bevx, "hwfet")
    sols = {
        b: solve(build_dp(problem, DP_POINTS, backend=b), [problem.soc_initial, 0.0], backend=b)
        for b in ("numpy", "auto")
    }
    assert sols["auto"].total_cost == pytest.approx(sols["numpy"].total_cost, rel=1e-12)
    np.testing.assert_array_equal(sols["auto"].controls, sols["numpy"].controls)
    np.testing.assert_allclose(sols["auto"].states, sols["numpy"].states, rtol=0, atol=1e-12)
    # the grid stage of the compiled model marks infeasible steps (here: charging at the
    # ceiling) as NaN, and only those
    dp = build_dp(problem, DP_POINTS)
    mesh = (dp.state_grids[0].reshape(1, -1, 1), dp.state_grids[1].reshape(1, 1, -1))
    controls = dp.control_grids[0].reshape(-1, 1, 1)
    (soc_next, _), _, bad = dp.model(mesh, (controls,), 0)
    assert not bad.any() and np.isnan(soc_next).any() and np.isfinite(soc_next).any()


# ---- infeasible problems --------------------------------------------------------------------
def _short_udds(seconds: int = 60) -> Cycle:
    c = load_cycle("udds")
    n = seconds + 1
    return Cycle("udds_60s", c.time_s[:n], c.speed_mps[:n], c.grade[:n])


def test_dp_unreachable_final_soc_says_where_and_why(bevx):
    # beyond what the plant can reach: said before solving, with the bound
    problem = EnergyProblem(bevx, _short_udds(), soc_initial=0.065, soc_target=0.5)
    with pytest.raises(
        InfeasibleError,
        match=r"DP: the final SOC window \[0\.4998\d*, 0\.5\d*\] lies above 0\.0\d+, the "
        r"highest SOC the plant can reach on cycle 'udds_60s'",
    ):
        run_strategy(problem, "dp", soc_points=300)
    # the bound is tight: a target just below it is reached (the APU at full power)
    reach = EnergyProblem(bevx, _short_udds(), soc_initial=0.065, soc_target=0.07).soc_reach_max
    problem = EnergyProblem(bevx, _short_udds(), soc_initial=0.065, soc_target=reach - 1e-4)
    s = run_strategy(problem, "dp", soc_points=300).summary
    assert s["soc_final"] >= s["dp_final_soc_window"][0] - 1e-9
    assert s["dp_final_engine"].startswith("free")  # the 60-s trace ends moving


def test_cycle_beyond_the_powertrain_csv(bevx, tmp_path):
    path = tmp_path / "launch.csv"
    rows = ["time_s,speed_mph"] + [
        f"{t},{v}" for t, v in [(0, 0), (1, 0), (3, 100), (4, 100), (6, 0), (7, 0)]
    ]
    path.write_text("\n".join(rows) + "\n")
    with pytest.raises(
        InfeasibleError,
        match=r"cycle 'launch' is beyond the powertrain: .*"
        r"short by .* at t=\d.*EPA tolerance",
    ):
        EnergyProblem(bevx, load_cycle(path))


def test_cycle_beyond_the_powertrain_scaled_us06(bevx):
    c = load_cycle("us06")
    fast = Cycle("us06x1.5", c.time_s, 1.5 * c.speed_mps, c.grade)
    with pytest.raises(
        InfeasibleError,
        match=r"'us06x1\.5' is beyond the powertrain: .*"
        r"motor torque short by up to [\d.]+ N·m at t=\d+ s"
        r".*leaves the EPA tolerance",
    ):
        EnergyProblem(bevx, fast)


def test_bev_problem_has_nothing_to_decide():
    """A BEV is a plant (battery-only steps); a strategy that needs an engine says so."""
    problem = EnergyProblem(get_vehicle("spark_ev"), "udds")
    assert not problem.has_apu and problem.n_steps == 1369
    with pytest.raises(
        ParameterError,
        match="vehicle 'spark_ev' has no APU; energy management "
        "needs a range extender such as 'bevx'",
    ):
        _ = problem.apu
    with pytest.raises(
        ParameterError,
        match="vehicle 'spark_ev' has no APU; strategy 'recms' needs a range extender",
    ):
        run_strategy(problem, "recms")
    with pytest.raises(ParameterError, match="vehicle 'spark_ev' has no APU; the DP needs"):
        run_strategy(problem, "dp", soc_points=50)


# ---- R-ECMS modes of operation without extra rules (thesis §5.5.5) -------------------------
RECMS = THESIS_PARAMETERS["recms"]


def test_recms_cd_to_cs_transition(bevx):
    """From 10 % on two UDDS: electric only down to the CS level, then charge sustaining."""
    problem = EnergyProblem(bevx, repeat(load_cycle("udds"), 2), soc_initial=0.10)
    assert problem.soc_target == 0.065
    res = run_strategy(problem, "recms", RECMS)
    first = int(np.flatnonzero(res.fuel_g > 0)[0])
    reached = int(np.flatnonzero(res.soc <= problem.soc_target)[0])
    assert res.fuel_g[:first].sum() == 0 and first >= reached - 1
    assert res.soc[first] <= problem.soc_target + 5e-4  # engine on only at ~6.5 %
    assert np.all(res.speed_rpm[:reached] == 0)  # requirement #02
    after = res.soc[first:]
    assert after.min() >= problem.soc_min and after.max() <= problem.soc_target + 0.002
    assert abs(res.summary["soc_final"] - problem.soc_target) <= 5e-4
    assert res.summary["window_violations"] == 0
    assert res.summary["fuel_g"] > 200  # it did sustain, with fuel


def test_recms_hold_mode(bevx):
    problem = EnergyProblem(bevx, "udds", soc_initial=0.2, soc_target=0.2)
    res = run_strategy(problem, "recms", RECMS)
    s = res.summary
    # held within 0.05 % (the parameters are tuned at 6.5 %, not 20 %; final braking lifts it)
    assert abs(s["soc_final"] - 0.2) * 100 <= 0.05
    assert res.soc.min() >= 0.2 - 0.01 and res.soc.max() <= 0.2 + problem.largest_regen_soc
    assert s["fuel_g"] > 0 and s["window_violations"] == 0


def test_recms_charge_mode(bevx):
    """From 6.5 % towards 25 % on HWFET (twice: two HWFETs at full APU power end near 28 %):
    the SOC rises to the target and, once there, stays within 1 % of it."""
    problem = EnergyProblem(
        bevx, repeat(load_cycle("hwfet"), 2), soc_initial=0.065, soc_target=0.25
    )
    res = run_strategy(problem, "recms", RECMS)
    reached = np.flatnonzero(res.soc >= 0.25 * 0.99)
    assert reached.size, res.soc.max()
    after = res.soc[reached[0] :]
    assert after.min() >= 0.25 * 0.99 and after.max() <= 0.25 + problem.largest_regen_soc
    assert abs(res.summary["soc_final"] - 0.25) <= 0.25 * 0.01  # the last braking lifts it
    assert res.summary["window_violations"] == 0


# ---- mean dwell time -------------------------------------------------------------------------
def _is_safety_release(problem, res, episode) -> bool:
    """At the step that ends a short episode, keeping the engine state was infeasible."""
    k = int(np.searchsorted(res.time_s, episode["start_s"] + episode["duration_s"]))
    index = int(np.rint(res.speed_rpm[k] / np.min(np.diff(problem.speed_grid_rpm))))
    soc = res.soc[k]
    if episode["state"] == "off":  # started early: staying off breaks the window
        return not bool(problem.step(k, np.array([soc]), np.array([0]), np.array([0])).feasible[0])
    shifts = candidate_shifts(problem, 1000.0, 500.0)
    cand = problem.apu.command_candidates(np.array([[index]]), shifts[None, :])[0]
    running = cand[cand > 0]
    nxt = problem.apu.follow(np.full(running.size, index), running)
    out = problem.step(k, np.full(running.size, soc), np.full(running.size, index), nxt)
    return not bool(out.feasible.any())  # stopped early: no running speed was allowed


@pytest.mark.parametrize("cycle, most", [("udds", 3), ("hwfet", 0)])
def test_mdt_engine_states_last_at_least_the_dwell_time(bevx, cycle, most):
    problem = problem_for(bevx, cycle)
    free = run_cached(bevx, cycle, "recms")
    res = run_cached(bevx, cycle, "recms", mdt_s=10.0)
    episodes = dwell_episodes(res)
    short = [e for e in episodes if e["complete"] and e["duration_s"] < 10.0]
    assert len(short) == short_dwells(res, 10.0) <= most
    assert all(_is_safety_release(problem, res, e) for e in short), short
    # without the rule the engine does switch within 10 s, and the rule reduces the starts
    assert short_dwells(free, 10.0) > 5
    # the plant's start cost already calms the free run (issue 10); the rule still cuts starts
    assert res.summary["engine_starts"] < free.summary["engine_starts"]
    assert res.summary["window_violations"] == 0
    assert abs(res.summary["soc_deviation_pct"]) <= CS_TOL_PCT


@pytest.mark.parametrize("ceiling", ["battery", "cs_level"])
def test_summary_counts_spilled_regeneration_and_cranking(bevx, ceiling):
    """``spilled_regen_wh`` equals the step model's spill summed along the run: none with the
    battery's own ceiling (regeneration charges above the CS level), some when the ceiling is
    put at the CS level (the old clamp); ``cranking_energy_wh`` and ``start_fuel_g`` are one
    crank and one start's fuel per start."""
    if ceiling == "battery":
        problem = problem_for(bevx, "udds")
        res = run_cached(bevx, "udds", "recms")
    else:
        problem = EnergyProblem(bevx, "udds", soc_ceiling=0.065)
        res = run_strategy(problem, "recms")
    step = float(np.min(np.diff(problem.speed_grid_rpm)))
    idx = np.rint(res.speed_rpm / step).astype(np.intp)
    spilled = sum(
        float(
            np.ravel(
                problem.step(
                    k, np.array([res.soc[k]]), idx[k : k + 1], idx[k + 1 : k + 2]
                ).spilled_j
            )[0]
        )
        for k in range(problem.n_steps)
    )
    s = res.summary
    assert (spilled > 0) is (ceiling == "cs_level")
    assert s["spilled_regen_wh"] == pytest.approx(spilled / 3600.0, rel=1e-9, abs=1e-12)
    assert s["cranking_energy_wh"] == pytest.approx(
        s["engine_starts"] * problem.apu.crank_energy_j / 3600.0, rel=1e-9
    )
    assert s["start_fuel_g"] == pytest.approx(s["engine_starts"] * problem.apu.start_fuel_g)


def test_dp_on_a_too_coarse_soc_grid_says_to_refine_it(bevx):
    with pytest.raises(InfeasibleError, match=r"10 SOC points the grid step.*finer SOC grid"):
        run_strategy(problem_for(bevx, "hwfet"), "dp", soc_points=10)


# ---- settings and results ----------------------------------------------------------------------
def test_settings_own_defaults_domain_and_help():
    from ems.strategies.ecms import ECMS
    from ems.strategies.recms import RECMS
    from ems.strategies.settings import SETTINGS, ECMSSettings, RECMSSettings, settings_help

    assert RECMS().r_dis[0] == RECMSSettings().r_dis == THESIS_PARAMETERS["recms"]["r_dis"]
    assert ECMS().s_chg[0] == ECMSSettings().s_chg == THESIS_PARAMETERS["ecms"]["s_chg"]
    assert set(SETTINGS) == {"dp", "ecms", "recms", "rule", "mpc"}
    text = settings_help()
    assert "r_chg=1.5577 in [0, 100]: regen-equivalence factor" in text
    assert "soc_on=auto in [0, 1]" in text and "dp: none" in text
    s = RECMSSettings.from_overrides({"r_dis": "6"}, base={"r_chg": 2.0})
    assert (s.r_chg, s.r_dis, s.d_ex) == (2.0, 6.0, 0.4118)
    with pytest.raises(
        ParameterError,
        match=r"strategy 'recms': parameter 'd_ex' = 11 is "
        r"outside its domain \[0, 10\]",
    ):
        RECMSSettings.from_overrides({"d_ex": 11})
    with pytest.raises(ParameterError, match=r"strategy 'rule': parameter 'soc_on' = inf"):
        SETTINGS["rule"].from_overrides({"soc_on": "inf"})
    with pytest.raises(
        ParameterError,
        match=r"strategy 'ecms': unknown parameter 'start' "
        r"\(did you mean 'start_penalty_g'",
    ):
        SETTINGS["ecms"].from_overrides({"start": 1})
    with pytest.raises(ParameterError, match="dp is not a causal strategy"):
        make_strategy("dp")


def test_results_follow_the_result_protocol(bevx, tmp_path):
    import json

    from drivelines.results import Result
    from ems.strategies.loop import simulate

    problem = EnergyProblem(bevx, "udds")
    res = run_strategy(problem, "rule")
    assert isinstance(res, Result)
    summary = res.summary()
    assert summary["fuel_g"] == res.summary["fuel_g"]  # still a dict as well
    json.dumps(summary)
    data = json.loads(res.to_json(tmp_path / "run.json").read_text())
    assert data["summary"]["engine_starts"] == res.summary["engine_starts"]
    assert len(data["series"]["soc"]) == problem.n_steps + 1
    batch = simulate(problem, make_strategy("recms", {}), batch=1, keep_series=False)
    assert isinstance(batch, Result)
    assert batch.summary()["fuel_g"] == [float(batch.fuel_g[0])]
    assert json.loads(batch.to_json(tmp_path / "b.json").read_text())["batch"] == 1
