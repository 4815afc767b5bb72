"""Numeric domains checked when the vehicle is built, and figures that cannot exist reported
as such (no NaN, no ZeroDivisionError), and --param applied by every command that takes it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drivelines.cli import main as drivelines_main
from drivelines.cycles import Cycle
from drivelines.errors import ParameterError
from drivelines.sim import backward
from drivelines.sim.results import NO_DISTANCE_NOTE
from drivelines.vehicle import get_vehicle
from drivelines.vehicle.roadload import RoadLoadLaw
from ems.cli import main as ems_main
from ems.procedures.cs_test import _aux_of, procedure_aux_w
from tests._shared import run_cli


@pytest.mark.parametrize(
    "param, match",
    [
        ("road_a_lbf=-1000", r"parameter 'road_a_lbf': must be >= 0 \(the rolling term"),
        ("road_c_lbf_per_mph2=-0.1", r"parameter 'road_c_lbf_per_mph2': must be >= 0"),
        ("road_b_lbf_per_mph=-5", r"parameter 'road_b_lbf_per_mph': must be >= -2 sqrt\(A C\)"),
    ],
)
def test_road_load_outside_its_domain_is_refused_at_build(param, match):
    key, value = param.split("=")
    with pytest.raises(ParameterError, match=match):
        get_vehicle("spark_ev", {key: float(value)})


def test_road_load_domain_allows_a_fitted_negative_b():
    v = get_vehicle("spark_ev", {"road_b_lbf_per_mph": -1.0})  # above -2 sqrt(A C) = -1.08
    force = v.road_load.force(np.linspace(0.0, 60.0, 601))
    assert np.all(force >= 0)
    with pytest.raises(ParameterError, match=r"road load: f0 must be >= 0"):
        RoadLoadLaw("physical", (-1.0, 0.0, 0.3, 2.0))
    with pytest.raises(ParameterError, match=r"takes 3 coefficients, got 2"):
        RoadLoadLaw("epa_coastdown", (1.0, 2.0))


def test_perf_with_a_pushing_road_load_is_one_line(capsys):
    code, out, err = run_cli(
        capsys, "perf", "spark_ev", "--param", "road_a_lbf=-1000", main=drivelines_main
    )
    assert code == 2 and out == "" and err.count("\n") == 1 and "road_a_lbf" in err


@pytest.mark.parametrize(
    "param, match",
    [
        (
            "battery_capacity_ah=0.001",
            r"on .udds. the battery \(battery_capacity_ah = 0.001, 0.001 Ah\) reaches the "
            r"end-of-test SOC 0.05 before the vehicle moves: range 0 mi",
        ),
        ("m=1e9", r"on .udds. the vehicle cannot follow the cycle from its start \(motor_torque"),
        (
            "battery_capacity_ah=0.5",
            r"after 0.\d+ mi, within the first 'hwfet': a label needs at least one complete",
        ),
    ],
)
def test_a_label_without_one_complete_cycle_is_one_line(capsys, param, match):
    code, out, err = run_cli(capsys, "label", "spark_ev", "--param", param, main=ems_main)
    assert code == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err
    import re

    assert re.search(match, err), err


def _standstill() -> Cycle:
    t = np.arange(0.0, 31.0)
    return Cycle("standstill", t, np.zeros_like(t))


def test_a_run_without_distance_has_null_per_distance_figures_and_says_why(spark):
    s = backward(spark, _standstill()).summary()
    assert s["wh_per_mi"] is None and s["wh_per_km"] is None and s["wh_per_mi_ac"] is None
    assert s["per_distance_note"] == NO_DISTANCE_NOTE and s["battery_energy_wh"] > 0


def test_a_standstill_cycle_prints_no_nan(capsys, tmp_path):
    path = tmp_path / "stand.csv"
    path.write_text("time_s,speed_mph\n0,0\n10,0\n20,0\n")
    code, out, err = run_cli(capsys, "run", "spark_ev", str(path), main=ems_main)
    assert code == 0 and "nan" not in out.lower() and "no distance: no Wh/mi" in out
    code, out, err = run_cli(capsys, "run", "spark_ev", str(path), "--json", main=ems_main)
    data = json.loads(out)
    assert code == 0 and "NaN" not in out and data["wh_per_mi"] is None
    assert data["per_distance_note"] == NO_DISTANCE_NOTE
    code, out, err = run_cli(capsys, "run", "bevx", str(path), "--strategy", "rule", main=ems_main)
    assert code == 0 and "nan" not in out.lower() and "no mpg over 0.00 mi" in out


def test_an_explicit_aux_load_applies_to_every_procedure_cycle(bevx):
    assert _aux_of("sc03", bevx) == 1500.0 and _aux_of("udds", bevx) == 300.0
    loaded = get_vehicle("bevx", {"aux_w": 20000.0})
    assert _aux_of("sc03", loaded) == _aux_of("udds", loaded) == 20000.0
    assert procedure_aux_w(bevx, None) == float(bevx.parameters["aux_w"])


def test_ems_cs_applies_param_aux_w(capsys):
    code, out, err = run_cli(
        capsys,
        "cs",
        "bevx",
        "--strategy",
        "rule",
        "--param",
        "aux_w=2000",
        "--json",
        main=ems_main,
    )
    assert code == 0, err
    rows = json.loads(out)["cycles"]
    assert {r["aux_w"] for r in rows.values()} == {2000.0}
