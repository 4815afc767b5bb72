"""Charge-sustaining procedures (ems.procedures.charge_sustaining) and the ``ems cs`` command."""

from __future__ import annotations

import functools
import json
import math
import re
from itertools import pairwise

import numpy as np
import pytest

from _shared import SHARED_CYCLES, loopback_dask_client, run_cli
from drivelines.cycles import load_cycle
from drivelines.errors import InputFileError, ParameterError
from drivelines.units import LITRES_PER_GALLON
from drivelines.vehicle import get_vehicle
from ems import cli
from ems.procedures import charge_sustaining as csp
from ems.procedures.bev import ADJUSTMENT_FACTOR

SHARED = SHARED_CYCLES

pytestmark = pytest.mark.skipif(
    not (SHARED / "sc03.csv").is_file(),
    reason=f"SC03 (not bundled) is not in {SHARED}; the 5-cycle and CS procedures need it",
)


@pytest.fixture(scope="module")
def five(bevx):
    return csp.five_cycle(bevx, "recms", SHARED, dp_reference=False, keep_results=True)


# ---- the stitched 5-cycle problem ------------------------------------------------------------
def test_five_cycle_problem_follows_table_5_18(bevx):
    problem, segments = csp.five_cycle_problem(bevx, SHARED)
    assert [s["cycle"] for s in segments] == ["udds", "hwfet", "us06", "sc03", "udds"]
    assert [s["aux_w"] for s in segments] == [300.0, 300.0, 300.0, 1500.0, 300.0]
    # contiguous, covering every step, each segment as long as its cycle
    assert segments[0]["first_step"] == 0 and segments[-1]["end_step"] == problem.n_steps
    for a, b in pairwise(segments):
        assert a["end_step"] == b["first_step"]
    for s in segments:
        cyc = load_cycle(s["cycle"], SHARED)
        assert s["end_step"] - s["first_step"] == cyc.time_s.size - 1
        assert np.all(problem.aux_w[s["first_step"] : s["end_step"]] == s["aux_w"])
    assert problem.soc_initial == problem.soc_target == 0.065


def test_five_cycle_segments_add_up_to_the_total(five):
    segs, tot = five["segments"], five["total"]
    assert len(segs) == 5
    assert sum(s["fuel_g"] for s in segs) == pytest.approx(tot["fuel_g"], rel=1e-12)
    assert sum(s["distance_mi"] for s in segs) == pytest.approx(tot["distance_mi"], rel=1e-9)
    assert sum(s["soc_deviation_pct"] for s in segs) == pytest.approx(
        tot["soc_deviation_pct"], abs=1e-12
    )
    assert sum(s["engine_starts"] for s in segs) == tot["engine_starts"]
    assert sum(s["net_energy_change_wh"] for s in segs) == pytest.approx(
        tot["net_energy_change_wh"], abs=1e-9
    )
    # the SOC carries over: each segment starts where the previous one ended
    assert segs[0]["soc_start"] == 0.065
    for a, b in pairwise(segs):
        assert b["soc_start"] == a["soc_end"] and b["start_s"] == a["end_s"]
    # MPG is total miles / total gallons, not a mean of the segments' MPG
    gallons = tot["fuel_g"] / 745.0 / LITRES_PER_GALLON
    assert tot["mpg"] == pytest.approx(tot["distance_mi"] / gallons, rel=1e-9)
    assert tot["fuel_gal"] == pytest.approx(gallons) and tot["fuel_l"] == pytest.approx(
        gallons * LITRES_PER_GALLON
    )
    assert tot["distance_mi"] == pytest.approx(7.45 + 10.26 + 8.01 + 3.58 + 7.45, abs=0.05)
    assert min(s["mpg"] for s in segs) < tot["mpg"] < max(s["mpg"] for s in segs)
    # the A/C segment costs more fuel per mile than the other low-speed cycle
    assert segs[3]["fuel_g"] / segs[3]["distance_mi"] > segs[0]["fuel_g"] / segs[0]["distance_mi"]


def test_five_cycle_j1711_field(five):
    tot = five["total"]
    j = tot["j1711"]
    assert j["limit"] == 0.01 and j["ok"] is tot["j1711_ok"] is True
    assert j["fuel_energy_wh"] == pytest.approx(tot["fuel_g"] * 43.0e3 / 3600.0)
    assert j["nec_ratio"] == pytest.approx(abs(j["nec_wh"]) / j["fuel_energy_wh"])
    assert abs(tot["soc_deviation_pct"]) <= 0.01
    # issue 11: the plant keeps the window (the US06 peaks used to break the 3.0 V cell floor:
    # 8 violations); the derated US06 leaves the SOC so that the SC03 segment's NEC is 1.2 %
    # of its fuel energy (-0.165 % SOC), the other segments and the total within 1 %
    assert tot["window_violations"] == 0
    assert [s["cycle"] for s in five["segments"] if not s["j1711_ok"]] == ["sc03"]


def test_five_cycle_sequence_is_one_run_not_five(bevx, five):
    """The stitched run differs from five separate CS tests: the SOC is not reset."""
    res = five["results"]["recms"]
    assert res.time_s[-1] == pytest.approx(1369 + 765 + 600 + 600 + 1369)
    assert five["segments"][1]["soc_start"] != 0.065


def test_j1711_check_flags_a_large_net_energy_change(bevx):
    from ems.strategies import run_strategy

    problem, _ = csp.cs_run(bevx, "udds", "rule")
    # a thermostat with a low switch-on SOC ends the cycle mid-band
    problem_summary = run_strategy(problem, "rule", {"soc_on": 0.053}).summary
    j = csp.j1711(problem, problem_summary)
    assert problem_summary["soc_deviation_pct"] < -0.2
    assert j["ok"] is False and j["nec_ratio"] > 0.01


def _summary(problem, strategy):
    from ems.strategies import run_strategy

    return run_strategy(problem, strategy).summary


# ---- charge-sustaining tests -----------------------------------------------------------------
def test_charge_sustaining_test_summary(bevx):
    s = csp.charge_sustaining_test(bevx, "hwfet", "recms")
    assert s["cycle"] == "hwfet" and s["aux_w"] == 300.0
    assert s["j1711"]["ok"] and s["j1711_ok"] and abs(s["soc_deviation_pct"]) <= 0.01
    assert s["fuel_l"] == pytest.approx(s["fuel_g"] / 745.0)
    assert 300 < s["fuel_g"] < 900 and s["engine_starts"] > 0


def test_cs_cycles_uses_the_ac_load_on_sc03(bevx):
    rep = csp.cs_cycles(bevx, "recms", cycle_dir=SHARED)
    assert list(rep["cycles"]) == ["udds", "hwfet", "us06", "sc03"]
    assert rep["cycles"]["sc03"]["aux_w"] == 1500.0
    assert {rep["cycles"][c]["aux_w"] for c in ("udds", "hwfet", "us06")} == {300.0}
    ac_off = csp.charge_sustaining_test(bevx, "sc03", "recms", cycle_dir=SHARED)
    assert rep["cycles"]["sc03"]["fuel_g"] > ac_off["fuel_g"] + 30  # 1.2 kW over 600 s
    for name, s in rep["cycles"].items():
        assert s["j1711_ok"]
        # at the documented 3.0 V cell floor the pack cannot always add its share on US06 and
        # SC03 peaks (docs/validation.md, "Calibrations and limits"): counted, few
        assert (
            s["window_violations"] == 0
            if name in ("udds", "hwfet")
            else s["window_violations"] <= 12
        )


# ---- MDT sweep ---------------------------------------------------------------------------
def test_mdt_sweep_shape(bevx):
    rep = csp.mdt_sweep(bevx, "recms", mdts=(0, 10, 30))
    assert rep["cycles"] == ["udds", "hwfet"] and rep["mdts_s"] == [0.0, 10.0, 30.0]
    assert [r["mdt_s"] for r in rep["rows"]] == [0.0, 10.0, 30.0]
    for row in rep["rows"]:
        for c in ("udds", "hwfet"):
            cell = row[c]
            assert set(cell) >= {
                "soc_deviation_pct",
                "fuel_g",
                "engine_starts",
                "window_violations",
                "short_dwells",
                "j1711_ok",
            }
            assert math.isfinite(cell["soc_deviation_pct"]) and cell["fuel_g"] > 0
            assert cell["window_violations"] == 0
    starts = [r["udds"]["engine_starts"] for r in rep["rows"]]
    assert starts[0] > starts[1] > starts[2]  # longer dwell, fewer starts
    assert rep["rows"][0]["udds"]["short_dwells"] == 0  # no rule, nothing to release


def test_mdt_sweep_default_is_table_5_20(bevx):
    assert csp.THESIS_MDTS_S == (0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0)


# ---- the label --------------------------------------------------------------------------------
def test_bevx_label_fields_and_tank_rule(bevx, five):
    lab = csp.bevx_label(bevx, "recms", five=five)
    for key in (
        "mpge_electric",
        "mpg_gasoline",
        "electric_range_mi",
        "fuel_tank_l",
        "fuel_tank_gal",
        "apu_range_mi",
        "total_range_mi",
    ):
        assert isinstance(lab[key], float) and math.isfinite(lab[key]) and lab[key] > 0, key
    assert lab["mpg_gasoline"] == five["total"]["mpg"]
    assert 95 < lab["mpge_electric"] < 120 and 30 < lab["mpg_gasoline"] < 70
    # requirement #03 and its report
    assert lab["electric_range_ok"] is (lab["electric_range_mi"] >= 80.0)
    assert lab["electric_range_ok"]
    # requirement #04: the largest 0.1-L tank whose adjusted APU range <= electric range
    k = ADJUSTMENT_FACTOR
    assert lab["apu_adjustment"] == k
    assert lab["apu_range_mi"] == pytest.approx(lab["fuel_tank_gal"] * lab["mpg_gasoline"] * k)
    assert lab["apu_range_mi"] <= lab["electric_range_mi"] and lab["apu_range_ok"]
    bigger = (lab["fuel_tank_l"] + 0.1) / LITRES_PER_GALLON * lab["mpg_gasoline"] * k
    assert bigger > lab["electric_range_mi"]
    assert lab["fuel_tank_gal"] == pytest.approx(lab["fuel_tank_l"] / LITRES_PER_GALLON)
    assert lab["fuel_tank_l_unadjusted_basis"] < lab["fuel_tank_l"]
    assert lab["total_range_mi"] == pytest.approx(lab["electric_range_mi"] + lab["apu_range_mi"])
    assert lab["total_range_mi"] <= 2 * lab["electric_range_mi"]
    # the CD part is the BEV 2-cycle label down to the CS level
    assert lab["cd_label"]["soc_end_of_test"] == 0.065


def test_bevx_label_runs_the_final_configuration(bevx):
    lab = csp.bevx_label(bevx, cycle_dir=SHARED)
    assert lab["strategy"] == "recms" and lab["mdt_s"] == 10.0
    assert "MDT 10 s" in lab["mpg_basis"] and lab["mpg_j1711_ok"]


# ---- errors -------------------------------------------------------------------------------------
def test_bad_inputs(bevx, tmp_path):
    with pytest.raises(ParameterError, match="unknown strategy 'a2c'"):
        csp.five_cycle(bevx, "a2c", SHARED)
    with pytest.raises(ParameterError, match="mdt must be a finite number of seconds >= 0"):
        csp.charge_sustaining_test(bevx, "udds", "recms", mdt_s=-1)
    with pytest.raises(ParameterError, match="not to dp"):
        csp.mdt_sweep(bevx, "dp")
    with pytest.raises(ParameterError, match="has no APU"):
        csp.charge_sustaining_test(get_vehicle("spark_ev"), "udds")
    with pytest.raises(InputFileError, match="does not exist"):
        csp.load_cs_cycle("sc03", tmp_path / "absent")
    with pytest.raises(InputFileError, match="sc07"):
        csp.load_cs_cycle("sc07", tmp_path)  # an existing folder without it


# ---- the command ---------------------------------------------------------------------------------
_run = functools.partial(run_cli, main=cli.main)


def test_cli_cs_cycles_json(capsys):
    code, out, err = _run(capsys, "cs", "bevx", "--json", "--cycle-dir", str(SHARED))
    assert code == 0 and err == ""
    d = json.loads(out)
    assert d["procedure"] == "cycles" and d["strategy"] == "recms"
    assert list(d["cycles"]) == ["udds", "hwfet", "us06", "sc03"]
    for name, s in d["cycles"].items():
        assert isinstance(s["fuel_g"], float)
        assert (
            s["window_violations"] == 0
            if name in ("udds", "hwfet")
            else s["window_violations"] <= 12
        )


def test_cli_cs_mdt_text_and_plot(capsys, tmp_path):
    png = tmp_path / "mdt.png"
    code, out, err = _run(
        capsys,
        "cs",
        "bevx",
        "--procedure",
        "mdt",
        "--mdt",
        "10",
        "--strategy",
        "ecms",
        "--plot",
        str(png),
    )
    assert code == 0, err
    assert "Table 5.20" in out and re.search(r"^\s+10\s+[+-]\d", out, re.M)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_cs_five_cycle_without_dp(capsys):
    code, out, err = _run(
        capsys,
        "cs",
        "bevx",
        "--procedure",
        "five-cycle",
        "--no-dp",
        "--json",
        "--cycle-dir",
        str(SHARED),
    )
    assert code == 0, err
    d = json.loads(out)
    assert "dp" not in d and len(d["segments"]) == 5 and d["total"]["j1711_ok"] is True


@pytest.mark.parametrize(
    "argv, message",
    [
        (["cs", "spark_ev"], "needs a vehicle with an APU"),
        (["cs", "bevx", "--mdt", "-5"], "mdt must be"),
        (["cs", "bevx", "--cycle-dir", "/nonexistent/dir"], "does not exist"),
        (["cs", "bevx", "--procedure", "mdt", "--strategy", "dp"], "not to dp"),
        (["cs", "bevx", "--set", "r_dis"], "expected NAME=VALUE"),
        (["cs", "bevx", "--set", "nope=1"], "unknown parameter 'nope'"),
        (["cs", "bevx", "--procedure", "tables"], "invalid choice"),
        (["cs", "bevx", "--plot", "/nonexistent/dir/x.png"], "does not exist"),
    ],
)
def test_cli_cs_bad_input_is_one_line(capsys, argv, message):
    code, out, err = _run(capsys, *argv)
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in err
    assert re.match(r"ems( cs)?: error: ", lines[0])


# ---- DP reference (a 4700-step DP at 800 SOC points: ~5 s with the numba backend) -------------
def test_five_cycle_dp_reference(bevx):
    rep = csp.five_cycle(bevx, "recms", SHARED, soc_points=800)
    dp = rep["dp"]
    assert abs(dp["total"]["soc_deviation_pct"]) <= 0.01 and dp["total"]["window_violations"] == 0
    assert dp["total"]["fuel_g"] < rep["total"]["fuel_g"]
    # the ratio is against the DP solved to the strategy's own final SOC (no SOC correction)
    eq = dp["equal_final_soc"]
    assert eq["final_soc_window"][0] == pytest.approx(
        rep["total"]["soc_final"] - eq["relaxed_by"], abs=1e-12
    )
    assert dp["mpg_ratio"] == pytest.approx(eq["fuel_g"] / rep["total"]["fuel_g"])
    assert dp["mpg_ratio_to_target_dp"] == pytest.approx(rep["total"]["mpg"] / dp["total"]["mpg"])
    assert 0.8 < dp["mpg_ratio"] < 1.0
    assert sum(s["fuel_g"] for s in dp["segments"]) == pytest.approx(dp["total"]["fuel_g"])


def test_sc03_is_found_bundled_or_in_the_default_shared_folder():
    """Without a cycle folder SC03 comes from the package when ``available_cycles()`` lists it,
    else from <repo>/../shared/data/cycles; the shared folder is only the default while a CS
    cycle is missing from the list."""
    from drivelines.cycles import available_cycles

    listed = set(available_cycles())
    folder = csp.default_cycle_dir()
    if set(csp.CS_CYCLES) <= listed:
        assert folder is None
    elif folder is None:
        pytest.skip("SC03 is not bundled and this checkout has no ../shared/data/cycles")
    sc03 = csp.load_cs_cycle("sc03")
    assert sc03.name == "sc03"
    np.testing.assert_array_equal(sc03.speed_mps, load_cycle("sc03", SHARED).speed_mps)


def test_reports_follow_the_result_protocol(five, tmp_path):
    from drivelines.results import Result

    assert isinstance(five, Result) and isinstance(five, dict)
    summary = five.summary()
    assert "results" not in summary and "problem" not in summary
    assert summary["total"]["fuel_g"] == five["total"]["fuel_g"]
    json.dumps(summary, allow_nan=False)
    path = five.to_json(tmp_path / "five.json")
    assert json.loads(path.read_text()) == summary


def test_mdt_sweep_on_executors_matches_in_process(bevx):
    """The sweep's cases on a thread pool and on a dask LocalCluster (loopback) give the
    in-process rows exactly."""
    from concurrent.futures import ThreadPoolExecutor

    kw = dict(cycles=("udds", "hwfet"), mdts=(0.0, 10.0), cycle_dir=SHARED)
    local = csp.mdt_sweep(bevx, "recms", **kw)
    with ThreadPoolExecutor(2) as pool:
        assert csp.mdt_sweep(bevx, "recms", executor=pool, **kw)["rows"] == local["rows"]
    with loopback_dask_client() as client:
        remote = csp.mdt_sweep(bevx, "recms", executor=client, **kw)
    assert remote["rows"] == local["rows"]


def test_cli_workers_only_for_the_mdt_sweep(capsys):
    code, out, err = _run(capsys, "cs", "bevx", "--procedure", "cycles", "--workers", "2")
    assert code == 2 and "apply to --procedure mdt only" in err and out == ""


def test_cs_settings_own_the_defaults_and_check_them_once():
    import inspect

    s = csp.CSSettings()
    assert (s.strategy, s.mdt_s, s.progress) == ("recms", 0.0, False)
    for fn in (csp.cs_run, csp.charge_sustaining_test, csp.five_cycle):
        sig = inspect.signature(fn).parameters
        assert sig["mdt_s"].default == s.mdt_s and sig["strategy"].default == s.strategy
    assert inspect.signature(csp.bevx_label).parameters["mdt_s"].default == csp.LABEL_MDT_S
    for kwargs, match in [
        (dict(strategy="a2c"), "unknown strategy 'a2c'"),
        (dict(mdt_s=-1), "mdt must be a finite number of seconds >= 0"),
        (dict(soc_points=1), "soc_points must be an integer >= 2"),
        (dict(soc_initial=1.5), r"soc_initial must lie in \(0, 1\)"),
        (dict(params=[1.0]), "params must be a mapping"),
    ]:
        with pytest.raises(ParameterError, match=match):
            csp.CSSettings(**kwargs)
    with pytest.raises(ParameterError, match="soc_points must be an integer >= 2"):
        csp.five_cycle(get_vehicle("bevx"), "dp", SHARED, soc_points=0)
