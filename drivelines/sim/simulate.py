"""Backward (cycle-driven) and forward (driver-in-the-loop) simulation of a :class:`Vehicle`.

Both methods take every ratio, inertia and damping from the compiled driveline
(``vehicle.numeric``): the wheel-state speed ``x`` gives the vehicle speed through the output
row ``C[v_veh]``, each block speed through ``speed_map[block]``, and the dynamics are
``M x' = -D x + G u + R l`` (``mass_matrix``, ``damping_matrix``, ``input_matrix``,
``road_vector``), i.e. ``x' = A x + B u + H l`` with ``l`` the resisting force at the tyres
(road load plus friction brakes). Nothing here re-derives a gear ratio by hand.

Backward (:func:`backward`)
    Vectorised over the whole cycle (numpy, no Python loop over time). Interval ``k`` runs from
    ``t[k-1]`` to ``t[k]`` at the mean speed ``v̄`` with the constant acceleration
    ``a = Δv/Δt`` (so the kinetic-energy change is exact). Wheel-state torque needed:
    ``Q = M ẋ + D x - R F_road(v̄, grade)`` with ``ẋ = a / C_v``. Traction (``Q > 0``) goes to
    the motor, ``u = Q / G``; braking (``Q < 0``) is split by the brake blending into a
    regenerative part (limited by the motor's generating envelope, the driven-axle adhesion
    and the battery's charge-power limit) and friction brakes. Motor electrical power from the
    machine model, plus the auxiliary load, is the battery terminal power; the current follows
    from the OCV-R model and the SOC from Coulomb counting (the SOC-dependent parts are
    iterated three times over the whole cycle, each pass vectorised). A standing vehicle
    (``v̄ = 0``) has no road load.

Forward (:func:`forward`)
    Fixed step ``dt_s`` (default 0.1 s), zero-order hold of the inputs: the compiled state
    space is discretised exactly, ``x[k+1] = Ad x[k] + Bd u[k] + Hd l[k]`` (``Ad = e^{A dt}``,
    ``Bd``, ``Hd`` from the augmented matrix exponential), with the road load evaluated at the
    step start. The driver is a PI speed controller with the schedule's acceleration as feed
    forward (or a pedal command in [-1, 1]); the motor torque is limited by its envelope and
    by the driven-axle adhesion ``mu F_z,driven(a)`` (weight transfer included, solved
    exactly for the acceleration of the step), braking is blended as in the backward model and
    friction brakes are limited to ``mu m g``. The vehicle does not roll backwards: a standing
    vehicle stays put while the tractive force is below the resistance, and speeds that would
    cross zero under braking stop at zero. The electrical side (motor, battery, SOC) is
    evaluated after the mechanical loop, vectorised, exactly as in the backward model.

Infeasibility (documented choice): :func:`backward` raises :class:`InfeasibleError` when the
cycle needs more than the vehicle has (motor torque or speed, driven-axle adhesion, battery
power, SOC window), naming the first time and the largest shortfall; with ``strict=False``
it returns a flagged :class:`SimResult` (``feasible`` False, ``issues`` listing every kind,
the time of the first and of the worst point and the missing amount), computed with the limited
values, never silently. :func:`forward` cannot exceed the limits physically; it reports the
trace against the schedule with the EPA tolerance (``trace``), the largest speed error and the
battery-limit excursions.

Result arrays share one convention: index ``k >= 1`` holds the interval ``(t[k-1], t[k]]``,
index 0 the initial state (zero power). SOC and speeds are end-of-interval values.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drivelines.cycles.cycles import M_PER_MI, Cycle, check_trace
from drivelines.errors import InfeasibleError, ParameterError
from drivelines.fileio import write_atomic
from drivelines.results import jsonable
from drivelines.units import J_PER_WH
from drivelines.vehicle.vehicle import DRIVER_KG, G_STANDARD, Vehicle

__all__ = [
    "DEFAULT_SOC_INITIAL",
    "Issue",
    "PIDriver",
    "SimResult",
    "backward",
    "forward",
    "performance",
    "recharge_energy_wh",
    "write_atomic",
]

_EPS_V = 1e-6          # m/s: "standing"
_SOC_PASSES = 3


# =============================================================================================
# results
# =============================================================================================
@dataclass(frozen=True)
class Issue:
    """One kind of shortfall found in a run.

    Attributes
    ----------
    kind : str
        ``"motor_torque"``, ``"motor_speed"``, ``"traction"``, ``"battery_power"``,
        ``"battery_charge"`` or ``"soc_window"``.
    count : int
        Number of intervals affected.
    first_time_s : float
        End time of the first affected interval.
    worst_time_s : float
        End time of the interval with the largest shortfall.
    max_shortfall : float
        Largest missing amount, in ``unit``.
    unit : str
    """

    kind: str
    count: int
    first_time_s: float
    worst_time_s: float
    max_shortfall: float
    unit: str

    def describe(self) -> str:
        what = {"motor_torque": "motor torque short", "motor_speed": "motor speed above limit",
                "traction": "driven-axle adhesion short", "battery_power": "battery power short",
                "battery_charge": "battery charge limit exceeded",
                "soc_window": "SOC outside the window"}[self.kind]
        return (f"{what} by up to {self.max_shortfall:.4g} {self.unit} at t={self.worst_time_s:g} s"
                f" (first at t={self.first_time_s:g} s, {self.count} intervals)")

    def to_dict(self) -> dict:
        return {"kind": self.kind, "count": self.count, "first_time_s": self.first_time_s,
                "worst_time_s": self.worst_time_s, "max_shortfall": self.max_shortfall,
                "unit": self.unit}


@dataclass(frozen=True, eq=False)
class SimResult:
    """Time series of one simulation plus its summary.

    Attributes
    ----------
    vehicle, cycle, method : str
        Names (``method`` is ``"backward"`` or ``"forward"``).
    series : dict of str -> ndarray
        Columns, SI with the unit in the name: ``time_s``, ``speed_mps``, ``speed_ref_mps``,
        ``accel_mps2``, ``road_force_n``, ``wheel_torque_nm`` (wheel-state torque demand),
        ``motor_speed_radps``, ``motor_torque_nm``, ``friction_brake_force_n``,
        ``traction_force_n``, ``traction_limit_n``, ``motor_mech_power_w``,
        ``motor_elec_power_w``, ``aux_power_w``, ``battery_power_w`` (terminal, + discharge),
        ``battery_current_a``, ``battery_voltage_v``, ``soc``.
    feasible : bool
        No shortfall found (see :attr:`issues`).
    issues : list of Issue
    meta : dict
        Run settings and vehicle figures used by :meth:`summary`.
    trace : TraceCheck or None
        Forward runs against a schedule: the EPA trace check.
    """

    vehicle: str
    cycle: str
    method: str
    series: dict
    feasible: bool
    issues: list = field(default_factory=list)
    meta: dict = field(default_factory=dict)
    trace: object | None = None

    def __getitem__(self, key: str) -> np.ndarray:
        return self.series[key]

    @property
    def time_s(self) -> np.ndarray:
        return self.series["time_s"]

    @property
    def soc(self) -> np.ndarray:
        return self.series["soc"]

    @property
    def distance_m(self) -> float:
        t, v = self.series["time_s"], self.series["speed_mps"]
        return float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(t)))

    def energy_wh(self, column: str, sign: str = "net") -> float:
        """Time integral of a power column (W) in W h: ``net``, ``positive`` or ``negative``."""
        p = self.series[column]
        dt = np.diff(self.series["time_s"])
        x = p[1:]
        if sign == "positive":
            x = np.maximum(x, 0.0)
        elif sign == "negative":
            x = np.minimum(x, 0.0)
        return float(np.sum(x * dt) / J_PER_WH)

    def summary(self) -> dict:
        """Scalar figures (plain floats, JSON-ready).

        ``wh_per_mi`` is the net battery terminal (DC) energy per mile; ``wh_per_mi_ac`` the
        energy from the wall to bring the battery back to its initial SOC (recharge energy at
        the terminals, including the coulombic loss on charge and the resistive loss at the
        charging current, divided by the charger efficiency), per mile.
        ``max_speed_error_mph`` is 0 for backward runs (they follow the schedule by
        construction) and the largest deviation from the schedule for forward runs.
        """
        s = self.series
        m = self.meta
        dist_m = self.distance_m
        dist_mi = dist_m / M_PER_MI
        e_batt = self.energy_wh("battery_power_w")
        e_wall = m["recharge_wh"] / m["charger_eff"]
        per_mi = (lambda e: e / dist_mi if dist_mi > 0 else float("nan"))
        out = {
            "vehicle": self.vehicle,
            "cycle": self.cycle,
            "method": self.method,
            "duration_s": float(s["time_s"][-1] - s["time_s"][0]),
            "distance_mi": dist_mi,
            "distance_km": dist_m / 1000.0,
            "mass_kg": m["mass_kg"],
            "wh_per_mi": per_mi(e_batt),
            "wh_per_km": e_batt / (dist_m / 1000.0) if dist_m > 0 else float("nan"),
            "wh_per_mi_ac": per_mi(e_wall),
            "battery_energy_wh": e_batt,
            "wall_energy_wh": e_wall,
            "recharge_dc_wh": m["recharge_wh"],
            "soc_initial": float(s["soc"][0]),
            "soc_final": float(s["soc"][-1]),
            "traction_energy_wh": self.energy_wh("motor_mech_power_w", "positive"),
            "regen_energy_wh": -self.energy_wh("motor_mech_power_w", "negative"),
            "friction_brake_energy_wh": float(np.sum(s["friction_brake_force_n"][1:]
                                                     * _mean_speed(s) * np.diff(s["time_s"]))
                                              / J_PER_WH),
            "aux_energy_wh": self.energy_wh("aux_power_w"),
            "motor_loss_wh": self.energy_wh("motor_elec_power_w")
            - self.energy_wh("motor_mech_power_w"),
            "battery_loss_wh": m["battery_loss_wh"],
            "max_speed_error_mph": m.get("max_speed_error_mph", 0.0),
            "trace_ok": bool(self.trace.ok) if self.trace is not None else None,
            "max_motor_torque_nm": float(np.max(s["motor_torque_nm"])),
            "max_battery_power_w": float(np.max(s["battery_power_w"])),
            "charger_eff": m["charger_eff"],
            "feasible": bool(self.feasible),
            "issues": [i.to_dict() for i in self.issues],
        }
        if self.trace is not None and not self.trace.ok:
            out["trace_first_violation_s"] = self.trace.first_violation_s
        return out

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write the time series as CSV (one column per series, header with units), atomically."""
        cols = list(self.series)
        data = np.column_stack([np.asarray(self.series[c], dtype=float) for c in cols])

        def write(fh):
            w = csv.writer(fh)
            w.writerow(cols)
            for row in data:
                w.writerow([repr(float(x)) for x in row])

        return write_atomic(path, write)

    def to_json(self, path: str | os.PathLike) -> Path:
        """Write ``{"summary": ..., "series": {...}}`` as JSON, atomically."""
        doc = {"summary": jsonable(self.summary()),
               "series": {k: [float(x) for x in v] for k, v in self.series.items()}}
        return write_atomic(path, lambda fh: json.dump(doc, fh))


def _mean_speed(s: Mapping[str, np.ndarray]) -> np.ndarray:
    v = s["speed_mps"]
    return 0.5 * (v[1:] + v[:-1])


# =============================================================================================
# the driveline as the simulations see it
# =============================================================================================
class _Plant:
    """Numeric quantities of the compiled driveline the simulations use (no hand derivation)."""

    def __init__(self, vehicle: Vehicle):
        nm = vehicle.numeric
        self.nm = nm
        if "v_veh" not in nm.outputs:
            raise ParameterError(f"vehicle '{vehicle.name}': the driveline has no 'v_veh' "
                                 f"output")
        self.c_v = np.asarray(nm.C[nm.outputs.index("v_veh")], dtype=float)
        self.n = len(nm.states)
        self.n_speed = nm.mass_matrix.shape[0]
        if len(vehicle.motors) != 1:
            raise ParameterError(f"vehicle '{vehicle.name}': the simulation needs exactly one "
                                 f"traction motor, got {len(vehicle.motors)}")
        (self.input_name, (self.block, self.motor)), = vehicle.motors.items()
        self.k = nm.inputs.index(self.input_name)
        self.n_inputs = len(nm.inputs)
        self.speed_row = np.asarray(nm.speed_map[self.block], dtype=float)
        self.mass_kg = float(nm.parameters["m"])

    # ---- rigid one-degree-of-freedom view (backward) ---------------------------------------
    def wheel_dof(self, vehicle: Vehicle) -> int | None:
        """Index of the wheel's speed state when it is a rigid degree of freedom uncoupled from
        every other state (a range extender's APU is a separate, decoupled degree of freedom);
        ``None`` otherwise (flexible shafts, planetary coupling)."""
        nm = self.nm
        if self.n != self.n_speed:
            return None
        name = f"w_{vehicle.model.wheel}"
        if name not in nm.states:
            return None
        j = nm.states.index(name)
        others = [i for i in range(self.n_speed) if i != j]
        coupled = any(nm.mass_matrix[j, i] != 0 or nm.damping_matrix[j, i] != 0
                      or self.speed_row[i] != 0 or self.c_v[i] != 0 for i in others)
        return None if coupled else j

    def rigid(self, vehicle: Vehicle):
        """Reduced inertia, damping, input gain, road gain, speed gain and motor ratio of the
        wheel degree of freedom (all read from the compiled model)."""
        j = self.wheel_dof(vehicle)
        if j is None:
            raise ParameterError(
                f"backward simulation of '{vehicle.name}': needs the wheel speed as a rigid "
                f"degree of freedom uncoupled from the other states, got states "
                f"{list(self.nm.states)} (use forward())")
        nm = self.nm
        M = float(nm.mass_matrix[j, j])
        D = float(nm.damping_matrix[j, j])
        G = float(nm.input_matrix[j, self.k])
        R = float(np.ravel(nm.road_vector)[j])
        c_v = float(self.c_v[j])
        ratio = float(self.speed_row[j])
        if not (M > 0 and G != 0 and R < 0 and c_v > 0):
            raise ParameterError(f"vehicle '{vehicle.name}': degenerate driveline (M={M:g}, "
                                 f"G={G:g}, R={R:g}, C_v={c_v:g})")
        return M, D, G, R, c_v, ratio


def _battery_side(vehicle: Vehicle, dt: np.ndarray, p_elec: np.ndarray, soc0: float):
    """Battery current, voltage and SOC for terminal powers ``p_elec + aux`` (vectorised).

    The SOC-dependent current is iterated ``_SOC_PASSES`` times over the whole run; the
    returned SOC is the Coulomb count of the returned current exactly.
    """
    bat = vehicle.battery
    p_aux = np.full_like(p_elec, vehicle.aux.power_w)
    p_aux[0] = 0.0
    p_batt = p_elec + p_aux
    dt0 = np.concatenate(([0.0], dt))
    soc_start = np.full(p_elec.shape, soc0)
    for _ in range(_SOC_PASSES):
        soc_used = soc_start
        i, ok = bat.current(soc_used, p_batt)
        soc = soc0 + np.cumsum(bat.soc_derivative(i) * dt0)
        soc_start = np.concatenate(([soc0], soc[:-1]))
    v = bat.terminal_voltage(soc_used, i)
    return p_aux, p_batt, i, v, soc, soc_used, ok


def recharge_energy_wh(vehicle: Vehicle, soc_from: float, soc_to: float) -> float:
    """Terminal energy to charge from ``soc_from`` up to ``soc_to`` at the charging power, W h.

    Charge stored: ``Q d(soc)``; charge pushed in: ``Q d(soc) / eta_c`` (coulombic efficiency
    on charge); terminal voltage ``OCV + R_charge I`` with ``I`` the charging current at
    ``charge_power_w * charger_eff`` (DC side). Negative when the run ended above its start
    (energy that could be returned, valued the same way).
    """
    bat = vehicle.battery
    if soc_to == soc_from:
        return 0.0
    lo, hi = sorted((soc_from, soc_to))
    s = np.linspace(lo, hi, 401)
    p_dc = vehicle.charge_power_w * vehicle.charger_eff
    # the battery step at the charging power (negative current); its limits do not apply to
    # this energy estimate
    i, _ = bat.current(s, np.full(s.shape, -p_dc))
    v_term = bat.terminal_voltage(s, i)
    wh = bat.capacity_ah * np.trapezoid(v_term, s) / bat.coulombic_efficiency
    return float(wh if soc_to > soc_from else -wh)


def _issue(kind: str, mask: np.ndarray, amount: np.ndarray, t: np.ndarray, unit: str):
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return None
    worst = idx[np.argmax(amount[idx])]
    return Issue(kind, int(idx.size), float(t[idx[0]]), float(t[worst]),
                 float(amount[worst]), unit)


def _resolve_soc0(vehicle: Vehicle, soc_initial: float | None) -> float:
    bat = vehicle.battery
    soc0 = 0.8 if soc_initial is None else soc_initial
    if isinstance(soc0, bool) or not isinstance(soc0, (int, float)) or not math.isfinite(soc0):
        raise ParameterError(f"soc_initial: must be a number, got {soc_initial!r}")
    if not bat.soc_min <= soc0 <= bat.soc_max:
        raise ParameterError(f"soc_initial: must lie in the battery window "
                             f"[{bat.soc_min:g}, {bat.soc_max:g}], got {soc0:g}")
    return float(soc0)


#: Default initial SOC of a single run: high, but below the range where the cell-voltage limit
#: restricts regeneration (the EPA procedures start full, see ems.procedures.bev).
DEFAULT_SOC_INITIAL = 0.8


# =============================================================================================
# backward
# =============================================================================================
def backward(vehicle: Vehicle, cycle: Cycle, soc_initial: float | None = None, *,
             strict: bool = True) -> SimResult:
    """Cycle-driven (backward) simulation, vectorised over the cycle.

    Parameters
    ----------
    vehicle : Vehicle
    cycle : Cycle
        Speed schedule (its grade is used).
    soc_initial : float, optional
        Initial SOC (default :data:`DEFAULT_SOC_INITIAL`), within the battery window.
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
    soc0 = _resolve_soc0(vehicle, soc_initial)
    plant = _Plant(vehicle)
    M, D, G, R, c_v, ratio = plant.rigid(vehicle)
    motor, bat, axle = plant.motor, vehicle.battery, vehicle.axle
    m = plant.mass_kg

    t = np.asarray(cycle.time_s, dtype=float)
    v = np.asarray(cycle.speed_mps, dtype=float)
    g_arr = np.asarray(cycle.grade, dtype=float)
    dt = np.diff(t)
    n = t.size
    a = np.zeros(n)
    a[1:] = np.diff(v) / dt
    vbar = np.zeros(n)
    vbar[1:] = 0.5 * (v[1:] + v[:-1])
    grade = np.zeros(n)
    grade[1:] = 0.5 * (g_arr[1:] + g_arr[:-1])
    moving = vbar > _EPS_V
    moving[0] = False
    f_road = np.where(moving, vehicle.road_load.force(vbar, grade), 0.0)

    x = vbar / c_v                           # wheel-state speed, rad/s
    xdot = a / c_v
    q = M * xdot + D * x - R * f_road        # wheel-state torque demand, N m
    w_mot = ratio * x                        # motor speed from speed_map
    k_f = G / (-R)                           # contact force per N m of motor torque

    # traction: tyre force m a + F_road against mu Fz(a)
    c0, c1 = axle.traction_coefficients(m, grade)
    traction_force = m * a + f_road
    traction_limit = c0 + c1 * a

    propel = q > 0
    u = np.where(propel, q / G, 0.0)
    # braking demand split: regen limited by the generating envelope and adhesion
    t_gen = motor.min_torque(w_mot)                        # <= 0
    u_adh = -(c0 + c1 * a) / k_f                           # <= 0: adhesion on the driven axle
    regen_lim_q = G * np.maximum(t_gen, u_adh)
    regen_q, _ = vehicle.blending.split(vbar, np.where(propel, 0.0, q), regen_lim_q)
    u = np.where(propel, u, regen_q / G)

    # electrical side; the battery's charge-power limit on regeneration and the SOC are
    # iterated together over the whole cycle (_SOC_PASSES vectorised passes)
    p_elec_free, motor_ok = motor.electrical_power(w_mot, u)
    p_elec_free[0] = 0.0
    p_aux = np.full(n, vehicle.aux.power_w)
    p_aux[0] = 0.0
    dt0 = np.concatenate(([0.0], dt))
    u_free = u
    regen = u_free < 0
    soc_start = np.full(n, soc0)
    for _ in range(_SOC_PASSES):
        u, p_elec = u_free, p_elec_free
        if np.any(regen):
            p_chg_max = bat.max_charge_power(soc_start)
            over = regen & (p_elec_free + p_aux < -p_chg_max)
            if np.any(over):
                scale = np.clip((p_chg_max + p_aux) / np.maximum(-p_elec_free, 1e-9), 0.0, 1.0)
                u = np.where(over, u_free * scale, u_free)
                p_elec, _ = motor.electrical_power(w_mot, u)
                p_elec[0] = 0.0
        p_batt = p_elec + p_aux
        soc_used = soc_start
        i_batt, _ = bat.current(soc_used, p_batt)
        dsoc = bat.soc_derivative(i_batt) * dt0
        soc = soc0 + np.cumsum(dsoc)
        soc_start = np.concatenate(([soc0], soc[:-1]))
    v_batt = bat.terminal_voltage(soc_used, i_batt)
    soc_start = soc_used
    friction_q = np.where(propel, 0.0, q - G * u)          # <= 0
    f_brake = friction_q / R                               # >= 0

    # ---- shortfalls -------------------------------------------------------------------------
    issues = []
    t_max = motor.max_torque(w_mot)
    w_lim = motor.max_speed_radps
    checks = [
        ("motor_speed", w_mot > w_lim * (1 + 1e-9), (w_mot - w_lim) * 60 / (2 * np.pi), "rpm"),
        ("motor_torque", propel & (u > t_max * (1 + 1e-9) + 1e-9), u - t_max, "N·m"),
        ("traction", propel & (traction_force > traction_limit + 1e-6),
         traction_force - traction_limit, "N"),
    ]
    p_dis_max = bat.max_discharge_power(soc_start)
    checks.append(("battery_power", p_batt > p_dis_max * (1 + 1e-9) + 1e-6,
                   p_batt - p_dis_max, "W"))
    p_chg_lim = bat.max_charge_power(soc_start)
    checks.append(("battery_charge", -p_batt > p_chg_lim * 1.01 + 1.0, -p_batt - p_chg_lim,
                   "W"))
    checks.append(("soc_window", (soc < bat.soc_min - 1e-12) | (soc > bat.soc_max + 1e-12),
                   np.maximum(bat.soc_min - soc, soc - bat.soc_max), "-"))
    for kind, mask, amount, unit in checks:
        mask = np.asarray(mask, bool).copy()
        mask[0] = False
        item = _issue(kind, mask, amount, t, unit)
        if item is not None:
            issues.append(item)
    if issues and strict:
        raise InfeasibleError(f"vehicle '{vehicle.name}' cannot follow cycle '{cycle.name}': "
                              + "; ".join(i.describe() for i in issues))
    u_out = u.copy()
    series = {
        "time_s": t, "speed_mps": v.copy(), "speed_ref_mps": v.copy(), "accel_mps2": a,
        "grade": grade, "road_force_n": f_road, "wheel_torque_nm": q,
        "motor_speed_radps": w_mot, "motor_torque_nm": u_out,
        "friction_brake_force_n": f_brake, "traction_force_n": np.where(propel, traction_force,
                                                                          0.0),
        "traction_limit_n": traction_limit, "motor_mech_power_w": u_out * w_mot,
        "motor_elec_power_w": p_elec, "aux_power_w": p_aux, "battery_power_w": p_batt,
        "battery_current_a": i_batt, "battery_voltage_v": v_batt, "soc": soc,
    }
    return _finish(vehicle, cycle.name, "backward", series, issues, soc0)


def _finish(vehicle, cycle_name, method, series, issues, soc0, trace=None, extra=None):
    bat = vehicle.battery
    i, soc_start = series["battery_current_a"], np.concatenate(([soc0], series["soc"][:-1]))
    r = bat.resistance(soc_start, i)
    dt = np.diff(series["time_s"])
    battery_loss_wh = float(np.sum((r * i**2)[1:] * dt) / J_PER_WH)
    meta = {
        "mass_kg": vehicle.mass_kg,
        "charger_eff": vehicle.charger_eff,
        "recharge_wh": recharge_energy_wh(vehicle, float(series["soc"][-1]), soc0),
        "battery_loss_wh": battery_loss_wh,
        "soc_initial": soc0,
    }
    meta.update(extra or {})
    return SimResult(vehicle.name, cycle_name, method, series, not issues, issues, meta, trace)


# =============================================================================================
# forward
# =============================================================================================
@dataclass(frozen=True)
class PIDriver:
    """PI speed controller with the schedule's acceleration as feed forward.

    Desired acceleration ``a = (v_ref(t + dt) - v_ref(t)) / dt + kp e + ki ∫e``,
    ``e = v_ref(t) - v(t)``; the integral is frozen while the actuators saturate
    (anti-windup). ``kp`` in 1/s, ``ki`` in 1/s².
    """

    kp: float = 2.0
    ki: float = 0.5

    def __post_init__(self):
        for name in ("kp", "ki"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ParameterError(f"PIDriver: {name} must be a finite number >= 0, "
                                     f"got {value!r}")


def _zoh(A: np.ndarray, B: np.ndarray, H: np.ndarray, dt: float):
    from scipy.linalg import expm

    n, nu = A.shape[0], B.shape[1]
    aug = np.zeros((n + nu + 1, n + nu + 1))
    aug[:n, :n] = A
    aug[:n, n:n + nu] = B
    aug[:n, n + nu:] = H
    e = expm(aug * dt)
    return e[:n, :n], e[:n, n:n + nu], e[:n, n + nu:]


def forward(vehicle: Vehicle, cycle: Cycle | None = None, *, pedal=None,
            duration_s: float | None = None, dt_s: float = 0.1,
            soc_initial: float | None = None, driver: PIDriver | None = None,
            stop_speed_mps: float | None = None, name: str | None = None) -> SimResult:
    """Driver-in-the-loop (forward) simulation with a fixed step.

    Parameters
    ----------
    vehicle : Vehicle
    cycle : Cycle, optional
        Schedule the PI driver tracks (its grade is used). Either ``cycle`` or ``pedal``.
    pedal : float or callable, optional
        Pedal command in [-1, 1] (constant, or a function of time in s): ``+1`` full motor
        torque, negative values brake with ``|pedal| mu m g`` (blended). Needs ``duration_s``.
    duration_s : float, optional
        Length of a pedal run, s.
    dt_s : float, optional
        Integration step, s (default 0.1).
    soc_initial : float, optional
        Initial SOC (default :data:`DEFAULT_SOC_INITIAL`).
    driver : PIDriver, optional
        Controller gains for cycle tracking.
    stop_speed_mps : float, optional
        Pedal runs: stop when this speed is reached.
    name : str, optional
        Name of the run in the result (default: the cycle name or ``"pedal"``).

    Returns
    -------
    SimResult
        With ``trace`` (EPA ±2 mph / ±1 s check) for cycle runs and
        ``summary()["max_speed_error_mph"]``.
    """
    if (cycle is None) == (pedal is None):
        raise ParameterError("forward: give either a cycle or a pedal command")
    if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and 0 < dt_s <= 1.0):
        raise ParameterError(f"forward: dt_s must be in (0, 1] s, got {dt_s!r}")
    soc0 = _resolve_soc0(vehicle, soc_initial)
    driver = driver or PIDriver()
    plant = _Plant(vehicle)
    nm = plant.nm
    motor, axle, bat = plant.motor, vehicle.axle, vehicle.battery
    m = plant.mass_kg

    if cycle is not None:
        if not isinstance(cycle, Cycle):
            raise ParameterError(f"forward: cycle must be a Cycle, got {type(cycle).__name__}")
        t0, t_end = float(cycle.time_s[0]), float(cycle.time_s[-1])
        n_steps = int(math.floor((t_end - t0) / dt_s + 1e-9))
        t = t0 + dt_s * np.arange(n_steps + 1)
        v_ref = np.interp(t, cycle.time_s, cycle.speed_mps)
        v_ref_next = np.interp(t + dt_s, cycle.time_s, cycle.speed_mps)
        grade = np.interp(t, cycle.time_s, cycle.grade)
        pedal_arr = None
        run_name = name or cycle.name
    else:
        if duration_s is None or not (isinstance(duration_s, (int, float))
                                      and math.isfinite(duration_s) and duration_s > 0):
            raise ParameterError(f"forward: a pedal run needs duration_s > 0, got "
                                 f"{duration_s!r}")
        n_steps = int(math.ceil(duration_s / dt_s - 1e-9))
        t = dt_s * np.arange(n_steps + 1)
        p_fun = pedal if callable(pedal) else (lambda _t, p=pedal: p)
        try:
            pedal_arr = np.array([float(p_fun(tk)) for tk in t])
        except (TypeError, ValueError):
            raise ParameterError(f"forward: pedal must be a number in [-1, 1] or a function of "
                                 f"time returning one, got {pedal!r}") from None
        if not np.all(np.isfinite(pedal_arr)) or np.any(np.abs(pedal_arr) > 1):
            raise ParameterError("forward: pedal must lie in [-1, 1]")
        v_ref = v_ref_next = np.zeros_like(t)
        grade = np.zeros_like(t)
        run_name = name or "pedal"

    Ad, Bd, Hd = _zoh(nm.A, nm.B, nm.H, dt_s)
    c_v = plant.c_v
    vb = float(c_v @ Bd[:, plant.k])       # dv per N m of motor torque over a step
    vh = float(c_v @ Hd[:, 0])             # dv per N of resisting force over a step (< 0)
    cA = c_v @ Ad
    bcol = Bd[:, plant.k]
    hcol = Hd[:, 0]
    k_f = -vb / vh                         # contact force per N m of motor torque
    srow = np.zeros(plant.n)
    srow[:plant.n_speed] = plant.speed_row

    # resistances: grade term per time step, level-road force tabulated on 4001 speeds
    f_grade = vehicle.road_load.force(np.zeros_like(t), grade) - vehicle.road_load.force(
        np.zeros_like(t), np.zeros_like(t))
    v_hi = float(np.max(v_ref)) * 1.3 + 5.0
    if plant.n_speed == 1 and plant.speed_row[0] > 0:
        v_hi = max(v_hi, 1.1 * motor.max_speed_radps * float(c_v[0] / plant.speed_row[0]) + 5.0)
    v_tab = np.linspace(0.0, v_hi, 4001)
    f_tab = vehicle.road_load.force(v_tab, np.zeros_like(v_tab))
    dv_tab = v_tab[1] - v_tab[0]
    w_tab = np.linspace(0.0, motor.max_speed_radps, 4001)
    tmax_tab = motor.max_torque(w_tab)
    tgen_tab = motor.min_torque(w_tab)
    dw_tab = w_tab[1] - w_tab[0]
    n_w = w_tab.size - 1
    n_v = v_tab.size - 1
    c0_arr, c1_arr = axle.traction_coefficients(m, grade)
    c0_arr = np.broadcast_to(c0_arr, t.shape)
    c1_arr = float(np.broadcast_to(c1_arr, t.shape)[0])
    f_fric_max = axle.mu * m * G_STANDARD
    w_max = motor.max_speed_radps
    v_blend = np.linspace(0.0, v_hi, 2001)
    blend_tab = vehicle.blending.factor(v_blend)
    dvb = v_blend[1] - v_blend[0]

    # plain Python lists: scalar indexing in the step loop is several times faster
    f_tab_l, tmax_l, tgen_l, blend_l = (a.tolist() for a in (f_tab, tmax_tab, tgen_tab,
                                                              blend_tab))
    f_grade_l, c0_l = f_grade.tolist(), np.asarray(c0_arr, dtype=float).tolist()
    v_ref_l, v_ref_next_l = v_ref.tolist(), v_ref_next.tolist()
    pedal_l = None if pedal_arr is None else pedal_arr.tolist()

    def interp(tab, x, dx, nmax):
        s = x / dx
        if s <= 0:
            return float(tab[0])
        j = int(s)
        if j >= nmax:
            return float(tab[nmax])
        f = s - j
        return float(tab[j] * (1 - f) + tab[j + 1] * f)

    def run(floor):
        floor_l = floor.tolist()
        N = t.size
        X = np.zeros((N, plant.n))
        U = np.zeros(N)
        FB = np.zeros(N)
        FR = np.zeros(N)
        x = np.zeros(plant.n)
        if cycle is not None and v_ref[0] > 0:
            x[:plant.n_speed] = v_ref[0] * np.linalg.pinv(c_v[None, :plant.n_speed]).ravel()
        X[0] = x
        integ = 0.0
        last_k = N - 1
        scalar = plant.n == 1
        if scalar:
            xs, ad, bd, hd, cv0, sr = float(x[0]), float(Ad[0, 0]), float(bcol[0]), float(
                hcol[0]), float(c_v[0]), float(srow[0])
        for k in range(N - 1):
            if scalar:
                v = cv0 * xs
                w = sr * xs
                v_free = cv0 * ad * xs
            else:
                v = float(c_v @ x)
                w = float(srow @ x)
                v_free = float(cA @ x)
            v_pos = v if v > 0 else 0.0
            standing = v <= _EPS_V
            f_r = (interp(f_tab_l, v_pos, dv_tab, n_v) if not standing else f_tab_l[0]) \
                + f_grade_l[k]
            if w >= w_max:
                t_hi = 0.0
            else:
                t_hi = interp(tmax_l, w, dw_tab, n_w) if w > 0 else tmax_l[0]
            t_lo = interp(tgen_l, w, dw_tab, n_w) if 0 < w < w_max else (
                tgen_l[0] if w <= 0 else 0.0)
            # adhesion: largest acceleration the driven axle supports, then the torque for it
            c0 = c0_l[k]
            a_adh = (c0 - f_r) / (m - c1_arr)
            u_adh = (v + a_adh * dt_s - v_free - vh * f_r) / vb
            u_adh = u_adh if u_adh > 0 else 0.0
            fb = 0.0
            if pedal_l is None:
                e = v_ref_l[k] - v
                a_des = (v_ref_next_l[k] - v_ref_l[k]) / dt_s + driver.kp * e + driver.ki * integ
                u_des = (v + a_des * dt_s - v_free - vh * f_r) / vb
                saturated = False
                if u_des >= 0:
                    u_cmd = min(u_des, t_hi, u_adh)
                    saturated = u_cmd < u_des - 1e-9
                else:
                    # braking: blend regen (envelope, adhesion) and friction
                    f_rg = interp(blend_l, v_pos, dvb, blend_tab.size - 1)
                    fz_brk = c0 + c1_arr * min(a_des, 0.0)
                    u_rg_lim = max(t_lo, -fz_brk / k_f, floor_l[k])
                    u_cmd = max(f_rg * u_des, u_rg_lim)
                    fb = (u_des - u_cmd) * vb / vh            # >= 0
                    if fb > f_fric_max:
                        fb = f_fric_max
                        saturated = True
                if standing and v_ref_l[k] <= 0:
                    integ = 0.0
                elif not saturated:
                    integ += e * dt_s
            else:
                p = pedal_l[k]
                if p >= 0:
                    u_cmd = min(p * t_hi, u_adh)
                else:
                    f_tot = -p * f_fric_max
                    u_eq = -f_tot * (-vh) / vb
                    f_rg = interp(blend_l, v_pos, dvb, blend_tab.size - 1)
                    u_cmd = max(f_rg * u_eq, t_lo, floor_l[k])
                    fb = (u_eq - u_cmd) * vb / vh
            l_tot = f_r + fb
            # standing vehicle: static friction holds it while the drive is below the resistance
            if standing and k_f * u_cmd <= f_r + 1e-9:
                if scalar:
                    xs = 0.0
                else:
                    x = np.zeros(plant.n)
                fb_eff = 0.0
                f_r_rec = 0.0
            else:
                if scalar:
                    xs = ad * xs + bd * u_cmd + hd * l_tot
                    if cv0 * xs < 0:
                        xs = 0.0
                else:
                    x = Ad @ x + bcol * u_cmd + hcol * l_tot
                    if float(c_v @ x) < 0:
                        x = np.zeros(plant.n)
                fb_eff = fb
                f_r_rec = f_r
            if scalar:
                X[k + 1, 0] = xs
            else:
                X[k + 1] = x
            U[k + 1] = u_cmd
            FB[k + 1] = fb_eff
            FR[k + 1] = f_r_rec
            if stop_speed_mps is not None and float(c_v @ X[k + 1]) >= stop_speed_mps:
                last_k = k + 1
                break
        return last_k, X, U, FB, FR

    t_full, v_ref_full, grade_full = t, v_ref, grade
    floor = np.full(t_full.size, -np.inf)
    for attempt in range(3):
        last_k, X, U, FB, FR = run(floor)
        t = t_full[:last_k + 1]
        X, U, FB, FR = X[:last_k + 1], U[:last_k + 1], FB[:last_k + 1], FR[:last_k + 1]
        v_ref, grade = v_ref_full[:last_k + 1], grade_full[:last_k + 1]
        dt = np.diff(t)
        v = X @ c_v
        w_all = X @ srow
        w_mot = np.zeros_like(t)
        w_mot[1:] = 0.5 * (w_all[1:] + w_all[:-1])
        a = np.zeros_like(t)
        a[1:] = np.diff(v) / dt
        p_elec, _ = motor.electrical_power(w_mot, U)
        p_elec[0] = 0.0
        p_aux, p_batt, i_batt, v_batt, soc, soc_start, bat_ok = _battery_side(
            vehicle, dt, p_elec, soc0)
        p_dis_max = bat.max_discharge_power(soc_start)
        p_chg_max = bat.max_charge_power(soc_start)
        over = -p_batt > p_chg_max * (1 + 1e-9) + 1e-6
        over[0] = False
        if not np.any(over) or attempt == 2:
            break
        # the battery cannot take this much regeneration: rerun with a torque floor from the
        # charge-power limit at the SOC of this pass (efficiency of this pass' points)
        eta = np.clip(motor.efficiency(w_mot, U), 0.05, 1.0)
        lim = -(p_chg_max + p_aux) / (eta * np.maximum(w_mot, 1e-6))
        new_floor = np.full(t_full.size, -np.inf)
        new_floor[:last_k] = np.where(U[1:] < 0, lim[1:], -np.inf)
        floor = np.maximum(floor, new_floor * (1 - 1e-3))
    issues = []
    for kind, mask, amount, unit in (
            ("battery_power", p_batt > p_dis_max * (1 + 1e-9) + 1e-6, p_batt - p_dis_max, "W"),
            ("battery_charge", -p_batt > p_chg_max * (1 + 1e-9) + 1e-6, -p_batt - p_chg_max,
             "W"),
            ("soc_window", (soc < bat.soc_min - 1e-12) | (soc > bat.soc_max + 1e-12),
             np.maximum(bat.soc_min - soc, soc - bat.soc_max), "-")):
        mask = mask.copy()
        mask[0] = False
        item = _issue(kind, mask, amount, t, unit)
        if item is not None:
            issues.append(item)
    c0_t, c1_t = axle.traction_coefficients(m, grade)
    traction_limit = c0_t + c1_t * a
    q = np.zeros_like(t)
    series = {
        "time_s": t, "speed_mps": v, "speed_ref_mps": v_ref, "accel_mps2": a, "grade": grade,
        "road_force_n": FR, "wheel_torque_nm": q, "motor_speed_radps": w_mot,
        "motor_torque_nm": U, "friction_brake_force_n": FB,
        "traction_force_n": np.where(U > 0, m * a + FR, 0.0),
        "traction_limit_n": traction_limit, "motor_mech_power_w": U * w_mot,
        "motor_elec_power_w": p_elec, "aux_power_w": p_aux, "battery_power_w": p_batt,
        "battery_current_a": i_batt, "battery_voltage_v": v_batt, "soc": soc,
    }
    # wheel-state torque of the motor (rigid drivelines; undefined with flexible shafts)
    j = plant.wheel_dof(vehicle)
    series["wheel_torque_nm"] = (plant.nm.input_matrix[j, plant.k] * U if j is not None
                                 else np.full_like(q, np.nan))
    trace = None
    extra = {"dt_s": float(dt_s)}
    if cycle is not None:
        trace = check_trace(cycle, t, v)
        extra["max_speed_error_mph"] = float(trace.max_error_mph)
    return _finish(vehicle, run_name, "forward", series, issues, soc0, trace, extra)


# =============================================================================================
# performance
# =============================================================================================
def performance(vehicle: Vehicle, *, load_kg: float | None = DRIVER_KG, dt_s: float = 0.01,
                duration_s: float = 120.0, soc_initial: float | None = None) -> dict:
    """Full-pedal acceleration from standstill, traction-limited (forward simulation).

    Parameters
    ----------
    vehicle : Vehicle
    load_kg : float or None, optional
        Load on top of the curb mass for the test (default one driver, 75 kg), unless the
        vehicle's ``m`` or ``load_kg`` was set explicitly; ``None`` keeps the vehicle's mass.
    dt_s : float, optional
        Step, s (default 0.01).
    duration_s : float, optional
        Length of the run, s; the top speed is the highest speed reached.
    soc_initial : float, optional
        Initial SOC (default: the battery's ``soc_max``, a full battery).

    Returns
    -------
    dict
        ``top_speed_kph``, ``t_0_48_s``, ``t_0_96_s``, ``t_0_100_s``, ``t_60_100_s``,
        ``t_80_120_s`` (``None`` when a speed is never reached), ``mass_kg``, and the same
        times with a 1 ft roll-out subtracted (``t_0_48_rollout_s``, ...).
    """
    if load_kg is not None and not ({"m", "load_kg"} & set(vehicle.overridden)):
        vehicle = vehicle.with_params(load_kg=load_kg)
    soc0 = vehicle.battery.soc_max if soc_initial is None else soc_initial
    res = forward(vehicle, pedal=1.0, duration_s=duration_s, dt_s=dt_s, soc_initial=soc0,
                  name="wot")
    t, v = res.time_s, res.series["speed_mps"]
    kph = v * 3.6
    x = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))))

    def crossing(target_kph):
        idx = np.flatnonzero(kph >= target_kph)
        if idx.size == 0:
            return None
        j = int(idx[0])
        if j == 0:
            return float(t[0])
        f = (target_kph - kph[j - 1]) / (kph[j] - kph[j - 1])
        return float(t[j - 1] + f * (t[j] - t[j - 1]))

    rollout_m = 0.3048
    t_roll = float(np.interp(rollout_m, x, t)) if x[-1] > rollout_m else None
    out = {"vehicle": vehicle.name, "mass_kg": vehicle.mass_kg,
           "top_speed_kph": float(np.max(kph))}
    marks = {"t_0_48_s": (0, 48), "t_0_96_s": (0, 96), "t_0_100_s": (0, 100),
             "t_60_100_s": (60, 100), "t_80_120_s": (80, 120)}
    for key, (lo, hi) in marks.items():
        t_hi = crossing(hi)
        t_lo = 0.0 if lo == 0 else crossing(lo)
        out[key] = None if t_hi is None or t_lo is None else t_hi - t_lo
    for key in ("t_0_48_s", "t_0_96_s", "t_0_100_s"):
        out[key.replace("_s", "_rollout_s")] = (None if out[key] is None or t_roll is None
                                                 else out[key] - t_roll)
    out["traction_limited_s"] = float(np.sum(
        np.diff(t) * (res.series["traction_force_n"][1:]
                      >= res.series["traction_limit_n"][1:] * (1 - 1e-3))))
    out["feasible"] = res.feasible
    out["issues"] = [i.to_dict() for i in res.issues]
    out["dt_s"] = dt_s
    return out
