"""The plant (drivelines.sim.plant) on a range extender, a BEV and a file-only two-speed BEV."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from drivelines.components import apu_rules
from drivelines.errors import ParameterError
from drivelines.sim import (
    Plant,
    PlantOptions,
    TractionDemand,
    backward,
    manoeuvre_power,
    traction_demand,
)
from drivelines.units import RPM_TO_RADPS
from drivelines.vehicle.vehicle import get_vehicle

TWO_SPEED = Path(__file__).resolve().parents[2] / "examples" / "vehicles" / "two_speed_bev.toml"


@pytest.fixture(scope="module")
def bevx_plant(bevx, udds):
    return Plant(bevx, udds)


@pytest.fixture(scope="module")
def bev_plant(spark, udds):
    return Plant(spark, udds)


def test_demand_is_the_backward_simulation(bevx, udds, bevx_plant):
    d = traction_demand(bevx, udds, 0.065)
    assert isinstance(d, TractionDemand) and d.trace_note == "" and d.n_steps == 1369
    bw = backward(bevx.with_params(aux_w=0.0), udds, soc_initial=0.065, strict=False)
    np.testing.assert_array_equal(d.traction_w, bw["motor_elec_power_w"][1:])
    np.testing.assert_array_equal(d.speed_mps, udds.speed_mps)
    assert d.distance_m / 1609.344 == pytest.approx(7.45, abs=0.01)
    with pytest.raises(AttributeError):
        d.trace_note = "x"  # frozen
    np.testing.assert_array_equal(bevx_plant.demand_w, d.traction_w + 300.0)


def test_bevx_plant_step_is_the_apu_rules_and_the_battery_step(bevx, bevx_plant):
    pl = bevx_plant
    assert pl.has_apu and pl.soc_initial == pl.soc_target == pl.soc_max == 0.065
    assert pl.soc_min == 0.05
    apu = pl.apu
    k = 300
    idx = np.arange(apu.speed_rpm.size)
    index, nxt = np.meshgrid(idx, idx, indexing="ij")
    soc = np.full(index.shape, 0.06)
    out = pl.step(k, soc, index, nxt)
    fuel, p_apu, start = apu_rules.stage(
        index,
        nxt,
        pl.dt_s[k],
        apu.fuel_g_per_s,
        apu.power_w,
        apu.kinetic_j,
        apu.start_fuel_g,
    )
    soc_next, p_batt, ok, spill = bevx.battery.advance(
        soc, p_apu, pl.demand_w[k], pl.dt_s[k], 0.05, 0.065, pl.soc_ceiling
    )
    assert pl.soc_ceiling == bevx.battery.full_soc < bevx.battery.soc_max
    np.testing.assert_array_equal(out.soc_next, soc_next)
    np.testing.assert_array_equal(out.fuel_g, fuel)
    np.testing.assert_array_equal(out.battery_power_w, p_batt)
    np.testing.assert_array_equal(out.feasible, ok)
    np.testing.assert_array_equal(out.start, start)
    assert out.start[0, 1:].all() and not out.start[1:, :].any()
    # a start draws the APU's kinetic energy at idle (inertia of the compiled model)
    w_idle = bevx.apu.engine.idle_speed_radps
    assert pl.start_energy_j == pytest.approx(0.5 * bevx.apu.inertia_kgm2 * w_idle**2)
    assert w_idle == pytest.approx(apu.speed_rpm[apu.idle_index] * RPM_TO_RADPS)


@pytest.mark.parametrize("which", ["spark_ev", "two_speed"])
def test_bev_plant_is_the_battery_alone(which, spark, udds, bev_plant):
    vehicle = spark if which == "spark_ev" else get_vehicle(str(TWO_SPEED))
    pl = bev_plant if which == "spark_ev" else Plant(vehicle, udds)
    assert not pl.has_apu
    bat = vehicle.battery
    assert (pl.soc_initial, pl.soc_min, pl.soc_max) == (0.8, bat.soc_min, bat.soc_max)
    soc = pl.soc_initial
    socs = [soc]
    for k in range(pl.n_steps):  # nothing to decide: index 0 -> 0 at every step
        out = pl.step(k, soc, 0, 0)
        assert out.fuel_g == 0 and out.apu_power_w == 0 and not out.start and out.feasible
        soc = float(out.soc_next)
        socs.append(soc)
    # the backward simulation's battery, stepped by the plant: the same SOC trace (backward
    # resolves the SOC by three vectorised fixed-point passes, so the resistance is read at a
    # SOC a few nano-units away; tests/ems/test_physics_once.py replays those passes exactly)
    bw = backward(vehicle, udds, soc_initial=0.8)
    np.testing.assert_allclose(socs, bw["soc"], rtol=0, atol=1e-8)
    np.testing.assert_array_equal(pl.demand_w, bw["battery_power_w"][1:])
    assert pl.mpg(0.0) == float("inf")


def test_options_both_configurations():
    strategies, dp = PlantOptions(), PlantOptions.thesis_dp()
    np.testing.assert_array_equal(strategies.shifts(), [-2, -1, 0, 1, 2])
    assert strategies.stop_from_any_speed and not dp.stop_from_any_speed
    np.testing.assert_array_equal(dp.shifts(), [-1, 0, 1])
    assert strategies.grid[-1] == 4500.0 and strategies.grid.size == 10
    coarse = PlantOptions.thesis_dp(np.linspace(0, 4500, 4))
    np.testing.assert_array_equal(coarse.shifts(), [-1, 0, 1])
    assert coarse.speed_move_rpm == 1500.0


def test_candidates_without_a_stop_from_any_speed(bevx_plant):
    apu = bevx_plant.apu
    shifts = PlantOptions().shifts()
    running = np.array([5, 7, apu.idle_index])
    any_speed = apu.command_candidates(running[:, None], shifts[None, :])
    through_idle = apu.command_candidates(running[:, None], shifts[None, :], stop_any=False)
    assert np.all(any_speed[:, -1] == 0)
    np.testing.assert_array_equal(through_idle[:, -1], running)
    np.testing.assert_array_equal(through_idle[:, :-1], any_speed[:, :-1])


def test_manoeuvre_power_holds_the_soc_for_any_battery(bevx, tmp_path):
    from drivelines.cycles import Cycle

    t = np.arange(0, 12.5, 0.5)
    stop = Cycle("stop", t, np.maximum(20.0 - 2.0 * t, 0.0))
    p = manoeuvre_power(bevx, stop, 0.065)
    assert p[0] == 0 and p.min() < -10e3  # regeneration while braking
    path = tmp_path / "bevx_cells.toml"
    path.write_text(_CELLS.format(base=_bundled("bevx")))
    cells = get_vehicle(str(path))
    assert "battery_capacity_ah" not in cells.parameters
    p_cells = manoeuvre_power(cells, stop, 0.065)
    np.testing.assert_allclose(p_cells, p, rtol=1e-9)  # same drive, same motor


def _bundled(name: str) -> str:
    from drivelines.vehicle.vehicle import BUNDLED_DIR

    return (BUNDLED_DIR / f"{name}.toml").as_posix()


_CELLS = """name = "bevx_cells"
description = "bevx with its pack given by cell parameters"
based_on = "{base}"

[components.battery]
kind = "battery"
map = "nmc_cells"
battery_n_series = 96
battery_n_parallel = 2
battery_cell_capacity_ah = 33.0
battery_cell_resistance_ohm = 0.00219
battery_cell_v_min = 2.5
battery_cell_v_max = 4.15
battery_max_power_w = 115000.0
battery_soc_min = 0.03
battery_soc_max = 0.98
coulombic_eff = 0.95

[sources]
battery_n_series = "test pack: 96s2p like the Spark EV"
battery_n_parallel = "test pack"
battery_cell_capacity_ah = "test pack: 66 Ah / 2"
battery_cell_resistance_ohm = "test pack: Spark EV mid-SOC cell resistance"
battery_cell_v_min = "test pack"
battery_cell_v_max = "test pack"
battery_max_power_w = "test pack: 115 kW"
battery_soc_min = "test pack"
battery_soc_max = "test pack"
coulombic_eff = "test pack"
"""


def test_recms_runs_on_a_cell_parameter_pack(bevx, tmp_path):
    from ems.strategies.problem import EnergyProblem
    from ems.strategies.registry import run_strategy

    path = tmp_path / "bevx_cells.toml"
    path.write_text(_CELLS.format(base=_bundled("bevx")))
    res = run_strategy(EnergyProblem(get_vehicle(str(path)), "udds"), "recms")
    assert res.summary["window_violations"] == 0
    assert abs(res.summary["soc_deviation_pct"]) < 0.05  # tuned on the bundled pack, not this one
    assert 300 < res.summary["fuel_g"] < 450


# ---- errors ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, match",
    [
        (
            {"speed_rate_rpm_s": 0.0},
            r"plant options: speed_rate_rpm_s must be a number > 0 rpm/s",
        ),
        ({"speed_resolution_rpm": float("nan")}, r"speed_resolution_rpm must be a number > 0"),
        ({"speed_grid_rpm": (0.0,)}, r"speed_grid_rpm must be a list of at least two"),
    ],
)
def test_bad_options(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        PlantOptions(**kwargs)


def test_bad_resolution():
    with pytest.raises(
        ParameterError,
        match=r"resolution_rpm must be a multiple of the "
        r"speed-grid step 500 rpm, got 300",
    ):
        PlantOptions(speed_resolution_rpm=300.0).shifts()


def test_bev_plant_errors(bev_plant, spark, udds):
    with pytest.raises(
        ParameterError,
        match=r"vehicle 'spark_ev' has no APU; energy "
        r"management needs a range extender",
    ):
        _ = bev_plant.apu
    with pytest.raises(
        ParameterError,
        match=r"vehicle 'spark_ev' has no APU; an engine-speed "
        r"index other than 0 needs",
    ):
        bev_plant.step(0, 0.8, 0, 2)
    with pytest.raises(ParameterError, match=r"options must be a PlantOptions, got dict"):
        Plant(spark, udds, options={"speed_move_rpm": 500})


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"soc_initial": 1.5}, r"soc_initial must be a fraction in \[0, 1\]"),
        ({"soc_initial": "high"}, r"soc_initial must be a number"),
        ({"soc_min": 0.01}, r"SOC window \[0.01, 0.98\] must lie in the battery window"),
        ({"soc_initial": 0.5, "soc_min": 0.6}, r"soc_initial = 0.5 is outside the SOC window"),
        ({"aux_w": [1.0, 2.0]}, r"aux_w must be a number or one value per step \(1369\)"),
        ({"aux_w": -5.0}, r"aux_w must be finite and >= 0 W"),
    ],
)
def test_bad_windows_and_loads(spark, udds, kwargs, match):
    with pytest.raises(ParameterError, match=match):
        Plant(spark, udds, **kwargs)
