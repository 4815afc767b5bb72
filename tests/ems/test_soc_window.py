"""The SOC window guarantee (issue 11): no causal run leaves the window, whatever it chooses.

The plant's safety layer (:meth:`drivelines.sim.plant.Plant.settle`, ``loop._override`` and the
compiled loop's copy of it) overrides a choice that would break the window with the nearest
feasible one, derates the vehicle when none is, and the run is infeasible
(:class:`InfeasibleError`, exit 2) when the derate leaves the EPA trace tolerance.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from drivelines.components import battery_step
from drivelines.cycles import Cycle
from drivelines.errors import InfeasibleError
from ems.cli import main
from ems.strategies import EnergyProblem
from ems.strategies.ecms import ECMS
from ems.strategies.loop import simulate
from ems.strategies.recms import RECMS
from ems.strategies.rule_based import Thermostat
from ems.tuning.settings import DEFAULT_BOUNDS
from tests._shared import run_cli

N_SETS = 200


def _random_sets(strategy: str, n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {k: rng.uniform(lo, hi, n) for k, (lo, hi) in DEFAULT_BOUNDS[strategy].items()}


def _random_rules(problem, n: int, seed: int) -> list[Thermostat]:
    rng = np.random.default_rng(seed)
    lo, hi = problem.soc_min, problem.soc_max
    on = rng.uniform(lo, hi, n)
    return [
        Thermostat(soc_on=a, soc_off=rng.uniform(a, hi), soc_boost=rng.uniform(lo, a)) for a in on
    ]


def _grade_cycle(seconds: int = 1200, speed: float = 27.78, grade: float = 0.08) -> Cycle:
    t = np.arange(seconds + 1.0)
    return Cycle("grade", t, np.full(t.size, speed), grade=np.full(t.size, grade))


@pytest.fixture(scope="module")
def plants(bevx):
    return {c: EnergyProblem(bevx, c) for c in ("udds", "us06")}


def _inside(problem, soc) -> bool:
    soc = np.asarray(soc)
    return bool(
        np.all(np.isfinite(soc))
        and soc.min() >= problem.soc_min - 1e-12
        and soc.max() <= problem.soc_ceiling + 1e-12
    )


@pytest.mark.parametrize("cycle", ["udds", "us06"])
@pytest.mark.parametrize("strategy", ["recms", "ecms"])
def test_random_sets_never_leave_the_window(plants, cycle, strategy):
    """200 random R-ECMS / ECMS sets within the tuning bounds, compiled batch loop."""
    pr = plants[cycle]
    maker = RECMS if strategy == "recms" else ECMS
    out = simulate(pr, maker(**_random_sets(strategy, N_SETS, 11)), batch=N_SETS, keep_series=False)
    assert np.all(out.window_violations == 0)
    assert _inside(pr, out.soc_final)
    # the safety layer was needed by some sets (else this would not test it) and reported
    assert out.interventions.sum() > 0
    assert np.all(np.isfinite(out.derated_wh)) and np.all(out.derated_wh >= 0)


@pytest.mark.parametrize("cycle", ["udds", "us06"])
def test_random_rules_never_leave_the_window(plants, cycle):
    pr = plants[cycle]
    for rule in _random_rules(pr, 12, 5):
        res = simulate(pr, rule, check_trace=False)
        assert res.summary["window_violations"] == 0
        assert _inside(pr, res.soc)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_both_loops_keep_the_window_and_agree_on_the_overrides(plants, backend):
    """Sets that need the safety layer: the SOC series stays in the window in both loops, and
    the compiled loop gives the reference loop's overrides and derate."""
    pytest.importorskip("numba")
    pr = plants["us06"]
    params = _random_sets("recms", 6, 3)
    ref = simulate(pr, RECMS(**params), batch=6, keep_series=False, backend="numpy")
    out = simulate(pr, RECMS(**params), batch=6, keep_series=False, backend=backend)
    np.testing.assert_array_equal(out.overrides, ref.overrides)
    np.testing.assert_array_equal(out.derated_steps, ref.derated_steps)
    np.testing.assert_allclose(out.derated_wh, ref.derated_wh, rtol=1e-9, atol=1e-12)
    assert ref.interventions.sum() > 0
    for i in range(6):
        one = {k: v[i] for k, v in params.items()}
        res = simulate(pr, RECMS(**one), backend=backend, check_trace=False)
        assert res.summary["window_violations"] == 0 and _inside(pr, res.soc)


def test_a_tiny_battery_stays_in_the_window(bevx):
    """0.01 Ah: the engine's smallest output overcharges it in one step (the APU curtailed)."""
    pr = EnergyProblem(bevx.with_params(battery_capacity_ah=0.01), "udds")
    res = simulate(pr, Thermostat(), check_trace=False)
    s = res.summary
    assert s["window_violations"] == 0 and _inside(pr, res.soc)
    assert s["overrides"] > 0


def test_the_clipped_step_is_always_feasible(bevx):
    """battery_step.settle over random SOCs, APU outputs and demands: feasible, in the window,
    and the battery never delivers more than the demand."""
    pr = EnergyProblem(bevx, "udds")
    bat = bevx.battery
    rng = np.random.default_rng(0)
    soc = rng.uniform(pr.soc_min, pr.soc_ceiling, 4000)
    p_apu = rng.choice(np.append(pr.apu.power_w, [-822.0, 0.0]), soc.size)
    demand = rng.uniform(-150e3, 200e3, soc.size)
    dt = rng.choice([0.1, 1.0, 10.0, 3600.0], soc.size)
    out = battery_step.settle(
        soc,
        bat.ocv(soc),
        bat.r_discharge(soc),
        bat.r_charge(soc),
        p_apu,
        demand,
        dt,
        bat.kernel_limits(),
        bat.coulombic_efficiency,
        bat.capacity_ah,
        pr.soc_min,
        pr.soc_max,
        pr.soc_ceiling,
    )
    soc_next, p_batt, p_out, short, curtail, feasible, _ = out
    assert feasible.all()
    assert soc_next.min() >= pr.soc_min - 1e-12 and soc_next.max() <= pr.soc_ceiling
    assert np.all(short >= 0) and np.all(curtail >= 0) and np.all(p_out <= p_apu + 1e-9)
    drawn = demand - p_out  # the battery delivers at most that, and charges at most that
    assert np.all(np.where(drawn > 0, p_batt <= drawn + 1e-6, p_batt >= drawn - 1e-6))


def test_the_grade_is_infeasible_with_where_and_how_much(bevx):
    pr = EnergyProblem(bevx, _grade_cycle())
    with pytest.raises(
        InfeasibleError,
        match=r"'bevx' cannot follow 'grade' within the EPA trace tolerance .* at t = \d+ s the "
        r"vehicle derated is estimated at [\d.]+ mph, [\d.]+ mph below the band",
    ):
        simulate(pr, RECMS())


def test_an_auxiliary_load_beyond_the_apu_is_infeasible(bevx):
    pr = EnergyProblem(bevx, "udds", aux_w=60000.0)
    with pytest.raises(
        InfeasibleError,
        match=r"at t = 1 s the powertrain cannot supply the auxiliary load of 60.0 kW",
    ):
        simulate(pr, RECMS())


def test_us06_recms_is_a_reported_derate(plants):
    """US06 R-ECMS used to take the battery below its floor (10 violations): now a derate
    within the trace tolerance, reported with where and how much."""
    s = simulate(plants["us06"], RECMS()).summary
    assert s["window_violations"] == 0
    assert s["derated_wh"] > plants["us06"].derated_wh  # the static derate plus its own
    assert s["derate_first_s"] == pytest.approx(91.0) and s["derate_max_kw"] > 0


def test_cli_grade_case_is_one_line_and_exit_2(tmp_path, capsys):
    path = tmp_path / "grade.csv"
    t = np.arange(1201.0)
    rows = "\n".join(f"{x:g},27.78,0.08" for x in t)
    path.write_text("time_s,speed_mps,grade\n" + rows + "\n")
    csv = tmp_path / "out.csv"
    code, out, err = run_cli(
        capsys,
        "run",
        "bevx",
        str(path),
        "--strategy",
        "recms",
        "--json",
        "--csv",
        str(csv),
        main=main,
    )
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "cannot follow 'grade' within the EPA trace tolerance" in err
    assert not csv.exists()
    # --allow-infeasible reports the derated run instead: SOC inside its window
    code, out, err = run_cli(
        capsys,
        "run",
        "bevx",
        str(path),
        "--strategy",
        "recms",
        "--json",
        "--allow-infeasible",
        main=main,
    )
    assert code == 0, err
    s = json.loads(out)
    assert s["derated_wh"] > 1000 and s["window_violations"] == 0
    assert 0.05 - 1e-12 <= s["soc_min_reached"] and s["soc_final"] >= 0.05 - 1e-12


def test_a_run_without_fuel_explains_its_null_mpg(bevx):
    """Downhill: no fuel burnt; the JSON's null mpg comes with a note (fuzz finding F3)."""
    t = np.arange(37.0)
    v = np.minimum(t, 15.0) * np.where(t < 30, 1.0, (36 - t) / 6)
    pr = EnergyProblem(bevx, Cycle("down", t, v, grade=np.full(t.size, -0.3)))
    s = simulate(pr, RECMS()).summary()
    assert s["fuel_g"] == 0 and s["mpg"] is None
    assert s["fuel_note"] == "no fuel burnt: mpg and nec_fraction_of_fuel_energy do not apply"
