"""Every consumer of the battery step, the APU rules and the strategy costs gives the numbers of
the one implementation (drivelines.components.battery_step / apu_rules, ems.strategies.costs).

Random inputs cover the limit cases: no real current (discharge above OCV^2 / 4R), the current
and power limits both ways, the voltage floor and ceiling, the SOC window ends and the
regeneration spill above the SOC ceiling (each case is asserted to occur in the sample).
"""

from __future__ import annotations

import numpy as np
import pytest

from drivelines.components import apu_rules, battery_step
from drivelines.components.battery import Battery, spark_ev_battery
from drivelines.sim.simulate import backward, recharge_energy_wh
from drivelines.vehicle.vehicle import get_vehicle
from ems.strategies import costs
from ems.strategies.loop import PlannedStrategy, simulate, spilled_regen_j
from ems.strategies.problem import EnergyProblem

numba = pytest.importorskip("numba")
from ems.strategies import _fast_loop  # noqa: E402  (needs numba; registers the shared functions)

njit = numba.njit


@njit
def _current_compiled(soc, ocv, r_dis, r_chg, p, lim):
    n = p.size
    i_out, ok_out = np.empty(n), np.empty(n, dtype=np.bool_)
    for k in range(n):
        i_out[k], ok_out[k] = battery_step.current(soc[k], ocv[k], r_dis[k], r_chg[k], p[k], lim)
    return i_out, ok_out


@njit
def _ecms_compiled(f, dt, p, soc, tgt, half, s_chg, s_dis, q, starting, pen):
    out = np.empty(f.size)
    for k in range(f.size):
        out[k] = costs.ecms_cost(
            f[k], dt, p[k], soc[k], tgt, half, s_chg, s_dis, q, starting[k], pen
        )
    return out


@njit
def _recms_compiled(f, dt, soc_next, regen, tgt, e_soc, r_chg, r_dis, q, soc):
    out = np.empty(f.size)
    for k in range(f.size):
        out[k] = costs.recms_cost(
            f[k], dt, soc_next[k], regen[k], tgt, e_soc, r_chg, r_dis, q, soc[k]
        )
    return out


@njit
def _thermostat_compiled(cand, on, soc, soc_on, soc_off, boost, full, best):
    out = np.empty(cand.size)
    state = np.empty(cand.size, dtype=np.bool_)
    for k in range(cand.size):
        state[k] = costs.thermostat_on(on[k], soc[k], soc_on, soc_off)
        out[k] = costs.thermostat_cost(cand[k], state[k], soc[k], boost, full, best)
    return state, out


@njit
def _apu_compiled(index, command, shift, idle, n, dt, fuel, power, kinetic, start_fuel):
    m = index.size
    f_out, n_out = np.empty(m, dtype=np.int64), np.empty(m, dtype=np.int64)
    fu, pw, st = np.empty(m), np.empty(m), np.empty(m, dtype=np.bool_)
    for k in range(m):
        f_out[k] = apu_rules.follow(index[k], command[k], idle)
        n_out[k] = apu_rules.next_index(index[k], shift[k], idle, n)
        fu[k], pw[k], st[k] = apu_rules.stage(
            index[k], f_out[k], dt, fuel, power, kinetic, start_fuel
        )
    return f_out, n_out, fu, pw, st


RNG = np.random.default_rng(20261215)


def _tight_battery() -> Battery:
    """A pack whose limits are all reachable with moderate powers."""
    return Battery(
        "tight",
        20.0,
        [0.0, 0.5, 1.0],
        [300.0, 360.0, 400.0],
        [0.3, 0.2, 0.25],
        [0.35, 0.25, 0.3],
        coulombic_efficiency=0.95,
        soc_min=0.1,
        soc_max=0.9,
        max_discharge_current_a=250.0,
        max_charge_current_a=150.0,
        max_discharge_power_w=80e3,
        max_charge_power_w=40e3,
        v_min=290.0,
        v_max=405.0,
    )


def _samples(n: int = 4000):
    soc = RNG.uniform(-0.05, 1.05, n)
    soc[:6] = [0.0, 1.0, 0.1, 0.9, 0.5, 0.5]
    p = RNG.uniform(-120e3, 200e3, n)
    p[6:12] = [0.0, 1e9, -1e9, np.inf, -np.inf, np.nan]
    return soc, p


def _scalar_current(bat, soc, p):
    lim = bat.kernel_limits()
    out = [
        battery_step.current(
            s, float(bat.ocv(s)), float(bat.r_discharge(s)), float(bat.r_charge(s)), q, lim
        )
        for s, q in zip(soc, p, strict=True)
    ]
    return np.array([o[0] for o in out]), np.array([o[1] for o in out])


@pytest.mark.parametrize("make", [_tight_battery, spark_ev_battery])
# the samples hold p = ±inf and NaN on purpose: their 0/0 and inf/inf are masked to infeasible
@pytest.mark.filterwarnings("ignore:invalid value encountered in .*divide:RuntimeWarning")
def test_battery_current_is_the_kernel_and_covers_the_limits(make):
    bat = make()
    soc, p = _samples()
    i, ok = bat.current(soc, p)
    i_ref, ok_ref = _scalar_current(bat, soc, p)
    np.testing.assert_array_equal(i, i_ref)
    np.testing.assert_array_equal(ok, ok_ref)
    # the compiled form of the same function (what the strategy loop and the DP inline)
    i_c, ok_c = _current_compiled(
        soc, bat.ocv(soc), bat.r_discharge(soc), bat.r_charge(soc), p, bat.kernel_limits()
    )
    np.testing.assert_array_equal(i_c, i)
    np.testing.assert_array_equal(ok_c, ok)
    assert np.all(np.isfinite(i))
    if bat.name == "tight":
        ocv, r = bat.ocv(soc), np.where(p >= 0, bat.r_discharge(soc), bat.r_charge(soc))
        v = ocv - r * i
        cases = {
            "no real root": ocv**2 - 4 * r * p < 0,
            "discharge current": i > bat.max_discharge_current_a,
            "charge current": -i > bat.max_charge_current_a,
            "charge power": -p > bat.max_charge_power_w,
            "voltage floor": (v < bat.v_min) & (i < bat.max_discharge_current_a),
            "voltage ceiling": v > bat.v_max,
            "feasible": ok,
        }
        for name, mask in cases.items():
            assert mask.sum() > 10, name
            if name != "feasible":
                assert not ok[mask].any(), name
    # the scalar and broadcast forms agree (a DP grid: SOC column x power row)
    i2, ok2 = bat.current(soc[:50, None], p[None, :40])
    np.testing.assert_array_equal(
        i2, bat.current(np.repeat(soc[:50, None], 40, 1), np.repeat(p[None, :40], 50, 0))[0]
    )
    assert i2.shape == ok2.shape == (50, 40)


def test_soc_rate_and_step_use_the_kernel():
    bat = _tight_battery()
    i = RNG.uniform(-300, 300, 500)
    rate = bat.soc_derivative(i)
    np.testing.assert_array_equal(rate, [battery_step.soc_rate(x, 0.95, 20.0) for x in i])
    soc_next, cur, ok = bat.step(np.full(500, 0.5), RNG.uniform(-50e3, 70e3, 500), 1.0)
    np.testing.assert_array_equal(soc_next, 0.5 + bat.soc_derivative(cur) * 1.0)


def _advance_ref(bat, soc, p_apu, demand, dt, soc_min, soc_max, soc_ceiling):
    lim = bat.kernel_limits()
    return np.array(
        [
            battery_step.advance(
                s,
                float(bat.ocv(s)),
                float(bat.r_discharge(s)),
                float(bat.r_charge(s)),
                pa,
                d,
                t,
                lim,
                bat.coulombic_efficiency,
                bat.capacity_ah,
                soc_min,
                soc_max,
                soc_ceiling,
            )
            for s, pa, d, t in zip(soc, p_apu, demand, dt, strict=True)
        ],
        dtype=float,
    )


def test_ems_advance_compiled_and_dp_consumers_agree():
    bat = _tight_battery()
    n = 3000
    soc_min, soc_max, ceil = 0.3, 0.6, 0.65
    # SOCs packed near the window ends so the floor, the CS level and the ceiling all bind
    soc = np.concatenate(
        [
            RNG.uniform(0.29, 0.31, n // 4),
            RNG.uniform(0.59, 0.61, n // 4),
            RNG.uniform(0.64, 0.66, n // 4),
            RNG.uniform(0.2, 0.7, n - 3 * (n // 4)),
        ]
    )
    p_apu = RNG.choice([-2e3, 0.0, 15e3, 30e3], n)
    demand = RNG.uniform(-60e3, 90e3, n)
    dt = RNG.choice([0.1, 1.0, 60.0, 600.0], n)
    ref = _advance_ref(bat, soc, p_apu, demand, dt, soc_min, soc_max, ceil)
    got = bat.advance(soc, p_apu, demand, dt, soc_min, soc_max, ceil)
    for a, b in zip(got, ref.T, strict=True):
        np.testing.assert_array_equal(a, b)
    soc_next, p_batt, ok, spill = got
    assert (spill > 0).sum() > 10 and ok[spill > 0].any()  # regeneration spilled
    assert np.all(soc_next[spill > 0] == np.maximum(ceil, soc[spill > 0]))  # at the ceiling
    assert ((soc_next < soc_min) & ~ok).sum() > 10  # the floor binds
    # regeneration above the CS level is fine; the engine charging above it is not
    regen_above = (soc_next > soc_max) & (p_apu <= 0) & (spill == 0)
    assert ok[regen_above].any()
    engine_above = (soc_next > soc_max) & (p_apu > 0) & (p_batt < 0)
    assert engine_above.sum() > 10 and not ok[engine_above].any()
    # the compiled strategy loop's step (tables read by its own interpolation)
    b_soc, b_ocv, b_rdis, b_rchg, lim, eta_c, cap = _fast_loop.battery_arrays(bat)
    fast = np.array(
        [
            _fast_loop._advance(
                s, pa, d, t, b_soc, b_ocv, b_rdis, b_rchg, lim, eta_c, cap, soc_min, soc_max, ceil
            )
            for s, pa, d, t in zip(soc, p_apu, demand, dt, strict=True)
        ],
        dtype=float,
    )
    np.testing.assert_allclose(fast[:, 0], ref[:, 0], rtol=1e-12, atol=0)
    np.testing.assert_array_equal(fast[:, 1], ref[:, 1])
    np.testing.assert_array_equal(fast[:, 2].astype(bool), ref[:, 2].astype(bool))
    # the DP stage model on a SOC grid, both kernels
    grid = np.linspace(soc_min, ceil, 400)
    powers = np.array([-2e3, 0.0, 15e3, 30e3])
    tables = (bat.ocv(grid), bat.r_discharge(grid), bat.r_charge(grid))
    for d, t in ((5e3, 1.0), (-60e3, 1.0), (85e3, 30.0), (-30e3, 60.0)):
        sn_grid, ok_grid = _fast_loop.advance_grid(
            grid, *tables, powers, d, t, lim, eta_c, cap, soc_min, soc_max, ceil
        )
        sn_np, _, ok_np, _ = bat.advance(
            grid[:, None], powers[None, :], d, t, soc_min, soc_max, ceil
        )
        np.testing.assert_array_equal(sn_grid, sn_np)
        np.testing.assert_array_equal(ok_grid, ok_np)
        which = np.array([[0, 1, 2], [1, 2, 3]], dtype=np.int64)
        tr = _fast_loop.advance_transitions(
            grid, *tables, powers, which, d, t, lim, eta_c, cap, soc_min, soc_max, ceil
        )
        expect = np.where(ok_np, sn_np, np.nan).T[which]
        np.testing.assert_array_equal(tr, expect)


@pytest.fixture(scope="module")
def bevx_udds():
    return EnergyProblem(get_vehicle("bevx"), "udds")


def test_problem_spill_and_backward_soc_use_the_step(bevx_udds):
    pr = bevx_udds
    bat = pr.vehicle.battery
    k = 200
    soc = np.linspace(pr.soc_min - 0.002, pr.soc_max + 0.002, 57)[:, None]
    p_apu = pr.apu.power_w[None, :]
    soc_next, p_batt, ok, spilled = pr.advance(k, soc, p_apu)
    s, pa = np.broadcast_arrays(soc, p_apu)
    ref = _advance_ref(
        bat,
        s.ravel(),
        pa.ravel(),
        np.full(s.size, pr.demand_w[k]),
        np.full(s.size, pr.dt_s[k]),
        pr.soc_min,
        pr.soc_max,
        pr.soc_ceiling,
    )
    np.testing.assert_array_equal(soc_next.ravel(), ref[:, 0])
    np.testing.assert_array_equal(ok.ravel(), ref[:, 2].astype(bool))
    np.testing.assert_array_equal(spilled.ravel(), ref[:, 3] * pr.battery_energy_per_soc_j)
    # the spill of a run: one replayed step per sample
    res = simulate(pr, PlannedStrategy("off", np.zeros(pr.n_steps + 1, dtype=np.intp)))
    steps = _advance_ref(
        bat,
        res.soc[:-1],
        res.apu_power_w,
        pr.demand_w - res.shortfall_w,  # the demand the plant delivered (its safety layer)
        pr.dt_s,
        pr.soc_min,
        pr.soc_max,
        pr.soc_ceiling,
    )
    assert spilled_regen_j(pr, res) == pytest.approx(
        float(np.sum(steps[:, 3] * pr.battery_energy_per_soc_j)), rel=1e-12, abs=1e-9
    )
    np.testing.assert_allclose(res.soc[1:], steps[:, 0], rtol=0, atol=1e-12)
    # backward simulation: its SOC passes (fixed point over the whole run) replayed with the
    # kernel give its current and SOC exactly
    from drivelines.sim.simulate import _SOC_PASSES

    bw = backward(pr.vehicle, pr.cycle, soc_initial=0.5, strict=False)
    p = bw["battery_power_w"]
    dt0 = np.concatenate(([0.0], np.diff(bw["time_s"])))
    soc_start = np.full(p.shape, 0.5)
    for _ in range(_SOC_PASSES):
        i_ref, _ = _scalar_current(bat, soc_start, p)
        rate = np.array(
            [battery_step.soc_rate(x, bat.coulombic_efficiency, bat.capacity_ah) for x in i_ref]
        )
        soc_ref = 0.5 + np.cumsum(rate * dt0)
        soc_start = np.concatenate(([0.5], soc_ref[:-1]))
    np.testing.assert_array_equal(bw["battery_current_a"], i_ref)
    np.testing.assert_array_equal(bw["soc"], soc_ref)


def test_recharge_energy_is_the_step_at_charging_power():
    v = get_vehicle("spark_ev")
    bat = v.battery
    s = np.linspace(0.2, 0.9, 401)
    p_dc = v.charge_power_w * v.charger_eff
    i = np.array(
        [
            battery_step.current(
                x,
                float(bat.ocv(x)),
                float(bat.r_discharge(x)),
                float(bat.r_charge(x)),
                -p_dc,
                bat.kernel_limits(),
            )[0]
            for x in s
        ]
    )
    assert np.all(i < 0)
    v_term = bat.ocv(s) - bat.r_charge(s) * i
    wh = bat.capacity_ah * np.trapezoid(v_term, s) / bat.coulombic_efficiency
    assert recharge_energy_wh(v, 0.2, 0.9) == pytest.approx(wh, rel=1e-12)
    assert recharge_energy_wh(v, 0.9, 0.2) == pytest.approx(-wh, rel=1e-12)


def test_apu_rules_one_implementation(bevx_udds):
    apu = bevx_udds.apu
    n, idle = apu.speed_rpm.size, apu.idle_index
    index = RNG.integers(0, n, 500)
    command = RNG.integers(0, n, 500)
    shift = RNG.integers(-3, 4, 500)
    follow = apu.follow(index, command)
    # the DP's shift rule is the follow rule of the clipped command
    nxt = apu.next_index(index, shift)
    np.testing.assert_array_equal(nxt, apu.follow(index, np.clip(index + shift, 0, n - 1)))
    dt = 0.5
    fuel, power, start = apu.stage(index, follow, dt)
    # a start: its fuel and the rotor's kinetic energy at idle, per start (not per second)
    assert np.all(fuel[start] == apu.start_fuel_g)
    np.testing.assert_allclose(power[start] * dt, -apu.crank_energy_j, rtol=1e-12)
    assert start.any() and (~start).any()
    compiled = _apu_compiled(
        index,
        command,
        shift,
        idle,
        n,
        dt,
        apu.fuel_g_per_s,
        apu.power_w,
        apu.kinetic_j,
        float(apu.start_fuel_g),
    )
    for a, b in zip(compiled, (follow, nxt, fuel, power, start), strict=True):
        np.testing.assert_array_equal(a, b)
    shifts = np.array([-2, -1, 0, 1, 2])
    cand = apu.command_candidates(index[:, None], shifts[None, :])
    assert cand.shape == (500, 6)
    assert np.all(cand[index == 0][:, 1:4] == [idle, idle + 1, idle + 2])
    assert np.all(cand[:, -1] == 0)
    running = index > 0
    expect = np.clip(index[:, None] + shifts, 0, n - 1)
    np.testing.assert_array_equal(cand[running, :-1], np.where(expect < idle, 0, expect)[running])


def test_strategy_costs_numpy_and_compiled_are_one_function():
    nb, nc = 40, 6
    fuel = RNG.uniform(0, 3, (nb, nc))
    p_batt = RNG.uniform(-40e3, 40e3, (nb, nc))
    soc = RNG.uniform(0.05, 0.065, (nb, 1))
    starting = RNG.random((nb, nc)) < 0.5
    np_cost = costs.ecms_cost(fuel, 1.0, p_batt, soc, 0.06, 0.0075, 0.9, 5.5, 43e3, starting, 1e3)
    flat = np.broadcast_to(soc, (nb, nc)).ravel()
    c_cost = _ecms_compiled(
        fuel.ravel(), 1.0, p_batt.ravel(), flat, 0.06, 0.0075, 0.9, 5.5, 43e3, starting.ravel(), 1e3
    )
    np.testing.assert_array_equal(np_cost.ravel(), c_cost)
    assert (np_cost > 900).any()  # the start penalty applies
    soc_next = RNG.uniform(0.05, 0.065, (nb, nc))
    regen = RNG.uniform(0, 2e-4, (nb, 1))
    soc = RNG.uniform(0.05, 0.065, (nb, 1))
    for dt in (1.0, 0.5):  # Eq. 5.8 as written at 1 s, the per-second form below
        np_cost = costs.recms_cost(fuel, dt, soc_next, regen, 0.06, 1e8, 1.6, 5.0, 43e3, soc)
        c_cost = _recms_compiled(
            fuel.ravel(),
            dt,
            soc_next.ravel(),
            np.broadcast_to(regen, (nb, nc)).ravel(),
            0.06,
            1e8,
            1.6,
            5.0,
            43e3,
            np.broadcast_to(soc, (nb, nc)).ravel(),
        )
        np.testing.assert_array_equal(np_cost.ravel(), c_cost)
    on0 = RNG.random(nb) < 0.5
    cand = RNG.integers(0, 10, nb)
    s1 = soc[:, 0]
    on = costs.thermostat_on(on0, s1, 0.055, 0.062)
    dist = costs.thermostat_cost(cand, on, s1, 0.053, 9, 5)
    state_c, dist_c = _thermostat_compiled(cand, on0, s1, 0.055, 0.062, 0.053, 9, 5)
    np.testing.assert_array_equal(on, state_c)
    np.testing.assert_array_equal(dist, dist_c)
    assert on.any() and (~on).any()


def _plant_path(pr, res) -> np.ndarray:
    """The run's engine-speed indices, after checking every step is the plant's step."""
    idx = np.rint(res.speed_rpm / 500.0).astype(np.intp)
    for k in range(pr.n_steps):
        out = pr.step(k, res.soc[k], idx[k], idx[k + 1])
        assert out.soc_next == res.soc[k + 1] and out.fuel_g == res.fuel_g[k]
        assert out.apu_power_w == res.apu_power_w[k]
        assert out.battery_power_w == res.battery_power_w[k]
    return idx


def test_every_consumer_takes_the_plants_steps(bevx_udds):
    """One R-ECMS run on UDDS, replayed by every consumer of the plant: the numpy loop, the
    compiled loop, the DP plan replay (both loops) and the DP's stage model, the tuning batch
    evaluation, and the backward simulation that gives the demand — identical numbers."""
    from ems.dp.strategy import build_dp, dp_shifts
    from ems.strategies.recms import RECMS
    from ems.tuning.nsga import evaluate_population

    pr = bevx_udds
    ref = simulate(pr, RECMS(), backend="numpy")
    idx = _plant_path(pr, ref)
    assert ref.summary["engine_starts"] > 5
    series = ("soc", "speed_rpm", "fuel_g", "apu_power_w", "battery_power_w")
    # the compiled loop (PlantArrays) takes the very same steps
    fast = simulate(pr, RECMS(), backend="numba")
    for name in series:
        np.testing.assert_array_equal(getattr(fast, name), getattr(ref, name), err_msg=name)
    # the DP's plan replay: both loops, each step the plant's (the replay moves around its own
    # command, so it may lag a strategy's path by a step after a start)
    replays = [simulate(pr, PlannedStrategy("dp", idx), backend=b) for b in ("numpy", "numba")]
    for name in series:
        np.testing.assert_array_equal(
            getattr(replays[1], name), getattr(replays[0], name), err_msg=name
        )
    replayed = _plant_path(pr, replays[0])
    assert np.mean(replayed == idx) > 0.9
    # the DP's stage model from states on the path (the compiled one-state forward pass)
    dp = build_dp(pr, soc_points=50)
    shifts = dp_shifts(pr)
    u = (shifts.reshape(-1, 1, 1),)
    for k in range(0, pr.n_steps, 37):
        x = (
            np.full((shifts.size, 1, 1), ref.soc[k]),
            np.full((shifts.size, 1, 1), pr.speed_grid_rpm[idx[k]]),
        )
        (soc_next, speed_next), fuel, infeasible = dp.model(x, u, k)
        nxt = pr.apu.next_index(np.full(shifts.size, idx[k]), shifts.astype(np.intp))
        out = pr.step(k, ref.soc[k], idx[k], nxt)
        np.testing.assert_array_equal(soc_next.ravel(), out.soc_next)
        # a control that repeats an earlier one's transition has an infinite stage cost (the
        # kernel skips it); the others cost what the plant's step costs
        repeat = np.array([n in nxt[:j] for j, n in enumerate(nxt)])
        assert np.all(np.isinf(fuel.ravel()) == repeat)
        np.testing.assert_array_equal(fuel.ravel()[~repeat], out.fuel_g[~repeat])
        np.testing.assert_array_equal(~infeasible.ravel(), out.feasible)
        np.testing.assert_array_equal(speed_next.ravel(), pr.speed_grid_rpm[nxt])
    # the tuning batch (two identical members)
    thesis = [RECMS().r_chg[0], RECMS().r_dis[0], RECMS().d_ex[0]]
    batch = evaluate_population(pr, "recms", np.array([thesis, thesis]))
    # (the batch accumulates the fuel step by step; the summary sums the series pairwise)
    assert list(batch["fuel_g"]) == [float(np.cumsum(ref.fuel_g)[-1])] * 2
    assert batch["fuel_g"][0] == pytest.approx(ref.summary["fuel_g"], rel=1e-14)
    assert list(batch["soc_deviation_pct"]) == [ref.summary["soc_deviation_pct"]] * 2
    # the demand is the backward simulation's (battery-side issues are the plant's)
    bw = backward(
        pr.vehicle.with_params(aux_w=0.0), pr.cycle, soc_initial=pr.soc_initial, strict=False
    )
    np.testing.assert_array_equal(pr.demand_w, bw["motor_elec_power_w"][1:] + 300.0)


def test_loop_option_stop_through_idle_same_in_both_loops(bevx):
    """The DP's on/off rule as a plant option: both loops take the same steps with it."""
    from drivelines.sim import PlantOptions
    from ems.strategies.ecms import ECMS

    pr = EnergyProblem(bevx, "udds", options=PlantOptions(stop_from_any_speed=False))
    a = simulate(pr, ECMS(), backend="numpy")
    b = simulate(pr, ECMS(), backend="numba")
    for name in ("soc", "speed_rpm", "fuel_g"):
        np.testing.assert_array_equal(a.soc, b.soc, err_msg=name)
    # the engine never stops from above idle in one step
    idx = np.rint(a.speed_rpm / 500.0).astype(int)
    idle = pr.apu.idle_index
    stops = np.flatnonzero((idx[:-1] > 0) & (idx[1:] == 0))
    assert stops.size > 0 and np.all(idx[stops] <= idle + 2)
