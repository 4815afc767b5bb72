"""Forward (driver-in-the-loop) simulation of a :class:`~drivelines.vehicle.Vehicle`.

Fixed step ``dt_s`` (default 0.1 s), zero-order hold of the inputs: the compiled state space is
discretised exactly by :meth:`drivelines.model.NumericModel.discretize`,
``x[k+1] = Ad x[k] + Bd u[k] + Hd l[k]``, with the road load evaluated at the step start. The
driver is a PI speed controller with the schedule's acceleration as feed forward
(:class:`~drivelines.sim.PIDriver`) or a pedal command in [-1, 1]; the motor torque is limited by
its envelope and by the driven-axle adhesion ``mu F_z,driven(a)`` (weight transfer included,
solved exactly for the acceleration of the step), braking is blended as in the backward model and
friction brakes are limited to ``mu m g``. The vehicle does not roll backwards: a standing vehicle
stays put while the tractive force is below the resistance, and speeds that would cross zero
under braking stop at zero. The electrical side (motor, battery, SOC) is evaluated after the
mechanical loop, vectorised, exactly as in the backward model; when the battery cannot take the
regeneration, the loop is rerun with a torque floor from its charge-power limit (at most twice).

A forward run cannot exceed the limits physically; it reports the trace against the schedule
with the EPA tolerance (``trace``), the largest speed error and the battery-limit excursions.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from drivelines.budget import check_steps
from drivelines.cycles import Cycle, check_trace
from drivelines.errors import ParameterError
from drivelines.sim.battery_side import BatteryRun, battery_run, resolve_soc_initial
from drivelines.sim.driver import PIDriver
from drivelines.sim.results import SimResult, find_issues, sim_result
from drivelines.sim.settings import SimSettings
from drivelines.sim.traction import EPS_V, Traction
from drivelines.units import G_STANDARD

if TYPE_CHECKING:
    from drivelines.vehicle import Vehicle

__all__ = ["forward"]

#: Points of the speed tables (road load, motor envelope) the step loop interpolates in.
_TABLE_POINTS = 4001
_BLEND_POINTS = 2001
#: Runs of the step loop at most (the first, then with a charge-power torque floor).
_ATTEMPTS = 3


@dataclass(frozen=True)
class _Schedule:
    """Time grid and what the driver follows on it."""

    t: np.ndarray  # s
    v_ref: np.ndarray  # m/s at t
    v_ref_next: np.ndarray  # m/s at t + dt
    grade: np.ndarray  # - at t
    pedal: np.ndarray | None  # pedal runs: the command at t
    name: str


def _check_size(n_steps: int, dt_s: float, over: str, hint: str) -> None:
    """Refuse a run beyond the size budget before its arrays exist (:mod:`drivelines.budget`)."""
    check_steps(
        "forward", n_steps, f"forward run of {n_steps:.3g} steps of {dt_s:g} s over {over}", hint
    )


def _schedule(cycle, pedal, duration_s, dt_s: float, name: str | None) -> _Schedule:
    if cycle is not None:
        if not isinstance(cycle, Cycle):
            raise ParameterError(f"forward: cycle must be a Cycle, got {type(cycle).__name__}")
        t0, t_end = float(cycle.time_s[0]), float(cycle.time_s[-1])
        n_steps = int(math.floor((t_end - t0) / dt_s + 1e-9))
        _check_size(n_steps, dt_s, f"cycle '{cycle.name}'", "a larger --dt")
        t = t0 + dt_s * np.arange(n_steps + 1)
        grade = np.asarray(cycle.grade, dtype=float)  # a Cycle always has one (zeros if flat)
        return _Schedule(
            t,
            np.interp(t, cycle.time_s, cycle.speed_mps),
            np.interp(t + dt_s, cycle.time_s, cycle.speed_mps),
            np.interp(t, cycle.time_s, grade),
            None,
            name or cycle.name,
        )
    if duration_s is None or not (
        isinstance(duration_s, (int, float)) and math.isfinite(duration_s) and duration_s > 0
    ):
        raise ParameterError(f"forward: a pedal run needs duration_s > 0, got {duration_s!r}")
    n_steps = int(math.ceil(duration_s / dt_s - 1e-9))
    _check_size(n_steps, dt_s, f"{duration_s:g} s", "a larger --dt or a shorter --duration")
    t = dt_s * np.arange(n_steps + 1)
    p_fun = pedal if callable(pedal) else (lambda _t, p=pedal: p)
    try:
        pedal_arr = np.array([float(p_fun(tk)) for tk in t])
    except (TypeError, ValueError):
        raise ParameterError(
            f"forward: pedal must be a number in [-1, 1] or a function of "
            f"time returning one, got {pedal!r}"
        ) from None
    if not np.all(np.isfinite(pedal_arr)) or np.any(np.abs(pedal_arr) > 1):
        raise ParameterError("forward: pedal must lie in [-1, 1]")
    zeros = np.zeros_like(t)
    return _Schedule(t, zeros, zeros, np.zeros_like(t), pedal_arr, name or "pedal")


def _table(x_max: float, f: Callable[[np.ndarray], np.ndarray], points: int):
    """``f`` tabulated on ``points`` uniform points over ``[0, x_max]``: a look-up function of
    one float (linear between points, held beyond the ends) and the value at 0. Plain lists and
    closure variables: scalar look-ups in the step loop are several times faster than on
    arrays."""
    x = np.linspace(0.0, x_max, points)
    values = f(x).tolist()
    dx = x[1] - x[0]
    last = points - 1

    def at(x: float) -> float:
        s = x / dx
        if s <= 0:
            return float(values[0])
        j = int(s)
        if j >= last:
            return float(values[last])
        f = s - j
        return float(values[j] * (1 - f) + values[j + 1] * f)

    return at, float(values[0])


class _Actuators:
    """Road load, motor envelope, adhesion and brakes as the step loop reads them."""

    def __init__(self, vehicle: Vehicle, traction: Traction, sched: _Schedule):
        motor, axle, road = traction.motor, vehicle.axle, vehicle.road_load
        m = vehicle.mass_kg
        zeros = np.zeros_like(sched.t)
        # resistances: grade term per time step, level-road force tabulated on speeds
        self.f_grade = (road.force(zeros, sched.grade) - road.force(zeros, zeros)).tolist()
        v_hi = float(np.max(sched.v_ref)) * 1.3 + 5.0
        if traction.n_speed == 1 and traction.speed_row[0] > 0:
            # 10 % above the speed at the motor's speed limit
            v_lim = 1.1 * motor.max_speed_radps * float(traction.c_v[0] / traction.speed_row[0])
            v_hi = max(v_hi, v_lim + 5.0)
        self.road, self.road_0 = _table(
            v_hi, lambda v: road.force(v, np.zeros_like(v)), _TABLE_POINTS
        )
        self.w_max = motor.max_speed_radps
        self.t_max, self.t_max_0 = _table(self.w_max, motor.max_torque, _TABLE_POINTS)
        self.t_gen, self.t_gen_0 = _table(self.w_max, motor.min_torque, _TABLE_POINTS)
        self.blend, _ = _table(v_hi, vehicle.blending.factor, _BLEND_POINTS)
        c0, c1 = axle.traction_coefficients(m, sched.grade)
        self.c0 = np.asarray(np.broadcast_to(c0, sched.t.shape), dtype=float).tolist()
        self.c1 = float(np.broadcast_to(c1, sched.t.shape)[0])
        self.m = m
        self.f_fric_max = axle.mu * m * G_STANDARD

    def resistance(self, v: float, k: int) -> float:
        """Road load at speed ``v`` (m/s) and step ``k``, N (a standing vehicle: at 0)."""
        return (self.road(v) if v > EPS_V else self.road_0) + self.f_grade[k]

    def torque_range(self, w: float) -> tuple[float, float]:
        """Motor torque envelope ``(generating <= 0, motoring >= 0)`` at speed ``w``, N m."""
        if w >= self.w_max:
            return 0.0, 0.0
        if w <= 0:
            return self.t_gen_0, self.t_max_0
        return self.t_gen(w), self.t_max(w)


def _linear_maps(
    Ad: np.ndarray, b: np.ndarray, h: np.ndarray, rows: dict[str, np.ndarray]
) -> tuple[Callable[..., tuple[float, ...]], Callable[..., tuple[list[float], float]]]:
    """The step loop's two linear maps, generated for the model's state count (as
    ``dataclasses`` generates its methods): ``outputs(x)`` gives ``(row @ x for row in
    rows)`` and ``step(x, u, l)`` gives ``(Ad x + b u + h l, c_v @ that)``. Written out as plain
    float expressions they cost a fraction of numpy calls on arrays of one to a few elements;
    the sums run left to right (for one state each is exactly the product itself).
    """
    n = Ad.shape[0]
    consts: dict[str, float] = {}

    def lin(name: str, row: np.ndarray, x: str = "x") -> str:
        terms = []
        for jj in range(n):
            consts[f"{name}_{jj}"] = float(row[jj])
            terms.append(f"{name}_{jj} * {x}[{jj}]")
        return " + ".join(terms)

    out = ", ".join(lin(key, row) for key, row in rows.items())
    new = []
    for i in range(n):
        consts[f"b_{i}"], consts[f"h_{i}"] = float(b[i]), float(h[i])
        new.append(f"{lin(f'A{i}', Ad[i])} + b_{i} * u + h_{i} * l")
    src = (
        f"def outputs(x):\n    return ({out},)\n"
        f"def step(x, u, l):\n    y = [{', '.join(new)}]\n"
        f"    return y, {lin('cv', rows['cv'], 'y')}\n"
    )
    exec(src, consts)  # noqa: S102  # generated from the matrices' shape only
    return consts["outputs"], consts["step"]  # type: ignore[return-value]


@dataclass(frozen=True)
class _Dynamics:
    """The discretised driveline seen through the vehicle speed and the motor torque.

    The step loop works on plain floats (:func:`_linear_maps`): the states are few, and numpy's
    per-call cost on arrays of one to a few elements was most of the loop's time.
    """

    c_v: np.ndarray  # vehicle speed row
    vb: float  # dv per N m of motor torque over a step
    vh: float  # dv per N of resisting force over a step (< 0)
    n_speed: int  # speed states (the first ones; twist states follow)
    #: ``outputs(x)``: vehicle speed (m/s), motor speed (rad/s) and the vehicle speed after a
    #: step with no input (m/s) at state ``x``
    outputs: Callable[..., tuple[float, ...]]
    #: ``step(x, u, l)``: ``(Ad x + Bd u + Hd l, its vehicle speed m/s)``, one exact ZOH step
    #: with motor torque ``u`` (N m) and resisting force ``l`` (N)
    step: Callable[..., tuple[list[float], float]]

    @classmethod
    def of(cls, traction: Traction, dt_s: float) -> _Dynamics:
        Ad, Bd, Hd = traction.nm.discretize(dt_s)
        c_v, b, h = traction.c_v, Bd[:, traction.k], Hd[:, 0]
        rows = {"cv": c_v, "wr": traction.speed_row_full, "cf": c_v @ Ad}
        outputs, step = _linear_maps(Ad, b, h, rows)
        return cls(c_v, float(c_v @ b), float(c_v @ h), traction.n_speed, outputs, step)

    @property
    def k_f(self) -> float:
        """Contact force per N m of motor torque."""
        return -self.vb / self.vh

    def torque_for(self, v: float, a: float, dt_s: float, v_free: float, f_r: float) -> float:
        """Motor torque that takes the vehicle from ``v`` at ``a`` over one step against the
        resistance ``f_r``, N m."""
        return (v + a * dt_s - v_free - self.vh * f_r) / self.vb

    def start(self, v0: float) -> list[float]:
        """The state moving at ``v0`` m/s (least-squares over the speed states)."""
        x = np.zeros(self.c_v.size)
        if v0 > 0:
            ns = self.n_speed
            x[:ns] = v0 * np.linalg.pinv(self.c_v[None, :ns]).ravel()
        return x.tolist()


@dataclass
class _Trace:
    """The step loop's record (index 0 the initial state)."""

    X: np.ndarray  # states
    U: np.ndarray  # motor torque, N m
    FB: np.ndarray  # friction brake force, N
    FR: np.ndarray  # road load, N
    last: int  # last index reached


def _braking(
    act: _Actuators, u_eq: float, v: float, lowest: float, dyn: _Dynamics
) -> tuple[float, float]:
    """Blend a braking torque demand ``u_eq`` (< 0, N m) into regeneration, no lower than
    ``lowest`` (N m: envelope, adhesion, charge floor), and friction brakes; returns
    ``(u N m, friction brake force N)``."""
    u_cmd = max(act.blend(v if v > 0 else 0.0) * u_eq, lowest)
    return u_cmd, (u_eq - u_cmd) * dyn.vb / dyn.vh


def _steps(
    act: _Actuators,
    dyn: _Dynamics,
    sched: _Schedule,
    driver: PIDriver,
    dt_s: float,
    floor: np.ndarray,
    stop_speed_mps: float | None,
) -> _Trace:
    """The fixed-step loop: driver (PI or pedal), actuator limits, one exact ZOH step."""
    floor_l = floor.tolist()
    v_ref, v_ref_next = sched.v_ref.tolist(), sched.v_ref_next.tolist()
    pedal = None if sched.pedal is None else sched.pedal.tolist()
    zero = [0.0] * dyn.c_v.size
    x = dyn.start(v_ref[0]) if pedal is None else zero
    X, U, FB, FR = [x], [0.0], [0.0], [0.0]
    integ = 0.0
    k_f = dyn.k_f
    # bound once: attribute look-ups are a good part of a step's cost
    outputs, step, torque_for = dyn.outputs, dyn.step, dyn.torque_for
    resistance, torque_range = act.resistance, act.torque_range
    for k in range(sched.t.size - 1):
        v, w, v_free = outputs(x)
        standing = v <= EPS_V
        f_r = resistance(v, k)
        t_lo, t_hi = torque_range(w)
        # adhesion: largest acceleration the driven axle supports, then the torque for it
        c0 = act.c0[k]
        u_adh = torque_for(v, (c0 - f_r) / (act.m - act.c1), dt_s, v_free, f_r)
        u_adh = u_adh if u_adh > 0 else 0.0
        fb = 0.0
        if pedal is None:
            a_des = driver.desired_accel(v_ref[k], v_ref_next[k], v, integ, dt_s)
            u_des = torque_for(v, a_des, dt_s, v_free, f_r)
            if u_des >= 0:
                u_cmd = min(u_des, t_hi, u_adh)
                saturated = u_cmd < u_des - 1e-9
            else:
                fz_brk = c0 + act.c1 * min(a_des, 0.0)
                lowest = max(t_lo, -fz_brk / k_f, floor_l[k])
                u_cmd, fb = _braking(act, u_des, v, lowest, dyn)
                saturated = fb > act.f_fric_max
                fb = min(fb, act.f_fric_max)
            integ = driver.integrate(
                integ, v_ref[k], v, dt_s, standing=standing, saturated=saturated
            )
        elif pedal[k] >= 0:
            u_cmd = min(pedal[k] * t_hi, u_adh)
        else:
            u_eq = -(-pedal[k] * act.f_fric_max) * (-dyn.vh) / dyn.vb
            u_cmd, fb = _braking(act, u_eq, v, max(t_lo, floor_l[k]), dyn)
        # standing vehicle: static friction holds it while the drive is below the resistance
        v_next = 0.0
        if standing and k_f * u_cmd <= f_r + 1e-9:
            x = zero
            fb = f_r = 0.0
        else:
            x, v_next = step(x, u_cmd, f_r + fb)
            if v_next < 0:
                x, v_next = zero, 0.0
        X.append(x)
        U.append(u_cmd)
        FB.append(fb)
        FR.append(f_r)
        if stop_speed_mps is not None and v_next >= stop_speed_mps:
            break
    return _Trace(np.array(X), np.array(U), np.array(FB), np.array(FR), len(U) - 1)


@dataclass(frozen=True)
class _Run:
    """One pass of the loop with its electrical side."""

    n: int  # samples reached
    tr: _Trace
    v: np.ndarray  # m/s
    w_mot: np.ndarray  # rad/s, interval mean
    a: np.ndarray  # m/s^2
    p_elec: np.ndarray  # W
    bat: BatteryRun
    p_dis_max: np.ndarray  # W
    p_chg_max: np.ndarray  # W


def _electrical(
    vehicle: Vehicle, traction: Traction, sched: _Schedule, tr: _Trace, soc0: float
) -> _Run:
    n = tr.last + 1
    t, X, U = sched.t[:n], tr.X[:n], tr.U[:n]
    dt = np.diff(t)
    v = X @ traction.c_v
    w_all = X @ traction.speed_row_full
    w_mot = np.zeros_like(t)
    w_mot[1:] = 0.5 * (w_all[1:] + w_all[:-1])
    a = np.zeros_like(t)
    a[1:] = np.diff(v) / dt
    p_elec, _ = traction.motor.electrical_power(w_mot, U)
    p_elec[0] = 0.0
    run = battery_run(vehicle, dt, soc0, lambda _soc, _aux: p_elec)
    bat = vehicle.battery
    return _Run(
        n,
        tr,
        v,
        w_mot,
        a,
        p_elec,
        run,
        bat.max_discharge_power(run.soc_start),
        bat.max_charge_power(run.soc_start),
    )


def _charge_floor(traction: Traction, r: _Run, floor: np.ndarray) -> np.ndarray:
    """A torque floor from the battery's charge-power limit at the SOC of this pass (with
    the efficiency of this pass' points) where the regeneration was more than it takes."""
    U = r.tr.U[: r.n]
    eta = np.clip(traction.motor.efficiency(r.w_mot, U), 0.05, 1.0)
    lim = -(r.p_chg_max + r.bat.aux_w) / (eta * np.maximum(r.w_mot, 1e-6))
    new_floor = np.full(floor.size, -np.inf)
    new_floor[: r.n - 1] = np.where(U[1:] < 0, lim[1:], -np.inf)
    return np.maximum(floor, new_floor * (1 - 1e-3))


def _series(vehicle: Vehicle, traction: Traction, sched: _Schedule, r: _Run) -> dict:
    n, tr, bat = r.n, r.tr, r.bat
    t, grade, U, FR = sched.t[:n], sched.grade[:n], tr.U[:n], tr.FR[:n]
    m = vehicle.mass_kg
    c0, c1 = vehicle.axle.traction_coefficients(m, grade)
    j = traction.wheel_dof()
    # wheel-state torque of the motor (rigid drivelines; undefined with flexible shafts)
    q = traction.nm.input_matrix[j, traction.k] * U if j is not None else np.full_like(t, np.nan)
    return {
        "time_s": t,
        "speed_mps": r.v,
        "speed_ref_mps": sched.v_ref[:n],
        "accel_mps2": r.a,
        "grade": grade,
        "road_force_n": FR,
        "wheel_torque_nm": q,
        "motor_speed_radps": r.w_mot,
        "motor_torque_nm": U,
        "friction_brake_force_n": tr.FB[:n],
        "traction_force_n": np.where(U > 0, m * r.a + FR, 0.0),
        "traction_limit_n": c0 + c1 * r.a,
        "motor_mech_power_w": U * r.w_mot,
        "motor_elec_power_w": r.p_elec,
        "aux_power_w": bat.aux_w,
        "battery_power_w": bat.power_w,
        "battery_current_a": bat.current_a,
        "battery_voltage_v": bat.voltage_v,
        "soc": bat.soc,
    }


def forward(
    vehicle: Vehicle,
    cycle: Cycle | None = None,
    *,
    pedal=None,
    duration_s: float | None = None,
    dt_s: float = SimSettings.dt_s,
    soc_initial: float | None = None,
    driver: PIDriver | None = None,
    stop_speed_mps: float | None = None,
    name: str | None = None,
) -> SimResult:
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
        Integration step, s (default :attr:`SimSettings.dt_s`, 0.1).
    soc_initial : float, optional
        Initial SOC (default :data:`~drivelines.sim.DEFAULT_SOC_INITIAL`).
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
    SimSettings(dt_s, soc_initial)  # checks the step
    soc0 = resolve_soc_initial(vehicle, soc_initial)
    sched = _schedule(cycle, pedal, duration_s, dt_s, name)
    traction = Traction(vehicle)
    act = _Actuators(vehicle, traction, sched)
    dyn = _Dynamics.of(traction, dt_s)
    floor = np.full(sched.t.size, -np.inf)
    for attempt in range(_ATTEMPTS):
        tr = _steps(act, dyn, sched, driver or PIDriver(), dt_s, floor, stop_speed_mps)
        r = _electrical(vehicle, traction, sched, tr, soc0)
        over = -r.bat.power_w > r.p_chg_max * (1 + 1e-9) + 1e-6
        over[0] = False
        if not np.any(over) or attempt == _ATTEMPTS - 1:
            break
        # the battery cannot take this much regeneration: rerun with a torque floor
        floor = _charge_floor(traction, r, floor)
    bat, p_batt, soc = vehicle.battery, r.bat.power_w, r.bat.soc
    issues = find_issues(
        [
            ("battery_power", p_batt > r.p_dis_max * (1 + 1e-9) + 1e-6, p_batt - r.p_dis_max, "W"),
            (
                "battery_charge",
                -p_batt > r.p_chg_max * (1 + 1e-9) + 1e-6,
                -p_batt - r.p_chg_max,
                "W",
            ),
            (
                "soc_window",
                (soc < bat.soc_min - 1e-12) | (soc > bat.soc_max + 1e-12),
                np.maximum(bat.soc_min - soc, soc - bat.soc_max),
                "-",
            ),
        ],
        sched.t[: r.n],
    )
    series = _series(vehicle, traction, sched, r)
    trace = None
    extra = {"dt_s": float(dt_s)}
    if cycle is not None:
        trace = check_trace(cycle, series["time_s"], series["speed_mps"])
        extra["max_speed_error_mph"] = float(trace.max_error_mph)
    return sim_result(vehicle, sched.name, "forward", series, issues, soc0, trace, extra)
