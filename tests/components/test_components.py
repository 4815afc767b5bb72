"""Tests of drivelines.components: electric machines, engine, battery, blending, data."""

import math

import numpy as np
import pytest

from drivelines.components import (
    APU_GENERATOR_LOSSES,
    NMC_OCV_SOC,
    NMC_OCV_V,
    Q_LHV_THESIS_J_PER_KG,
    AuxiliaryLoad,
    Battery,
    BrakeBlending,
    EfficiencyTable,
    ElectricMachine,
    Engine,
    LossModel,
    PowerFractionEfficiency,
    TorqueLimit,
    apu_engine,
    apu_generator,
    bmep_from_torque,
    bsfc_from_efficiency,
    efficiency_from_bsfc,
    fastsim_motor_efficiency_curve,
    load_vehicle_record,
    spark_ev_battery,
    torque_from_bmep,
)
from drivelines.components.electric_machine import (
    FASTSIM_LARGE_BASELINE_EFF,
    FASTSIM_MC_PWR_OUT_PERC,
)
from drivelines.errors import ParameterError

RPM = 2 * math.pi / 60


# ------------------------------------------------------------------------------------------
# electric machines
# ------------------------------------------------------------------------------------------
def _table_machine():
    speed = np.linspace(0, 600, 7)
    torque = np.linspace(0, 300, 7)
    eta = 0.70 + 0.25 * np.outer(np.sin(np.linspace(0.2, 2.9, 7)), np.sin(np.linspace(0.3, 2.8, 7)))
    return ElectricMachine.from_efficiency_table("table", speed, torque, eta, 300.0, 80e3, 600.0)


MACHINES = {
    "table": _table_machine,
    "loss": lambda: ElectricMachine.from_loss_model(
        "loss", 300.0, 80e3, 900.0, 0.05, 2.0, 1e-6, 150.0
    ),
    "fastsim": lambda: ElectricMachine.from_fastsim_row(),
    "fastsim_linear": lambda: ElectricMachine.from_fastsim_row(lookup="linear"),
    "apu_generator": apu_generator,
}


@pytest.mark.parametrize("kind", sorted(MACHINES))
def test_machine_power_signs_and_losses_nonnegative(kind):
    em = MACHINES[kind]()
    w = np.linspace(0.0, em.max_speed_radps, 61)[:, None]
    frac = np.linspace(-1.0, 1.0, 81)[None, :]
    t = np.where(frac >= 0, frac * em.max_torque(w), -frac * em.min_torque(w))
    p_elec, ok = em.electrical_power(w, t)
    p_mech = w * t
    assert ok.all()
    assert np.all(np.isfinite(p_elec))
    assert np.all(p_elec[p_mech > 0] > 0)  # motoring draws power
    assert np.all(p_elec[p_mech > 0] >= p_mech[p_mech > 0])
    gen = p_mech < 0
    if kind not in ("loss", "apu_generator"):  # pure maps: generating always delivers power
        assert np.all(p_elec[gen] < 0)
    # generating never delivers more than the shaft power; with a loss model a lightly loaded
    # generator may even draw power (losses > shaft power), still with P_elec >= P_mech
    delivering = gen & (p_elec < 0)
    assert np.all(np.abs(p_elec[delivering]) <= np.abs(p_mech[delivering]) + 1e-9)
    assert np.all(p_elec[gen] >= p_mech[gen])
    assert np.all(em.losses(w, t) >= -1e-9)
    eta = em.efficiency(w, t)
    assert np.all((eta >= 0) & (eta <= 1))


def test_generating_at_useful_load_delivers_power():
    gen = apu_generator()
    p, ok = gen.electrical_power(3000 * RPM, -150.0)
    assert ok and p < 0
    assert -p / (3000 * RPM * 150.0) == pytest.approx(float(gen.efficiency(3000 * RPM, -150.0)))


def test_loss_model_hand_computation():
    em = ElectricMachine.from_loss_model(
        "m", 200.0, 50e3, 1000.0, k_c=0.05, k_i=1.0, k_w=1e-6, c0=100.0
    )
    w, t = 100.0, 100.0
    loss = 0.05 * 100**2 + 1.0 * 100 + 1e-6 * 100**3 + 100.0
    p, ok = em.electrical_power([w, w, 0.0], [t, -t, 0.0])
    np.testing.assert_allclose(p, [w * t + loss, -w * t + loss, 0.0])
    assert ok.all()
    assert float(em.efficiency(w, t)) == pytest.approx(w * t / (w * t + loss))
    assert float(em.efficiency(w, -t)) == pytest.approx((w * t - loss) / (w * t))


def test_torque_limit_constant_power_and_feasibility():
    lim = TorqueLimit.constant_power(444.0, 105e3, 5000 * RPM)
    base = 105e3 / 444.0
    assert lim.base_speed_radps == pytest.approx(base)
    assert float(lim(0.5 * base)) == pytest.approx(444.0)
    assert float(lim(2 * base)) == pytest.approx(222.0)
    assert float(lim(5001 * RPM)) == 0.0
    assert float(lim(-1.0)) == 0.0
    em = ElectricMachine(
        "m",
        lim,
        LossModel(0.01, 0.0, 0.0, 0.0),
        generator_limit=TorqueLimit.constant_power(300.0, 80e3, 5000 * RPM),
    )
    assert float(em.min_torque(10.0)) == pytest.approx(-300.0)
    _, ok = em.electrical_power(
        [100.0, 100.0, 100.0, 2 * base, 600.0, -5.0], [444.0, 445.0, -301.0, 223.0, 10.0, 1.0]
    )
    assert ok.tolist() == [True, False, False, False, False, False]
    # infeasible points are still evaluated, not clipped
    p, _ = em.electrical_power(100.0, 445.0)
    assert float(p) == pytest.approx(100 * 445 + 0.01 * 445**2)
    assert np.isinf(em.electrical_power_or_inf(100.0, 445.0))


def test_efficiency_table_bilinear_and_symmetric():
    tab = EfficiencyTable([0.0, 100.0], [0.0, 100.0], [[0.5, 0.7], [0.7, 0.9]])
    assert float(tab.efficiency(50.0, 50.0)) == pytest.approx(0.7)
    assert float(tab.efficiency(25.0, 100.0)) == pytest.approx(0.75)
    assert float(tab.efficiency(50.0, -50.0)) == pytest.approx(0.7)  # symmetric
    assert float(tab.efficiency(500.0, 500.0)) == pytest.approx(0.9)  # clamped at the edge
    p = tab.electrical_power([50.0, 50.0], [50.0, -50.0])
    np.testing.assert_allclose(p, [2500 / 0.7, -2500 * 0.7])


def test_fastsim_curve_of_the_spark_record():
    rec = load_vehicle_record("spark_ev_fastsim")
    eff = fastsim_motor_efficiency_curve(rec["mc_max_kw"])
    # 105 kW >= 75 kW: the large baseline curve shifted to a 0.95 peak
    np.testing.assert_allclose(eff, FASTSIM_LARGE_BASELINE_EFF + 0.01, atol=1e-12)
    np.testing.assert_allclose(eff, rec["_derived"]["mc_eff_array"], atol=1e-9)
    # proportional rescaling with a new peak (FASTSim mc_peak_eff setter)
    np.testing.assert_allclose(
        fastsim_motor_efficiency_curve(105, peak_efficiency=0.9), eff * 0.9 / 0.95
    )
    # small motors blend towards the small baseline curve
    small = fastsim_motor_efficiency_curve(7.5)
    assert small[0] == pytest.approx(0.12)


@pytest.mark.parametrize("lookup", ["linear", "fastsim"])
def test_fastsim_motor_reproduces_curve_points(lookup):
    em = ElectricMachine.from_fastsim_row(lookup=lookup)
    rec = load_vehicle_record("spark_ev_fastsim")
    curve = np.asarray(rec["_derived"]["mc_eff_array"])
    p_rated = rec["mc_max_kw"] * 1000.0
    w = 400.0
    p_out = FASTSIM_MC_PWR_OUT_PERC[1:] * p_rated * (1 + 1e-9)  # just above each breakpoint
    p_out[-1] = p_rated
    p_elec, _ = em.electrical_power(w, p_out / w)
    np.testing.assert_allclose(p_out / p_elec, curve[1:], rtol=1e-7)


def _fastsim_scalar_reference(model: PowerFractionEfficiency, p_kw: float) -> float:
    """Literal transcription of fastsim/simdrive.py 2.1.5, lines 1431-1457 (kW)."""
    kw_in, kw_out, full = model.kw_in_array, model.kw_out_array, model.full_eff_array
    mc_max_kw = model.max_kw
    if p_kw == 0:
        return 0.0
    if p_kw < 0:
        if p_kw * -1 == max(kw_in):
            return p_kw * full[-1]
        return p_kw * full[max(1, np.argmax(kw_in > min(max(kw_in) - 0.01, p_kw * -1)) - 1)]
    if mc_max_kw == p_kw:
        return p_kw / full[-1]
    return p_kw / full[max(1, np.argmax(kw_out > min(mc_max_kw - 0.01, p_kw)) - 1)]


def test_fastsim_lookup_matches_simdrive_transcription():
    em = ElectricMachine.from_fastsim_row()
    model = em.efficiency_model
    rng = np.random.default_rng(7)
    p_kw = np.r_[
        rng.uniform(-120, 120, 400),
        0.0,
        105.0,
        -105.0,
        0.3,
        -0.3,
        104.995,
        -model.kw_in_array.max(),
    ]
    w = 300.0
    p_elec, _ = em.electrical_power(w, p_kw * 1000.0 / w)
    expected = np.array([_fastsim_scalar_reference(model, float(p)) for p in p_kw]) * 1000.0
    np.testing.assert_allclose(p_elec, expected, rtol=1e-12, atol=1e-9)
    assert model.full_eff_array.size == 101
    assert model.kw_in_array.max() == pytest.approx(112.903225806, rel=1e-9)


def test_fastsim_motor_envelope_from_thesis():
    em = ElectricMachine.from_fastsim_row()
    assert float(em.max_torque(1000 * RPM)) == pytest.approx(444.0)
    assert float(em.max_torque(4000 * RPM) * 4000 * RPM) == pytest.approx(105e3)
    assert em.max_speed_radps == pytest.approx(5000 * RPM)
    assert em.name == "2016 CHEVROLET Spark EV"


def test_apu_generator_peak_and_envelope():
    gen = apu_generator()
    w = np.linspace(1.0, gen.max_speed_radps, 1200)[:, None]
    t = np.linspace(0.0, 1.0, 1201)[None, :] * gen.max_torque(w)
    eta = gen.efficiency(w, -t)
    assert eta.max() == pytest.approx(0.95, abs=5e-4)
    k = np.unravel_index(np.argmax(eta), eta.shape)
    assert 3500 < w[k[0], 0] / RPM < 6000
    assert float(gen.max_torque(1000 * RPM)) == pytest.approx(325.0)
    assert float(gen.max_torque(6000 * RPM) * 6000 * RPM) == pytest.approx(70e3)
    # low speed / high torque and light load are clearly less efficient (Fig. 5.4 shape)
    assert float(gen.efficiency(500 * RPM, -325.0)) < 0.85
    assert float(gen.efficiency(8000 * RPM, -10.0)) < 0.75
    assert APU_GENERATOR_LOSSES["k_c"] > 0


# ------------------------------------------------------------------------------------------
# engine
# ------------------------------------------------------------------------------------------
def test_torque_from_bmep_by_hand():
    # 10 bar in 4 x 0.25 L, four-stroke: work per cycle 1000 J over 2 revolutions
    assert float(torque_from_bmep(10.0, 4, 0.25e-3, 2)) == pytest.approx(1000.0 / (4 * math.pi))
    assert float(torque_from_bmep(10.0, 4, 0.25e-3, 2)) == pytest.approx(79.5774715, rel=1e-9)
    assert float(bmep_from_torque(112.0, 4, 0.25e-3)) == pytest.approx(14.074, rel=1e-4)
    assert float(torque_from_bmep(10.0, 1, 0.5e-3, 1)) == pytest.approx(500.0 / (2 * math.pi))


def test_efficiency_bsfc_identity():
    assert float(efficiency_from_bsfc(250.0, 43e6)) == pytest.approx(3.6e9 / (250 * 43e6))
    # thesis Eq. 5.2 with Q_LHV = 0.013 kWh/g: eta = 1 / (BSFC * Q_LHV)
    assert float(efficiency_from_bsfc(250.0, Q_LHV_THESIS_J_PER_KG)) == pytest.approx(
        1.0 / (250.0 * 0.013)
    )
    assert Q_LHV_THESIS_J_PER_KG == pytest.approx(46.8e6)
    b = np.array([200.0, 250.0, 400.0])
    np.testing.assert_allclose(bsfc_from_efficiency(efficiency_from_bsfc(b)), b)
    assert np.isinf(bsfc_from_efficiency(0.0))


def test_engine_efficiency_bsfc_and_fuel_rate_consistent():
    eng = apu_engine()
    w = np.linspace(1000, 4500, 15)[:, None] * RPM
    t = np.linspace(5, 85, 12)[None, :]
    m, ok = eng.fuel_rate(w, t)
    assert ok.all()
    bsfc = eng.bsfc(w, t)
    np.testing.assert_allclose(m, bsfc * t * w / 3.6e6, rtol=1e-10)  # Eq. 5.3
    np.testing.assert_allclose(
        eng.efficiency(w, t) * bsfc * eng.q_lhv_j_per_kg, 3.6e9, rtol=1e-10
    )  # Eq. 5.2


def test_apu_engine_bsfc_minimum_and_shape():
    eng = apu_engine()
    w = np.linspace(eng.idle_speed_radps, eng.max_speed_radps, 141)[:, None]
    t = np.linspace(0.0, 1.0, 201)[None, :] * eng.max_torque(w)
    bsfc = eng.bsfc(w, t)
    k = np.unravel_index(np.argmin(bsfc), bsfc.shape)
    assert 235.0 <= bsfc.min() <= 260.0
    assert 0.33 <= eng.efficiency(w, t).max() <= 0.36
    assert 2000 <= w[k[0], 0] / RPM <= 3000
    assert t[k] >= 0.6 * eng.max_torque(w[k[0], 0])  # high load
    # BSFC rises steeply at low load
    w0 = 2500 * RPM
    assert float(eng.bsfc(w0, 10.0)) > 1.8 * bsfc.min()
    assert float(eng.max_torque(2500 * RPM)) == pytest.approx(112.0)
    # the thesis LHV changes BSFC, not efficiency
    eng_t = apu_engine(Q_LHV_THESIS_J_PER_KG)
    assert float(eng_t.efficiency(w0, 80.0)) == pytest.approx(float(eng.efficiency(w0, 80.0)))
    assert float(eng_t.bsfc(w0, 80.0)) < float(eng.bsfc(w0, 80.0))


def test_engine_off_and_envelope():
    eng = apu_engine()
    m, ok = eng.fuel_rate(
        [0.0, 500 * RPM, 500 * RPM, 1500 * RPM, 1500 * RPM, 1500 * RPM, 5000 * RPM],
        [0.0, 0.0, 20.0, 0.0, -5.0, 120.0, 10.0],
    )
    assert ok.tolist() == [True, False, False, True, False, False, False]
    assert m[0] == 0.0  # off: no fuel
    assert m[3] > 0.0  # running at zero torque burns idle fuel
    assert np.all(np.isfinite(m))
    assert float(eng.max_torque(999 * RPM)) == 0.0  # no torque below idle
    assert float(eng.max_torque(1000 * RPM)) > 0.0
    inf = eng.fuel_rate_or_inf([500 * RPM, 1500 * RPM], [20.0, 50.0])
    assert np.isinf(inf[0]) and np.isfinite(inf[1])


def test_optimal_operating_line_is_the_argmax_within_limits():
    eng = apu_engine()
    line = eng.optimal_operating_line(np.linspace(1000, 4500, 15) * RPM, n_torque=801)
    t_max = eng.max_torque(line.speed_radps)
    assert np.all(line.torque_nm >= 0) and np.all(line.torque_nm <= t_max + 1e-9)
    fine = np.linspace(0.0, 1.0, 8001)[None, :] * t_max[:, None]
    eta_fine = eng.efficiency(line.speed_radps[:, None], fine)
    best_fine = eta_fine.max(axis=1)
    assert np.all(line.efficiency <= best_fine + 1e-12)
    np.testing.assert_allclose(line.efficiency, best_fine, atol=2e-5)
    np.testing.assert_allclose(
        line.torque_nm, fine[np.arange(15), eta_fine.argmax(axis=1)], atol=0.5
    )
    np.testing.assert_allclose(line.power_w, line.speed_radps * line.torque_nm)


def test_best_torque_for_power():
    eng = apu_engine()
    powers = np.array([0.0, 10e3, 25e3, 40e3, 60e3, -1e3])
    w, t, eta, ok = eng.best_torque_for_power(powers)
    assert ok.tolist() == [True, True, True, True, False, False]
    assert (w[0], t[0], eta[0]) == (0.0, 0.0, 0.0)
    np.testing.assert_allclose(w[1:4] * t[1:4], powers[1:4], rtol=1e-9)
    for p, e in zip(powers[1:4], eta[1:4], strict=True):
        ws = np.linspace(eng.idle_speed_radps, eng.max_speed_radps, 300)
        ts = p / ws
        okk = ts <= eng.max_torque(ws)
        assert e >= eng.efficiency(ws[okk], ts[okk]).max() - 1e-3
    assert eta[1] > 0.3


def test_engine_from_bsfc_map_with_bmep_axis():
    speed_rpm = [1000.0, 3000.0]
    bmep = [1.0, 10.0]
    bsfc = [[500.0, 260.0], [520.0, 250.0]]
    eng = Engine.from_bsfc_map(
        "tab",
        speed_rpm,
        bsfc,
        bmep_bar=bmep,
        max_torque_speed_rpm=[1000, 3000],
        max_torque_nm=[90, 90],
        idle_speed_rpm=1000,
        max_speed_rpm=3000,
        n_cyl=4,
        v_cyl_m3=0.25e-3,
    )
    t10 = float(torque_from_bmep(10.0, 4, 0.25e-3))
    assert float(eng.bsfc(1000 * RPM, t10)) == pytest.approx(260.0)
    assert float(eng.bsfc(2000 * RPM, t10)) == pytest.approx(255.0)
    m, ok = eng.fuel_rate(2000 * RPM, t10)
    assert ok and float(m) == pytest.approx(255.0 * t10 * 2000 * RPM / 3.6e6)
    with pytest.raises(ParameterError, match="exactly one of torque_nm or bmep_bar"):
        Engine.from_bsfc_map(
            "tab",
            speed_rpm,
            bsfc,
            max_torque_speed_rpm=[1000, 3000],
            max_torque_nm=[90, 90],
            idle_speed_rpm=1000,
            max_speed_rpm=3000,
            n_cyl=4,
            v_cyl_m3=0.25e-3,
        )


# ------------------------------------------------------------------------------------------
# battery
# ------------------------------------------------------------------------------------------
def test_spark_battery_figures():
    b = spark_ev_battery()
    assert (b.n_series, b.n_parallel) == (96, 2)
    assert b.capacity_ah == 60.0
    assert b.nominal_voltage_v == pytest.approx(355.2, rel=0.01)
    assert spark_ev_battery(52.0).energy_wh(0, 1) / 1000 == pytest.approx(18.4, rel=0.02)
    assert b.energy_wh(0, 1) / 1000 == pytest.approx(21.0, rel=0.03)  # FASTSim ess_max_kwh
    assert b.mass_kg == 215.0
    assert b.coulombic_efficiency == 0.95
    np.testing.assert_allclose(b.ocv(NMC_OCV_SOC), 96 * NMC_OCV_V)
    # round-trip efficiency 0.97 at 52 A (1C rated) and SOC 0.5 (FASTSim ess_round_trip_eff)
    v = float(b.ocv(0.5))
    rd, rc = float(b.r_discharge(0.5)), float(b.r_charge(0.5))
    assert (v - rd * 52) / (v + rc * 52) == pytest.approx(0.97, rel=1e-9)
    assert float(b.max_discharge_power(0.5)) == pytest.approx(115e3)


def test_battery_current_solves_the_power_equation():
    b = spark_ev_battery()
    soc = np.linspace(0.2, 0.8, 7)[:, None]
    p = np.linspace(-30e3, 80e3, 12)[None, :]
    i, ok = b.current(soc, p)
    assert ok.all()
    np.testing.assert_allclose(
        b.terminal_voltage(soc, i) * i, np.broadcast_to(p, i.shape), rtol=1e-9, atol=1e-6
    )
    assert np.all(np.sign(i) == np.sign(np.broadcast_to(p, i.shape)))
    # the smaller root: the current is below the maximum-power current OCV / 2R
    assert np.all(i < b.ocv(soc) / (2 * b.r_discharge(soc)))


def test_battery_energy_conservation_and_soc_direction():
    b = spark_ev_battery()
    soc = np.linspace(0.1, 0.8, 8)
    dt = 1.0
    s_dis, i_dis, ok_d = b.step(soc, 30e3, dt)
    s_chg, i_chg, ok_c = b.step(soc, -30e3, dt)
    assert ok_d.all() and ok_c.all()
    assert np.all(s_dis < soc) and np.all(s_chg > soc)
    chem_out = b.ocv(soc) * i_dis * dt  # chemical energy released
    assert np.all(30e3 * dt <= chem_out)  # terminal <= chemical on discharge
    chem_in = b.ocv(soc) * (-i_chg) * dt
    assert np.all(chem_in <= 30e3 * dt)  # chemical <= terminal on charge
    # Coulomb counting by hand
    np.testing.assert_allclose(s_dis, soc - i_dis * dt / (3600 * 60.0))
    np.testing.assert_allclose(s_chg, soc - 0.95 * i_chg * dt / (3600 * 60.0))


def test_round_trip_loses_charge_with_coulombic_efficiency():
    b = Battery("flat", 50.0, [0.0, 1.0], [360.0, 360.0], 0.0, 0.0, coulombic_efficiency=0.95)
    soc0 = 0.5
    s1, i1, _ = b.step(soc0, 36e3, 100.0)  # 100 A for 100 s
    s2, i2, _ = b.step(s1, -36e3, 100.0)  # back in at 100 A
    assert float(i1) == pytest.approx(100.0) and float(i2) == pytest.approx(-100.0)
    assert float(s2) == pytest.approx(soc0 - (1 - 0.95) * 100 * 100 / (3600 * 50.0))
    assert float(s2) < soc0


def test_battery_infeasible_points_flagged():
    b = Battery(
        "demo",
        10.0,
        [0.0, 1.0],
        [300.0, 400.0],
        0.1,
        0.1,
        soc_min=0.1,
        soc_max=0.9,
        max_discharge_power_w=200e3,
    )
    p_max = 350.0**2 / (4 * 0.1)  # 306 kW at SOC 0.5
    i, ok = b.current(0.5, [0.9 * 200e3, 1.1 * 200e3, 1.01 * p_max])
    assert ok.tolist() == [True, False, False]
    assert np.all(np.isfinite(i))
    assert i[2] == pytest.approx(350.0 / 0.2)  # max-power-point current returned
    _, _, ok = b.step([0.5, 0.1005, 0.8995], [1e3, 30e3, -30e3], 60.0)
    assert ok.tolist() == [True, False, False]  # leaves the SOC window
    spark = spark_ev_battery()
    _, ok = spark.current(0.5, [120e3, -120e3])  # FASTSim 115 kW limit
    assert not ok.any()
    _, ok = spark.current(0.97, -40e3)  # would exceed 4.15 V per cell
    assert not ok


def test_battery_from_cells_scaling():
    b = Battery.from_cells(
        "p",
        10,
        3,
        5.0,
        [0.0, 1.0],
        [3.0, 4.0],
        0.03,
        0.02,
        cell_v_min=2.5,
        cell_v_max=4.2,
        cell_max_discharge_current_a=20.0,
    )
    assert b.capacity_ah == 15.0
    assert float(b.ocv(1.0)) == 40.0
    assert float(b.r_discharge(0.5)) == pytest.approx(0.1)
    assert float(b.r_charge(0.5)) == pytest.approx(10 / 3 * 0.02)
    assert (b.v_min, b.v_max, b.max_discharge_current_a) == (25.0, 42.0, 60.0)


# ------------------------------------------------------------------------------------------
# blending, auxiliaries
# ------------------------------------------------------------------------------------------
def test_blending_zero_at_standstill_and_full_at_speed():
    bb = BrakeBlending.ramp(1.5, 5.0)
    np.testing.assert_allclose(
        bb.factor([0.0, 1.0, 1.5, 3.25, 5.0, 30.0]), [0.0, 0.0, 0.0, 0.5, 1.0, 1.0]
    )
    fs = BrakeBlending.fastsim()
    assert float(fs.factor(0.0)) == 0.0
    mph = 0.44704
    assert float(fs.factor(10 * mph)) == pytest.approx(
        0.98 / (1 + 500 * math.exp(-0.99 * 11)), rel=1e-3
    )
    assert float(fs.factor(30.0)) == pytest.approx(0.98, rel=1e-6)


def test_blending_split_respects_generating_limit():
    bb = BrakeBlending.ramp(1.0, 4.0)
    regen, friction = bb.split(
        [0.0, 2.5, 10.0, 10.0, 10.0], [-500.0, -500.0, -500.0, -2000.0, 300.0], -1200.0
    )
    np.testing.assert_allclose(regen, [0.0, -250.0, -500.0, -1200.0, 0.0])
    np.testing.assert_allclose(friction, [-500.0, -250.0, 0.0, -800.0, 0.0])


def test_auxiliary_load():
    aux = AuxiliaryLoad(250.0)
    np.testing.assert_allclose(aux.power(np.zeros(4)), 250.0)
    assert AuxiliaryLoad().power_w == 0.0


# ------------------------------------------------------------------------------------------
# FASTSim data
# ------------------------------------------------------------------------------------------
def test_spark_ev_fastsim_record():
    rec = load_vehicle_record()
    assert "FASTSim_py_veh_db.csv" in rec["_source"]
    assert "2016 CHEVROLET Spark EV" in rec["_source"]
    assert rec["Scenario name"] == "2016 CHEVROLET Spark EV"
    assert rec["veh_pt_type"] == "BEV"
    assert (rec["mc_max_kw"], rec["ess_max_kwh"], rec["ess_max_kw"]) == (105, 21, 115)
    assert rec["ess_round_trip_eff"] == 0.97
    assert rec["drag_coef"] == 0.33 and rec["frontal_area_m2"] == 2.357
    assert rec["mc_pwr_out_perc"] == pytest.approx(FASTSIM_MC_PWR_OUT_PERC.tolist())
    assert rec["_derived"]["veh_kg"] == pytest.approx(
        136 + 647.505 + 1.4 * (114 + 21 * 8 + 75 + 21.6 + 0.833 * 105)
    )


# ------------------------------------------------------------------------------------------
# error paths
# ------------------------------------------------------------------------------------------
def test_component_errors():
    with pytest.raises(
        ParameterError,
        match=r"battery 'spark_ev': capacity_ah must be > 0, "
        r"got -52",
    ):
        spark_ev_battery(-52)
    with pytest.raises(ParameterError, match="coulombic_efficiency must be in"):
        Battery("b", 10, [0, 1], [3, 4], 0.1, 0.1, coulombic_efficiency=1.2)
    with pytest.raises(ParameterError, match="soc_points must be strictly increasing"):
        Battery("b", 10, [0, 0.5, 0.5], [3, 3.5, 4], 0.1, 0.1)
    with pytest.raises(ParameterError, match="dt_s must be > 0"):
        spark_ev_battery().step(0.5, 1e3, 0.0)
    with pytest.raises(ParameterError, match=r"efficiency values must be in \(0, 1\]"):
        EfficiencyTable([0, 1], [0, 1], [[0.0, 0.9], [0.9, 0.9]])
    with pytest.raises(ParameterError, match="unknown lookup 'fastsm'.*did you mean 'fastsim'"):
        ElectricMachine.from_fastsim_row(lookup="fastsm")
    with pytest.raises(ParameterError, match="no vehicle record 'spark'"):
        load_vehicle_record("spark")
    with pytest.raises(ParameterError, match="k_c must be >= 0"):
        LossModel(-1, 0, 0, 0)
    with pytest.raises(ParameterError, match="max_speed_radps must exceed idle_speed_radps"):
        Engine(
            "e",
            object.__new__(type("F", (), {"fuel_rate_g_per_s": lambda *a: 0})),
            [100, 400],
            [80, 80],
            400.0,
            300.0,
            4,
            0.25e-3,
        )
    with pytest.raises(ParameterError, match="fraction must be 0 at standstill"):
        BrakeBlending([0.0, 5.0], [0.1, 1.0])
    with pytest.raises(ParameterError, match="power_w must be >= 0"):
        AuxiliaryLoad(-5)
    with pytest.raises(ParameterError, match="motor_limit must be a TorqueLimit"):
        ElectricMachine("m", 300.0, LossModel(0, 0, 0, 0))


def test_fastsim_motor_names_importable_from_electric_machine():
    from drivelines.components import electric_machine, fastsim_motor

    for name in fastsim_motor.__all__:
        assert getattr(electric_machine, name) is getattr(fastsim_motor, name), name
