"""Size limits: every user-sized request is estimated and refused beyond the budget
(drivelines.budget, DRIVELINES_MAX_MIB / DRIVELINES_MAX_SECONDS) before it allocates."""

from __future__ import annotations

import math

import pytest

from drivelines.budget import (
    Budget,
    BudgetError,
    Estimate,
    check,
    format_bytes,
    format_seconds,
    run_estimate,
    tune_estimate,
)
from drivelines.cli import main as drivelines_main
from drivelines.errors import ParameterError
from ems.cli import main as ems_main
from ems.dp.grid import estimate_solve
from tests._shared import run_cli


def _one_line_exit_2(code, out, err, *needles):
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "Traceback" not in err
    for needle in needles:
        assert needle in err, err


def test_budget_from_env_defaults_overrides_and_no_limit():
    assert Budget.from_env({}) == Budget(4096 * 2**20, 3600.0)
    b = Budget.from_env({"DRIVELINES_MAX_MIB": "100", "DRIVELINES_MAX_SECONDS": "5"})
    assert (b.max_bytes, b.max_seconds) == (100 * 2**20, 5.0)
    off = Budget.from_env({"DRIVELINES_MAX_MIB": "0", "DRIVELINES_MAX_SECONDS": "inf"})
    assert math.isinf(off.max_bytes) and math.isinf(off.max_seconds)


@pytest.mark.parametrize("value", ["-1", "nan", "lots"])
def test_budget_from_env_refuses_a_bad_value(value):
    with pytest.raises(ParameterError, match=r"DRIVELINES_MAX_MIB=.*must be a number >= 0"):
        Budget.from_env({"DRIVELINES_MAX_MIB": value})


def test_check_names_the_estimate_the_limit_and_the_way_out():
    big = Estimate("forward run of 1e+11 steps", 2.0**45, 10.0, "a larger --dt")
    with pytest.raises(
        BudgetError,
        match=r"needs about 32 TiB and 10 s, over the budget of "
        r"4 GiB of memory \(DRIVELINES_MAX_MIB\); use a larger --dt",
    ):
        check(big, Budget())
    assert check(big, Budget(math.inf, math.inf)) is big
    slow = Estimate("tuning", 1e6, 1e9)
    with pytest.raises(BudgetError, match=r"31.7 years.* of run time \(DRIVELINES_MAX_SECONDS\)"):
        check(slow, Budget())


def test_formats():
    assert format_bytes(745 * 2**30) == "745 GiB"
    assert format_bytes(4.3e9) == "4 GiB" and format_bytes(2.5 * 2**20) == "2.5 MiB"
    assert format_bytes(1536) == "1.5 KiB" and format_bytes(12) == "12 B"
    assert format_seconds(90) == "1.5 min" and format_seconds(3 * 86400) == "3 days"


def test_estimates_grow_with_the_request():
    small, large = run_estimate("forward", 1e4, "x"), run_estimate("forward", 1e8, "x")
    assert large.bytes - 60e6 == pytest.approx(1e4 * (small.bytes - 60e6))
    assert large.seconds == pytest.approx(1e4 * small.seconds)
    assert tune_estimate(400, 15, [1369]).seconds > 3.9 * tune_estimate(100, 15, [1369]).seconds
    # the DP: all tables in memory below the table budget, segmented (twice the work) above
    fits = estimate_solve((2978, 10), 6, 1369)
    segmented = estimate_solve((11912, 10), 6, 1369)
    assert 4.5e8 < fits.bytes < 5.5e8 and segmented.seconds > 7.9 * fits.seconds


@pytest.mark.parametrize(
    "argv, needles",
    [
        (("perf", "spark_ev", "--duration", "1e9"), ("1e+11 steps", "TiB", "--duration")),
        (("perf", "spark_ev", "--dt", "1e-7"), ("1.2e+09 steps", "GiB", "--dt")),
    ],
)
def test_perf_beyond_the_budget_is_refused_before_allocating(capsys, argv, needles):
    _one_line_exit_2(*run_cli(capsys, *argv, main=drivelines_main), "DRIVELINES_MAX_MIB", *needles)


def test_dp_grid_beyond_the_budget_is_refused_before_the_grid_exists(capsys):
    res = run_cli(
        capsys, "run", "bevx", "udds", "--strategy", "dp", "--soc-grid", "100000000", main=ems_main
    )
    _one_line_exit_2(*res, "DP of 1369 steps on a 100000000 x 10 grid", "--soc-grid", "TiB")


def test_tune_beyond_the_time_budget_is_refused(capsys):
    res = run_cli(capsys, "tune", "bevx", "--pop", "100000", "--gens", "1000", main=ems_main)
    _one_line_exit_2(*res, "population of 100000 over 1000 generations", "--pop", "days")


def test_a_long_cycle_is_refused_by_a_small_budget(capsys, monkeypatch):
    # the same check as a huge cycle file, at the size of the UDDS: a 50 MiB budget
    monkeypatch.setenv("DRIVELINES_MAX_MIB", "50")
    for argv in (("run", "spark_ev", "udds"), ("run", "bevx", "udds", "--strategy", "rule")):
        res = run_cli(capsys, *argv, main=ems_main)
        _one_line_exit_2(*res, "cycle 'udds' (1369 steps)", "over the budget of 50 MiB")


def test_a_tiny_forward_step_in_ems_run_is_refused(capsys):
    res = run_cli(capsys, "run", "spark_ev", "udds", "--dt", "1e-6", main=ems_main)
    _one_line_exit_2(*res, "forward run of 1.37e+09 steps of 1e-06 s over cycle 'udds'")


def test_a_bad_budget_variable_is_one_line(capsys, monkeypatch):
    monkeypatch.setenv("DRIVELINES_MAX_SECONDS", "-3")
    res = run_cli(capsys, "perf", "spark_ev", main=drivelines_main)
    _one_line_exit_2(*res, "DRIVELINES_MAX_SECONDS='-3': must be a number >= 0")


def test_a_fine_dp_grid_over_the_time_budget_is_refused(capsys, monkeypatch):
    # 11912 x 10 nodes on the UDDS: segmented tables, about 39 s estimated
    monkeypatch.setenv("DRIVELINES_MAX_SECONDS", "10")
    res = run_cli(
        capsys, "run", "bevx", "udds", "--strategy", "dp", "--soc-grid", "10400", main=ems_main
    )
    _one_line_exit_2(*res, "DP of 1369 steps on a 10400 x 10 grid", "10 s of run time")


def test_every_dp_caller_is_checked_ems_cs(capsys):
    res = run_cli(
        capsys, "cs", "bevx", "--strategy", "dp", "--soc-grid", "100000000", main=ems_main
    )
    _one_line_exit_2(*res, "x 10 grid with 6 controls", "TiB")


def test_the_python_api_is_checked_too(spark):
    from drivelines.sim import performance

    with pytest.raises(BudgetError, match=r"forward run of 1e\+11 steps of 0.01 s"):
        performance(spark, duration_s=1e9)
