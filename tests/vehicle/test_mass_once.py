"""The vehicle's mass is held once (the compiled driveline's m) and every way of setting it
(--param m, curb_kg, load_kg) gives the same vehicle, on bundled and file vehicles."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from _shared import run_cli
from drivelines import cli as drivelines_cli
from drivelines.errors import ParameterError
from drivelines.sim import backward, performance
from drivelines.vehicle import RoadLoadLaw, derived_mass_kg, get_vehicle
from drivelines.vehicle.loads import DRIVER_KG, EPA_TEST_LOAD_KG

EXAMPLE = str(Path(__file__).resolve().parents[2] / "examples" / "vehicles" / "two_speed_bev.toml")
VEHICLES = ["spark_ev", "bevx", EXAMPLE]


@pytest.mark.parametrize("name", VEHICLES)
def test_every_consumer_reads_the_one_mass(name):
    v = get_vehicle(name, {"m": 1623.5})
    assert v.numeric.parameters["m"] == 1623.5
    assert v.mass_kg == 1623.5 and v.parameters["m"] == 1623.5
    assert v.road_load.mass_kg == 1623.5
    # the vehicle holds no other copy: swap the numeric model and every reader follows
    nm = v.model.numeric({**v.numeric.parameters, "m": 1700.0})
    w = dataclasses.replace(v, numeric=nm)
    assert w.mass_kg == w.road_load.mass_kg == w.parameters["m"] == 1700.0
    assert "m" not in v.values


@pytest.mark.parametrize("name", VEHICLES)
def test_m_curb_and_load_give_the_same_vehicle(name, udds):
    base = get_vehicle(name)
    load = base.values["load_kg"]
    by_m = get_vehicle(name, {"m": 1400.0 + load})
    by_curb = get_vehicle(name, {"curb_kg": 1400.0})
    by_load = get_vehicle(name, {"load_kg": 1400.0 + load - base.values["curb_kg"]})
    assert by_m.mass_kg == by_curb.mass_kg == pytest.approx(by_load.mass_kg, rel=1e-15)
    np.testing.assert_array_equal(by_m.numeric.A, by_curb.numeric.A)
    a = backward(by_m, udds, strict=False).summary()
    b = backward(by_curb, udds, strict=False).summary()
    assert a == b
    assert a["mass_kg"] == by_curb.mass_kg != base.mass_kg


@pytest.mark.parametrize("name", VEHICLES)
def test_perf_with_m_equals_perf_with_curb_or_load(name):
    base = get_vehicle(name)
    curb = base.values["curb_kg"]
    runs = [
        performance(get_vehicle(name, params), duration_s=10.0)
        for params in (
            {"m": curb + 100.0 + DRIVER_KG},
            {"curb_kg": curb + 100.0},
            {"load_kg": 100.0 + DRIVER_KG},
        )
    ]
    assert runs[0] == runs[1] == runs[2]
    assert runs[0]["mass_kg"] == curb + 100.0 + DRIVER_KG
    # the default test load is one driver on the curb mass, not the file's (EPA) load
    assert performance(base, duration_s=1.0)["mass_kg"] == curb + DRIVER_KG


def test_cli_param_m_and_curb_kg_agree(capsys):
    outs = []
    for param in ("m=1500", "curb_kg=1425", "load_kg=200"):
        code, out, _ = run_cli(
            capsys,
            "perf",
            "spark_ev",
            "--param",
            param,
            "--duration",
            "9",
            "--json",
            main=drivelines_cli.main,
        )
        assert code == 0
        outs.append(json.loads(out))
    assert outs[0] == outs[1] == outs[2] and outs[0]["mass_kg"] == 1500.0


def test_the_rule_and_the_bundled_test_mass():
    assert (
        derived_mass_kg({"curb_kg": 1300.0, "load_kg": EPA_TEST_LOAD_KG})
        == get_vehicle("spark_ev").mass_kg
    )
    with pytest.raises(ParameterError, match="parameter 'curb_kg': must be > 0"):
        get_vehicle("spark_ev", {"m": 1500, "curb_kg": -1})


def test_road_load_law_binds_the_mass():
    law = RoadLoadLaw("epa_coastdown", (23.3637, 0.3946, 0.01245))
    light, heavy = law.at(1000.0), law.at(2000.0)
    assert float(light.force(10.0)) == float(heavy.force(10.0))  # level road: A + Bv + Cv²
    assert float(heavy.force(10.0, 0.05)) - float(heavy.force(10.0)) == pytest.approx(
        2 * (float(light.force(10.0, 0.05)) - float(light.force(10.0)))
    )
    phys = RoadLoadLaw("physical", (0.0074, 0.00027, 0.32, 2.2)).at(1300.0)
    assert float(phys.force(0.0)) == pytest.approx(94.34, abs=1e-2)
    with pytest.raises(ParameterError, match="kind must be 'epa_coastdown' or 'physical'"):
        RoadLoadLaw("wind", ())
