"""Anti-jerk MPC (ems.mpc.antijerk, ``ems antijerk``): the goal figures asserted from the actual
runs, zero violations and fallbacks, the twist estimate, the CLI's JSON shape, outputs and its
refusal of a vehicle without a flexible shaft."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drivelines.vehicle.vehicle import get_vehicle
from ems import cli as ems_cli
from ems.mpc.antijerk import AntijerkScenario, run_antijerk, summary
from tests._shared import run_cli

FLEX = "examples/vehicles/spark_ev_flexible.toml"
KINDS = {"open_loop", "rate_limited", "mpc"}


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """One ``ems antijerk`` run (default: rise-time budget) with --json FILE and --plot."""
    d = tmp_path_factory.mktemp("antijerk")
    code = ems_cli.main(
        ["antijerk", FLEX, "--json", str(d / "aj.json"), "--plot", str(d / "aj.png")]
    )
    assert code == 0
    return json.loads((d / "aj.json").read_text()), d / "aj.png"


def test_json_has_the_issue_shape_and_the_run_is_clean(cli_run):
    f, png = cli_run
    for key in ("peak_jerk_mps3", "rise_time_s", "twist_overshoot_pct", "settling_time_s"):
        assert set(f[key]) == KINDS
    for key in ("solve_time_ms_median", "solve_time_ms_max", "constraint_violations", "fallbacks"):
        assert key in f
    assert (f["dt_s"], f["horizon"], f["solver"]) == (0.01, 20, "daqp")
    assert f["constraint_violations"] == 0 and f["fallbacks"] == 0
    assert all(v == 0 for kind in f["violations"].values() for v in kind.values())
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"


def test_rise_time_budget_jerk_goal_is_bounded_by_physics(cli_run):
    """Within +20 % of the open-loop rise time no controller reaches -50 % jerk: a ramp that
    covers 90 % of the step by the budget already needs the bound; the MPC sits between."""
    f, _ = cli_run
    ol, rl, mpc = (f["peak_jerk_mps3"][k] for k in ("open_loop", "rate_limited", "mpc"))
    budget = f["tuning"]["budget_s"]
    assert budget == pytest.approx(1.2 * f["rise_time_s"]["open_loop"])
    assert f["rise_time_s"]["mpc"] <= budget + 1e-12
    assert f["rise_time_s"]["rate_limited"] <= budget + 1e-12
    bound = f["peak_jerk_bound_at_budget_mps3"]
    assert bound > 0.5 * ol  # the -50 % goal is out of reach at this budget (reported MISSED)
    assert not f["goals"]["jerk_reduction_ge_50pct"]
    assert bound * 0.95 < mpc < rl < ol  # the MPC beats the tuned rate limiter
    # the shuffle is gone: overshoot and settling time
    assert f["twist_overshoot_pct"]["open_loop"] > 50.0
    assert f["twist_overshoot_pct"]["mpc"] < 5.0
    assert f["settling_time_s"]["mpc"] < 0.25 * f["settling_time_s"]["open_loop"]
    assert f["twist_estimate_rms_error_rad"] < 0.01 * 200 * 3.87 / 6000


def test_settling_time_budget_meets_the_jerk_goal():
    """With the time to settle within 10 % of the request as the budget (1.2x the open loop's),
    the MPC cuts the peak jerk by more than half, below the rate limiter tuned the same way."""
    sc = AntijerkScenario(rise_metric="settling_time_s", jerk_limits=(0.05, 0.1))
    f = summary(run_antijerk(get_vehicle(FLEX), sc))
    j = f["peak_jerk_mps3"]
    assert f["goals"]["jerk_reduction_ge_50pct"], j
    assert j["mpc"] <= 0.5 * j["open_loop"]
    assert j["mpc"] < j["rate_limited"]
    assert f["settling_time_s"]["mpc"] <= 1.2 * f["settling_time_s"]["open_loop"]
    assert f["constraint_violations"] == 0 and f["fallbacks"] == 0
    assert np.isfinite(f["solve_time_ms_median"])


def test_vehicle_without_a_flexible_shaft_is_one_line_naming_those_with_one(capsys, tmp_path):
    code, out, err = run_cli(capsys, "antijerk", "spark_ev", "--json", str(tmp_path / "x.json"),
                             main=ems_cli.main)  # fmt: skip
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "spark_ev" in lines[0] and "spark_ev_flexible" in lines[0]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--horizon", "0"], "horizon: must be >= 1"),
        (["--horizon", "1000"], "beyond the dense-QP budget"),
        (["--dt", "-0.01"], "dt_s: must be finite and > 0"),
        (["--dt", "0.0105"], "whole multiple"),
        (["--param", "motor_max_torque_nm=150"], "torque_nm: 200 N·m is beyond the motor's"),
        (["--solver", "qpoasis"], "invalid choice"),
        # the control period and the simulation step must resolve the shuffle mode
        (["--param", "k_ds=1e5"], "3.5 samples per period of the shuffle mode at 28.5 Hz"),
        (["--param", "k_ds=1e9"], "effectively rigid"),
        (["--param", "c_ds=1e5"], "no oscillatory (shuffle) mode"),
    ],
)
def test_bad_horizon_or_dt_is_refused_before_any_work(capsys, monkeypatch, argv, match):
    import ems.mpc.antijerk as aj

    monkeypatch.setattr(aj, "run_antijerk", lambda *a, **k: pytest.fail("solved"))
    code, out, err = run_cli(capsys, "antijerk", FLEX, *argv, main=ems_cli.main)
    assert code == 2 and match in err and len(err.strip().splitlines()) == 1
