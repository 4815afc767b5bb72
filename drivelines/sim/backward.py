"""Backward (cycle-driven) simulation of a :class:`~drivelines.vehicle.Vehicle`, vectorised.

Interval ``k`` runs from ``t[k-1]`` to ``t[k]`` at the mean speed ``v̄`` with the constant
acceleration ``a = Δv/Δt`` (so the kinetic-energy change is exact). Wheel-state torque needed:
``Q = M ẋ + D x - R F_road(v̄, grade)`` with ``ẋ = a / C_v`` (``M``, ``D``, ``R``, ``C_v`` of the
compiled model's wheel degree of freedom). Traction (``Q > 0``) goes to the motor, ``u = Q / G``;
braking (``Q < 0``) is split by the brake blending into a regenerative part (limited by the
motor's generating envelope, the driven-axle adhesion and the battery's charge-power limit) and
friction brakes. The electrical side is :func:`drivelines.sim.battery_side.battery_run`. A
standing vehicle (``v̄ = 0``) has no road load.

Infeasibility (documented choice): :func:`backward` raises :class:`InfeasibleError` when the
cycle needs more than the vehicle has (motor torque or speed, driven-axle adhesion, battery
power, SOC window), naming the first time and the largest shortfall; with ``strict=False`` it
returns a flagged :class:`SimResult` (``feasible`` False, ``issues`` listing every kind, the
time of the first and of the worst point and the missing amount), computed with the limited
values, never silently.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from drivelines.budget import check_steps
from drivelines.cycles import Cycle
from drivelines.errors import InfeasibleError, ParameterError
from drivelines.sim.battery_side import BatteryRun, battery_run, resolve_soc_initial
from drivelines.sim.results import SimResult, find_issues, sim_result
from drivelines.sim.traction import EPS_V, Rigid, Traction

if TYPE_CHECKING:
    from drivelines.vehicle import Vehicle

__all__ = ["backward"]


@dataclass(frozen=True)
class _Demand:
    """What the cycle asks of the wheel, per interval (index 0: the initial state)."""

    t: np.ndarray  # s
    v: np.ndarray  # m/s, end of interval
    a: np.ndarray  # m/s^2
    vbar: np.ndarray  # m/s, interval mean
    grade: np.ndarray  # -, interval mean
    f_road: np.ndarray  # N
    q: np.ndarray  # N m, wheel-state torque
    w_mot: np.ndarray  # rad/s


def _demand(vehicle: Vehicle, cycle: Cycle, rig: Rigid) -> _Demand:
    t = np.asarray(cycle.time_s, dtype=float)
    v = np.asarray(cycle.speed_mps, dtype=float)
    g_arr = np.asarray(cycle.grade, dtype=float)
    n = t.size
    a = np.zeros(n)
    a[1:] = np.diff(v) / np.diff(t)
    vbar = np.zeros(n)
    vbar[1:] = 0.5 * (v[1:] + v[:-1])
    grade = np.zeros(n)
    grade[1:] = 0.5 * (g_arr[1:] + g_arr[:-1])
    moving = vbar > EPS_V
    moving[0] = False
    f_road = np.where(moving, vehicle.road_load.force(vbar, grade), 0.0)
    x = vbar / rig.c_v  # wheel-state speed, rad/s
    xdot = a / rig.c_v
    q = rig.M * xdot + rig.D * x - rig.R * f_road
    return _Demand(t, v, a, vbar, grade, f_road, q, rig.ratio * x)


def _motor_torque(vehicle: Vehicle, motor, d: _Demand, rig: Rigid, c0, c1) -> np.ndarray:
    """Motor torque before the battery's charge limit: traction ``Q / G``; braking blended into
    regeneration limited by the generating envelope and the driven-axle adhesion."""
    propel = d.q > 0
    k_f = rig.G / (-rig.R)  # contact force per N m of motor torque
    t_gen = motor.min_torque(d.w_mot)  # <= 0
    u_adh = -(c0 + c1 * d.a) / k_f  # <= 0: adhesion on the driven axle
    regen_lim_q = rig.G * np.maximum(t_gen, u_adh)
    regen_q, _ = vehicle.blending.split(d.vbar, np.where(propel, 0.0, d.q), regen_lim_q)
    return np.where(propel, d.q / rig.G, regen_q / rig.G)


def _electrical(vehicle: Vehicle, motor, d: _Demand, u_free: np.ndarray, soc0: float):
    """Battery run with the regeneration scaled to the battery's charge-power limit at each
    pass' SOC; returns the battery run, the motor torque and its electrical power."""
    bat = vehicle.battery
    p_elec_free, _ = motor.electrical_power(d.w_mot, u_free)
    p_elec_free[0] = 0.0
    regen = u_free < 0
    last = {}

    def elec_power(soc_start: np.ndarray, p_aux: np.ndarray) -> np.ndarray:
        u, p_elec = u_free, p_elec_free
        if np.any(regen):
            p_chg_max = bat.max_charge_power(soc_start)
            over = regen & (p_elec_free + p_aux < -p_chg_max)
            if np.any(over):
                scale = np.clip((p_chg_max + p_aux) / np.maximum(-p_elec_free, 1e-9), 0.0, 1.0)
                u = np.where(over, u_free * scale, u_free)
                p_elec, _ = motor.electrical_power(d.w_mot, u)
                p_elec[0] = 0.0
        last["u"], last["p_elec"] = u, p_elec
        return p_elec

    run = battery_run(vehicle, np.diff(d.t), soc0, elec_power)
    return run, last["u"], last["p_elec"]


def _checks(
    vehicle: Vehicle, motor, d: _Demand, u, traction_force, traction_limit, run: BatteryRun
):
    bat = vehicle.battery
    propel = d.q > 0
    t_max = motor.max_torque(d.w_mot)
    w_lim = motor.max_speed_radps
    p_batt, soc = run.power_w, run.soc
    p_dis_max = bat.max_discharge_power(run.soc_start)
    p_chg_lim = bat.max_charge_power(run.soc_start)
    return [
        ("motor_speed", d.w_mot > w_lim * (1 + 1e-9), (d.w_mot - w_lim) * 60 / (2 * np.pi), "rpm"),
        ("motor_torque", propel & (u > t_max * (1 + 1e-9) + 1e-9), u - t_max, "N·m"),
        (
            "traction",
            propel & (traction_force > traction_limit + 1e-6),
            traction_force - traction_limit,
            "N",
        ),
        ("battery_power", p_batt > p_dis_max * (1 + 1e-9) + 1e-6, p_batt - p_dis_max, "W"),
        ("battery_charge", -p_batt > p_chg_lim * 1.01 + 1.0, -p_batt - p_chg_lim, "W"),
        (
            "soc_window",
            (soc < bat.soc_min - 1e-12) | (soc > bat.soc_max + 1e-12),
            np.maximum(bat.soc_min - soc, soc - bat.soc_max),
            "-",
        ),
    ]


def backward(
    vehicle: Vehicle, cycle: Cycle, soc_initial: float | None = None, *, strict: bool = True
) -> SimResult:
    """Cycle-driven (backward) simulation, vectorised over the cycle.

    Parameters
    ----------
    vehicle : Vehicle
    cycle : Cycle
        Speed schedule (its grade is used).
    soc_initial : float, optional
        Initial SOC (default :data:`~drivelines.sim.DEFAULT_SOC_INITIAL`), within the battery
        window.
    strict : bool, optional
        Raise :class:`InfeasibleError` on any shortfall (default); ``False`` returns a flagged
        result instead.

    Returns
    -------
    SimResult

    Raises
    ------
    InfeasibleError
        ``strict`` and the vehicle cannot follow the cycle (first time and largest shortfall
        in the message).
    """
    if not isinstance(cycle, Cycle):
        raise ParameterError(f"backward: cycle must be a Cycle, got {type(cycle).__name__}")
    n = cycle.time_s.size - 1
    check_steps(
        "backward", n, f"backward run of cycle '{cycle.name}' ({n} steps)", "a shorter cycle"
    )
    soc0 = resolve_soc_initial(vehicle, soc_initial)
    traction = Traction(vehicle)
    rig = traction.rigid()
    motor, m = traction.motor, vehicle.mass_kg
    d = _demand(vehicle, cycle, rig)

    # traction: tyre force m a + F_road against mu Fz(a)
    c0, c1 = vehicle.axle.traction_coefficients(m, d.grade)
    traction_force = m * d.a + d.f_road
    traction_limit = c0 + c1 * d.a
    u_free = _motor_torque(vehicle, motor, d, rig, c0, c1)
    run, u, p_elec = _electrical(vehicle, motor, d, u_free, soc0)
    propel = d.q > 0
    friction_q = np.where(propel, 0.0, d.q - rig.G * u)  # <= 0

    issues = find_issues(_checks(vehicle, motor, d, u, traction_force, traction_limit, run), d.t)
    if issues and strict:
        raise InfeasibleError(
            f"vehicle '{vehicle.name}' cannot follow cycle '{cycle.name}': "
            + "; ".join(i.describe() for i in issues)
        )
    u_out = u.copy()
    series = {
        "time_s": d.t,
        "speed_mps": d.v.copy(),
        "speed_ref_mps": d.v.copy(),
        "accel_mps2": d.a,
        "grade": d.grade,
        "road_force_n": d.f_road,
        "wheel_torque_nm": d.q,
        "motor_speed_radps": d.w_mot,
        "motor_torque_nm": u_out,
        "friction_brake_force_n": friction_q / rig.R,  # >= 0
        "traction_force_n": np.where(propel, traction_force, 0.0),
        "traction_limit_n": traction_limit,
        "motor_mech_power_w": u_out * d.w_mot,
        "motor_elec_power_w": p_elec,
        "aux_power_w": run.aux_w,
        "battery_power_w": run.power_w,
        "battery_current_a": run.current_a,
        "battery_voltage_v": run.voltage_v,
        "soc": run.soc,
    }
    return sim_result(vehicle, cycle.name, "backward", series, issues, soc0)
