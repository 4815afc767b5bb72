"""Backward and forward simulation: energy balances, agreement, limits, infeasibility, outputs.

Real data: the bundled EPA cycles and SC03 read from the shared data directory (never copied
into the project).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from _shared import SHARED_CYCLES
from drivelines.cycles.cycles import MPS_PER_MPH, Cycle, load_cycle
from drivelines.errors import InfeasibleError, InputFileError, ParameterError
from drivelines.model import templates
from drivelines.sim import (
    PIDriver,
    SimResult,
    backward,
    forward,
    performance,
    write_atomic,
)
from drivelines.vehicle.vehicle import get_vehicle


@pytest.fixture(scope="module")
def sc03():
    path = SHARED_CYCLES / "sc03.csv"
    if not path.is_file():
        pytest.skip(f"shared cycle data not found at {path}")
    return load_cycle(path)


@pytest.fixture(scope="module")
def fwd_udds(spark, udds):
    return forward(spark, udds)


def _launch_cycle(accel=6.0, v_top=12.0):
    """Synthetic schedule: standstill, a launch at ``accel`` m/s^2, cruise, stop."""
    t = np.arange(0.0, 41.0)
    v = np.clip(accel * (t - 2.0), 0.0, v_top)
    v[t > 30] = np.clip(v_top - 2.0 * (t[t > 30] - 30.0), 0.0, None)
    return Cycle("launch", t, v)


# ---- backward: exact balances -----------------------------------------------------------
def test_backward_wheel_energy_balance_is_exact(spark, udds):
    r = backward(spark, udds)
    s = r.series
    nm = spark.numeric
    dt = np.diff(s["time_s"])
    x = 0.5 * (s["speed_mps"][1:] + s["speed_mps"][:-1]) / nm.C[0, 0]
    motor_j = np.sum(s["motor_mech_power_w"][1:] * dt)
    brake_j = np.sum(s["friction_brake_force_n"][1:] * x * nm.C[0, 0] * dt)
    road_j = np.sum(s["road_force_n"][1:] * x * nm.C[0, 0] * dt)
    damping_j = np.sum(nm.damping_matrix[0, 0] * x**2 * dt)
    # UDDS starts and ends at rest: no net kinetic energy
    assert motor_j - brake_j == pytest.approx(road_j + damping_j, rel=1e-9)
    assert brake_j > 0 and road_j > 0


def test_backward_electrical_balances(spark, udds):
    r = backward(spark, udds)
    s = r.series
    np.testing.assert_allclose(s["battery_power_w"], s["motor_elec_power_w"] + s["aux_power_w"])
    # motor never creates energy
    assert np.all(s["motor_elec_power_w"] >= s["motor_mech_power_w"] - 1e-9)
    # Coulomb counting: SOC change = -sum(eta I dt) / Q, eta on charge only
    i = s["battery_current_a"][1:]
    dt = np.diff(s["time_s"])
    eta = np.where(i < 0, spark.battery.coulombic_efficiency, 1.0)
    dsoc = -np.sum(eta * i * dt) / (3600 * spark.battery.capacity_ah)
    assert s["soc"][-1] - s["soc"][0] == pytest.approx(dsoc, rel=1e-9)
    # terminal power = V I
    np.testing.assert_allclose(
        s["battery_voltage_v"] * s["battery_current_a"], s["battery_power_w"], rtol=1e-9, atol=1e-6
    )
    summ = r.summary()
    assert summ["soc_final"] < summ["soc_initial"]
    assert summ["wh_per_mi_ac"] > summ["wh_per_mi"] > 0
    assert summ["feasible"] and summ["issues"] == []


def test_backward_reads_ratios_from_the_compiled_model(spark, udds):
    base = backward(spark, udds)
    geared = backward(spark.with_params(i_fd=4.5), udds)
    k = base.series["speed_mps"] > 1.0
    ratio = geared.series["motor_speed_radps"][k] / base.series["motor_speed_radps"][k]
    np.testing.assert_allclose(ratio, 4.5 / 3.87, rtol=1e-12)
    # and the motor speed is the wheel speed times speed_map['mot']
    w_wh = 0.5 * (udds.speed_mps[1:] + udds.speed_mps[:-1]) / spark.numeric.parameters["r_wh"]
    np.testing.assert_allclose(
        base.series["motor_speed_radps"][1:], spark.numeric.speed_map["mot"][0] * w_wh, rtol=1e-12
    )


def test_standing_vehicle_has_no_road_load_or_power(spark, udds):
    r = backward(spark, udds)
    s = r.series
    standing = np.r_[False, (udds.speed_mps[1:] == 0) & (udds.speed_mps[:-1] == 0)]
    assert standing.sum() > 100
    assert np.all(s["road_force_n"][standing] == 0)
    assert np.all(s["motor_mech_power_w"][standing] == 0)
    np.testing.assert_allclose(s["battery_power_w"][standing], spark.aux.power_w)


def test_full_battery_limits_regeneration(spark, udds):
    full = backward(spark, udds, soc_initial=spark.battery.soc_max)
    mid = backward(spark, udds, soc_initial=0.8)
    # at full charge the cell voltage limit leaves regeneration to the friction brakes
    assert full.summary()["regen_energy_wh"] < 0.9 * mid.summary()["regen_energy_wh"]
    assert full.summary()["friction_brake_energy_wh"] > mid.summary()["friction_brake_energy_wh"]
    assert full.feasible
    p_chg = spark.battery.max_charge_power(np.r_[full.soc[0], full.soc[:-1]])
    assert np.all(-full.series["battery_power_w"] <= p_chg * 1.01 + 1.0)


# ---- infeasible cycles --------------------------------------------------------------------
def test_infeasible_launch_is_reported_with_time_and_shortfall(spark):
    cyc = _launch_cycle()
    with pytest.raises(InfeasibleError, match=r"cannot follow cycle 'launch'.*t=") as info:
        backward(spark, cyc)
    assert "motor torque short" in str(info.value) or "adhesion short" in str(info.value)
    r = backward(spark, cyc, strict=False)
    assert not r.feasible and not r.summary()["feasible"]
    kinds = {i.kind: i for i in r.issues}
    assert "motor_torque" in kinds and "traction" in kinds
    # the launch starts in the interval ending at t = 3 s
    assert kinds["motor_torque"].first_time_s == 3.0
    # required: m_eff a (+ road load) at the wheel, available 444 N m (below base speed)
    m_eff = spark.numeric.mass_matrix[0, 0] / spark.numeric.parameters["r_wh"] ** 2
    need_nm = (m_eff * 6.0 + 110.0) * spark.numeric.parameters["r_wh"] / 3.87
    assert kinds["motor_torque"].max_shortfall == pytest.approx(need_nm - 444.0, rel=0.05)
    assert kinds["motor_torque"].unit == "N·m"


def test_overspeed_cycle_is_reported(spark):
    t = np.arange(0.0, 61.0)
    v = np.minimum(t * 1.5, 42.0)  # 151 km/h, above the 5000 rpm top speed
    with pytest.raises(InfeasibleError, match="motor speed above limit"):
        backward(spark, Cycle("fast", t, v))


def test_forward_on_infeasible_launch_lags_and_fails_the_trace(spark):
    r = forward(spark, _launch_cycle(v_top=25.0))
    s = r.summary()
    assert s["trace_ok"] is False
    assert s["max_speed_error_mph"] > 2.0
    assert s["trace_first_violation_s"] is not None and 2.0 < s["trace_first_violation_s"] < 8.0
    # limits respected: motor envelope and driven-axle adhesion
    ser = r.series
    assert np.all(ser["motor_torque_nm"] <= 444.0 + 1e-6)
    assert np.all(ser["traction_force_n"] <= ser["traction_limit_n"] * 1.001 + 1.0)


# ---- forward against backward -------------------------------------------------------------
def test_forward_tracks_udds_within_epa_tolerance(fwd_udds):
    s = fwd_udds.summary()
    assert s["trace_ok"] is True
    assert s["max_speed_error_mph"] < 2.0
    assert fwd_udds.trace.n_points == len(fwd_udds.time_s)


@pytest.mark.parametrize("which", ["udds", "hwfet", "sc03"])
def test_forward_and_backward_energy_agree(spark, udds, hwfet, sc03, fwd_udds, which):
    cyc = {"udds": udds, "hwfet": hwfet, "sc03": sc03}[which]
    b = backward(spark, cyc).summary()
    f = (fwd_udds if which == "udds" else forward(spark, cyc)).summary()
    assert f["distance_mi"] == pytest.approx(b["distance_mi"], rel=0.01)
    assert f["battery_energy_wh"] == pytest.approx(b["battery_energy_wh"], rel=0.03)
    assert f["traction_energy_wh"] == pytest.approx(b["traction_energy_wh"], rel=0.03)
    assert f["soc_final"] == pytest.approx(b["soc_final"], abs=0.002)


def test_forward_from_full_battery_respects_charge_limit(spark, udds):
    r = forward(spark, udds, soc_initial=spark.battery.soc_max)
    assert not [i for i in r.issues if i.kind == "battery_charge"]
    b = backward(spark, udds, soc_initial=spark.battery.soc_max)
    assert r.summary()["battery_energy_wh"] == pytest.approx(
        b.summary()["battery_energy_wh"], rel=0.03
    )


def test_forward_integrates_a_flexible_driveline(spark, udds):
    # the generic driveline with a flexible driveshaft, gearbox in 4th (1:1): 3 states
    model = templates.get("generic_flexible").compile({"tr": "4"})
    nm = model.numeric({"m": spark.mass_kg})
    flex = dataclasses.replace(spark, model=model, numeric=nm, motors={"U_gm": ("gm", spark.motor)})
    with pytest.raises(ParameterError, match="needs the wheel speed as a rigid degree of freedom"):
        backward(flex, udds)
    r = forward(flex, udds)
    assert r.summary()["max_speed_error_mph"] < 2.0
    rigid = backward(spark, udds).summary()["battery_energy_wh"]
    assert r.summary()["battery_energy_wh"] == pytest.approx(rigid, rel=0.05)


def test_pi_driver_recovers_from_an_initial_error(spark):
    t = np.arange(0.0, 31.0)
    cyc = Cycle("cruise", t, np.full(t.size, 10.0))
    r = forward(spark, cyc, driver=PIDriver(kp=1.0, ki=0.2))
    v = r.series["speed_mps"]
    assert v[0] == pytest.approx(10.0)
    assert abs(v[-1] - 10.0) < 0.05
    with pytest.raises(ParameterError, match="kp must be"):
        PIDriver(kp=-1)


def test_pedal_run_holds_at_standstill_and_brakes_to_zero(spark):
    held = forward(spark, pedal=0.0, duration_s=5.0)
    assert np.all(held.series["speed_mps"] == 0.0)

    def pedal(t):
        return 1.0 if t < 5.0 else -0.5

    r = forward(spark, pedal=pedal, duration_s=15.0, dt_s=0.05)
    v = r.series["speed_mps"]
    assert v.max() > 15.0
    assert v[-1] == 0.0 and np.all(v >= 0)
    assert np.any(r.series["friction_brake_force_n"] > 0)
    assert np.any(r.series["motor_torque_nm"] < 0)  # regenerative share


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(), "either a cycle or a pedal"),
        (dict(pedal=1.0), "needs duration_s"),
        (dict(pedal=2.0, duration_s=1.0), r"pedal must lie in \[-1, 1\]"),
        (dict(pedal=1.0, duration_s=1.0, dt_s=0.0), "dt_s must be in"),
        (dict(pedal=1.0, duration_s=1.0, soc_initial=1.5), "soc_initial: must lie"),
    ],
)
def test_forward_argument_errors(spark, kwargs, match):
    with pytest.raises(ParameterError, match=match):
        forward(spark, **kwargs)


def test_backward_argument_errors(spark, udds):
    with pytest.raises(ParameterError, match="soc_initial: must lie"):
        backward(spark, udds, soc_initial=0.01)
    with pytest.raises(ParameterError, match="cycle must be a Cycle"):
        backward(spark, "udds")


# ---- performance (thesis Table 2.4) -------------------------------------------------------
@pytest.fixture(scope="module")
def perf(spark):
    return performance(spark)


def test_top_speed_within_2_percent_of_145_kph(perf, spark):
    assert perf["top_speed_kph"] == pytest.approx(145.0, rel=0.02)
    # it is the motor speed limit (5000 rpm) through the compiled ratio and radius
    nm = spark.numeric
    v_lim = spark.motor.max_speed_radps / nm.speed_map["mot"][0] * nm.C[0, 0] * 3.6
    assert perf["top_speed_kph"] == pytest.approx(v_lim, rel=0.005)


def test_0_96_within_5_percent_of_7_2_s(perf):
    assert perf["t_0_96_s"] == pytest.approx(7.2, rel=0.05)
    assert perf["mass_kg"] == pytest.approx(1375.0)  # curb + one driver


def test_0_48_is_bounded_by_the_wheel_torque(perf, spark):
    # missed goal (3.0 s): 444 N m x 3.87 at the wheel cannot accelerate the vehicle faster
    nm = get_vehicle("spark_ev", {"load_kg": 75}).numeric
    m_eff = nm.mass_matrix[0, 0] / nm.C[0, 0] ** 2
    f_max = 444.0 * nm.input_matrix[0, 0] / nm.C[0, 0]
    t_bound = (48 / 3.6) * m_eff / f_max
    assert perf["t_0_48_s"] > t_bound
    assert perf["t_0_48_s"] < 1.15 * t_bound + 0.2  # road load and the adhesion limit
    assert perf["t_0_48_rollout_s"] < perf["t_0_48_s"]
    assert perf["traction_limited_s"] > 0  # mu = 0.7 binds at launch
    for key in ("t_0_100_s", "t_60_100_s", "t_80_120_s"):
        assert perf[key] is not None and perf[key] > 0


def test_performance_monotone_in_mass_and_friction(spark, perf):
    heavy = performance(spark.with_params(m=1600))
    assert heavy["mass_kg"] == 1600.0  # an explicit m is kept
    assert heavy["t_0_96_s"] > perf["t_0_96_s"]
    grippy = performance(spark.with_params(mu=1.0))
    assert grippy["t_0_48_s"] <= perf["t_0_48_s"]
    assert grippy["traction_limited_s"] < perf["traction_limited_s"]


# ---- monotonicity: a result is honest only when it moves the right way --------------------
def _wh(vehicle, cycle, key="wh_per_mi"):
    return backward(vehicle, cycle).summary()[key]


@pytest.mark.parametrize(
    "param, low, high, cycles",
    [
        ("m", 1300.0, 1700.0, ("udds", "hwfet")),
        ("road_a_lbf", 20.0, 30.0, ("udds", "hwfet")),
        ("road_b_lbf_per_mph", 0.2, 0.6, ("udds", "hwfet")),
        ("road_c_lbf_per_mph2", 0.010, 0.016, ("udds", "hwfet")),
        ("aux_w", 0.0, 1000.0, ("udds", "hwfet")),
        ("max_regen", 0.98, 0.5, ("udds", "hwfet")),
    ],
)
def test_more_load_costs_more_energy(spark, udds, hwfet, param, low, high, cycles):
    cyc = {"udds": udds, "hwfet": hwfet}
    for name in cycles:
        assert _wh(spark.with_params({param: high}), cyc[name]) > _wh(
            spark.with_params({param: low}), cyc[name]
        )


def test_aerodynamic_term_matters_more_on_the_highway(spark, udds, hwfet):
    lo, hi = (
        spark.with_params(road_c_lbf_per_mph2=0.010),
        spark.with_params(road_c_lbf_per_mph2=0.016),
    )
    d_hwy = _wh(hi, hwfet) / _wh(lo, hwfet)
    d_city = _wh(hi, udds) / _wh(lo, udds)
    assert d_hwy > d_city > 1


def test_charger_efficiency_changes_wall_energy_only(spark, udds):
    a = backward(spark.with_params(charger_eff=0.9), udds).summary()
    b = backward(spark.with_params(charger_eff=0.8), udds).summary()
    assert b["wh_per_mi_ac"] > a["wh_per_mi_ac"]
    # the charging current (and its resistive loss) shifts slightly with the DC power
    assert b["wh_per_mi_ac"] / a["wh_per_mi_ac"] == pytest.approx(0.9 / 0.8, rel=1e-3)
    assert b["wh_per_mi"] == a["wh_per_mi"]
    assert b["soc_final"] == a["soc_final"]


def test_coulombic_loss_raises_the_wall_energy(spark, udds):
    ideal = backward(spark.with_params(coulombic_eff=1.0), udds).summary()
    base = backward(spark, udds).summary()
    assert base["wh_per_mi_ac"] > ideal["wh_per_mi_ac"]
    assert base["wh_per_mi"] == pytest.approx(ideal["wh_per_mi"], rel=1e-12)


def test_uphill_costs_more_than_level_than_downhill(spark, udds):
    def graded(g):
        return Cycle("g", udds.time_s, udds.speed_mps, np.full(len(udds), g))

    up, level, down = (_wh(spark, graded(g)) for g in (0.01, 0.0, -0.01))
    assert up > level > down


# ---- outputs ------------------------------------------------------------------------------
def test_csv_and_json_outputs_round_trip(spark, hwfet, tmp_path):
    r = backward(spark, hwfet)
    p = r.to_csv(tmp_path / "run.csv")
    with open(p, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == list(r.series)
    assert len(rows) == len(hwfet) + 1
    col = rows[0].index("soc")
    assert float(rows[-1][col]) == pytest.approx(r.soc[-1], rel=1e-15)
    j = r.to_json(tmp_path / "run.json")
    doc = json.loads(Path(j).read_text())
    assert doc["summary"]["wh_per_mi"] == pytest.approx(r.summary()["wh_per_mi"])
    assert len(doc["series"]["time_s"]) == len(hwfet)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "run.json"]


def test_outputs_are_atomic(spark, hwfet, tmp_path):
    r = backward(spark, hwfet)
    with pytest.raises(InputFileError, match="does not exist"):
        r.to_csv(tmp_path / "missing" / "run.csv")

    def boom(fh):
        fh.write("partial")
        raise RuntimeError("disk full")

    target = tmp_path / "x.csv"
    with pytest.raises(RuntimeError, match="disk full"):
        write_atomic(target, boom)
    assert list(tmp_path.iterdir()) == []


def test_summary_is_finite_json(spark, udds, fwd_udds):
    for res in (backward(spark, udds), fwd_udds):
        assert isinstance(res, SimResult)
        s = res.summary()
        json.dumps(s)
        for key in (
            "distance_mi",
            "wh_per_mi",
            "wh_per_mi_ac",
            "soc_initial",
            "soc_final",
            "max_speed_error_mph",
        ):
            assert math.isfinite(s[key]), key
        assert s["distance_mi"] == pytest.approx(udds.distance_mi, rel=0.005)


def test_us06_is_within_the_powertrain(spark):
    r = backward(spark, load_cycle("us06"))
    assert r.feasible
    assert r.summary()["max_battery_power_w"] < 115e3
    assert r.summary()["wh_per_mi"] > backward(spark, load_cycle("hwfet")).summary()["wh_per_mi"]


def test_sc03_speed_units(sc03):
    assert sc03.max_speed_mps / MPS_PER_MPH == pytest.approx(54.8, abs=0.1)
