"""Drivability (anti-jerk) MPC on a BEV with a flexible drive shaft: scenario, plant, metrics.

The "truth" plant is the vehicle's continuous driveline ``x' = A x + B u + H F_road(v)`` with
its nonlinear road load (coast-down ``a + b v + c v^2``), integrated by exact zero-order hold
at ``fine_dt_s`` with the road force held over each fine step; the motor speed and the wheel
speed are measured at every control sample with white noise. Three controllers turn the
driver's torque request (tip-in step, then tip-out) into the motor torque, held over the
control period ``dt_s``:

- ``open_loop``: the request itself;
- ``rate_limited``: the request through a rate limiter, its rate tuned to the rise-time
  budget (the slowest rate whose rise time is within ``rise_budget`` of the open loop's);
- ``mpc``: :class:`~ems.mpc.linear.LinearMPC` on the exact discretisation of the same
  driveline, with the state and road force from :class:`~ems.mpc.kalman.SteadyKalman`;
  tracks the quasi-static acceleration of the request, penalises jerk (the rate of the
  acceleration), with the motor torque and torque-rate limits hard and a soft twist bound;
  its jerk weight tuned to the same rise-time budget.

Metrics (docs/mpc.md): peak jerk [m/s^3] over the run; rise time [s] from the tip-in until the
vehicle acceleration first covers 90 % of its step to the quasi-static acceleration (the open
loop's mean over the last two shuffle periods of the hold, one reference for all three);
twist overshoot [%] over the same quasi-static twist, relative to the twist step; constraint
violations (motor torque, torque rate, twist bound) and the QP solve times.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from drivelines.errors import ParameterError
from drivelines.model.numeric_form import zoh_step
from ems.mpc.kalman import SteadyKalman
from ems.mpc.linear import DEFAULT_SOLVER, LinearMPC
from ems.mpc.model import DiscreteModel, discretize, flexible_shafts

__all__ = ["AntijerkScenario", "antijerk_problem", "run_antijerk", "simulate_controller"]


@dataclass(frozen=True)
class AntijerkScenario:
    """The tip-in/tip-out manoeuvre and the controller settings (SI units).

    Motor torque-rate limit 20 kN·m/s (assumed: the full 444 N·m in 22 ms); noise: a 12-bit
    resolver differentiated over 10 ms (quantisation 2 pi / 4096 / 0.01 s, std = q / sqrt(12)
    = 0.044 rad/s) and 0.05 rad/s on the wheel speed (assumed).
    """

    speed_kph: float = 30.0
    torque_nm: float = 200.0
    t_tip_in_s: float = 0.3
    t_tip_out_s: float = 1.8
    t_end_s: float = 3.0
    dt_s: float = 0.01
    horizon: int = 20
    fine_dt_s: float = 1e-3
    torque_rate_nm_s: float = 20000.0
    noise_std: tuple[float, float] = (0.044, 0.05)
    twist_bound_factor: float = 1.0
    rise_budget: float = 1.2
    rise_metric: str = "rise_time_s"
    jerk_limits: tuple[float, ...] | None = None
    jerk_bisections: int = 9
    jerk_weight: float = 1e-5
    du_weight: float = 1e-7
    rate_substeps: int = 2
    solver: str = DEFAULT_SOLVER
    #: run the QP through generated, compiled C code (:meth:`LinearMPC.compile_qp`)
    codegen: bool = False
    seed: int = 0

    def __post_init__(self):
        for name in ("speed_kph", "t_end_s", "dt_s", "fine_dt_s", "torque_rate_nm_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ParameterError(f"{name}: must be finite and > 0, got {v!r}")
        if not (0 < self.t_tip_in_s < self.t_tip_out_s < self.t_end_s):
            raise ParameterError("scenario: need 0 < t_tip_in_s < t_tip_out_s < t_end_s")
        if self.rise_metric not in ("rise_time_s", "settling_time_s"):
            raise ParameterError(
                f"rise_metric: 'rise_time_s' or 'settling_time_s', got {self.rise_metric!r}"
            )
        ratio = self.dt_s / self.fine_dt_s
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ParameterError(
                f"dt_s: must be a whole multiple of fine_dt_s = {self.fine_dt_s:g} s, got {self.dt_s!r}"
            )


@dataclass
class Problem:
    """Everything one vehicle's anti-jerk comparison needs (built once)."""

    vehicle: Any
    scenario: AntijerkScenario
    model: DiscreteModel  # at dt_s
    shaft: str
    u_min: float
    u_max: float
    twist_bound: float
    substeps: int
    fine: tuple = field(repr=False, default=())
    #: damped frequency of the shuffle mode [Hz] (its modal analysis, done once)
    shuffle_hz: float = 0.0

    def _options(self, jerk_limit: float) -> dict:
        sc = self.scenario
        return dict(
            rate_weights={"a_veh": sc.jerk_weight},
            du_weight=sc.du_weight,
            u_bounds=(self.u_min, self.u_max),
            du_max=sc.torque_rate_nm_s * sc.dt_s,
            soft=[(f"dtheta_{self.shaft}", -self.twist_bound, self.twist_bound)],
            soft_rate=[("a_veh", -jerk_limit, jerk_limit)],
        )

    def mpc(self, jerk_limit: float) -> LinearMPC:
        """The anti-jerk MPC at one jerk limit [m/s³] (a soft bound on the acceleration rate;
        acceleration tracked, a small jerk and torque weight)."""
        sc, m = self.scenario, self.model
        track = {"a_veh": 1.0, m.inputs[0]: 1e-6}
        opts = self._options(jerk_limit)
        mpc = LinearMPC(
            m, sc.horizon, track, rate_substeps=sc.rate_substeps, solver=sc.solver, **opts
        )
        if sc.codegen:
            mpc.compile_qp()
        return mpc

    def initial_state(self) -> np.ndarray:
        """The state the scenario starts from: coasting at its speed, the twist settled."""
        return _initial_state(self)

    def references(self, request_nm: float, road_n: float) -> list[float]:
        """The MPC's tracked references for a torque request [N·m] against a road force [N]:
        the quasi-static vehicle acceleration [m/s²] and the request itself."""
        return [_quasi_static_accel(self, request_nm, road_n), float(request_nm)]

    def nmpc(self, jerk_limit: float):
        """The same MPC with the vehicle's coast-down road law in the prediction (ipopt;
        rate bounds at the samples only)."""
        from ems.mpc.nonlinear import NonlinearMPC

        road = self.vehicle.road_load
        coeffs = (road.a_n, road.b_n_per_mps, road.c_n_per_mps2)
        r = self.vehicle.numeric.parameters["r_wh"]
        track = {"a_veh": 1.0, self.model.inputs[0]: 1e-6}
        opts = self._options(jerk_limit)
        return NonlinearMPC(
            self.model, self.scenario.horizon, track, road=coeffs, wheel_radius_m=r, **opts
        )

    def road_law(self, x: np.ndarray) -> float:
        """The coast-down force at the wheel speed of ``x`` [N]."""
        r = self.vehicle.numeric.parameters["r_wh"]
        return float(self.vehicle.road_load.force(r * x[self.model.states.index("w_wh")]))


def antijerk_problem(vehicle, scenario: AntijerkScenario | None = None) -> Problem:
    """Check the vehicle (one traction motor, a flexible shaft) and build the problem."""
    sc = scenario or AntijerkScenario()
    nm = vehicle.numeric
    shafts = flexible_shafts(nm.states)
    if not shafts:
        raise ParameterError(f"vehicle '{vehicle.name}': has no flexible drive shaft")
    if len(nm.inputs) != 1:
        raise ParameterError(f"vehicle '{vehicle.name}': anti-jerk needs exactly one mover")
    shuffle_hz = _check_sampling(vehicle, shafts[0], sc)
    model = discretize(nm, sc.dt_s)
    u_min, u_max = _torque_envelope(vehicle, sc)
    if not u_min <= sc.torque_nm <= u_max:
        raise ParameterError(
            f"torque_nm: {sc.torque_nm:g} N·m is beyond the motor's [{u_min:g}, {u_max:g}] N·m"
        )
    k = nm.parameters[f"k_{shafts[0]}"]
    n = float(nm.speed_map[nm.inputs[0][2:]] @ _rigid_direction(nm))
    twist_bound = sc.twist_bound_factor * max(u_max, -u_min) * n / k
    Af, BHf = zoh_step(nm.A, np.hstack([nm.B, nm.H]), sc.fine_dt_s)
    return Problem(
        vehicle, sc, model, shafts[0], u_min, u_max, twist_bound,
        round(sc.dt_s / sc.fine_dt_s), (Af, BHf[:, :1], BHf[:, 1]), shuffle_hz,
    )  # fmt: skip


#: Samples per period of the shuffle mode the control period must give (Nyquist is 2; the
#: default 10 ms gives 14 on spark_ev_flexible), and the truth plant's step (the jerk metric).
CONTROL_SAMPLES_PER_PERIOD = 4
TRUTH_SAMPLES_PER_PERIOD = 10


def _check_sampling(vehicle, shaft: str, sc: AntijerkScenario) -> float:
    """Refuse, before anything is solved, a shaft whose shuffle mode the control period or the
    simulation step cannot resolve, or that has no shuffle mode at all (overdamped); returns
    the shuffle mode's damped frequency [Hz]."""
    nm = vehicle.numeric
    mode = vehicle.model.modal(nm.parameters).shuffle
    if mode is None:
        raise ParameterError(
            f"vehicle '{vehicle.name}': the shaft '{shaft}' has no oscillatory (shuffle) mode at "
            f"these parameters (k_{shaft} = {nm.parameters[f'k_{shaft}']:g} N·m/rad, "
            f"c_{shaft} = {nm.parameters[f'c_{shaft}']:g} N·m·s/rad: overdamped), so there is "
            "no shuffle for an anti-jerk controller to damp"
        )
    f_hz = mode.damped_frequency_hz
    period = 1.0 / f_hz
    if sc.fine_dt_s > period / TRUTH_SAMPLES_PER_PERIOD:
        raise ParameterError(
            f"vehicle '{vehicle.name}': the shuffle mode at {f_hz:.4g} Hz is faster than the "
            f"{sc.fine_dt_s * 1e3:g} ms simulation step resolves (at least "
            f"{TRUTH_SAMPLES_PER_PERIOD} samples per period); a shaft this stiff "
            f"(k_{shaft} = {nm.parameters[f'k_{shaft}']:g} N·m/rad) is effectively rigid for a "
            "tip-in"
        )
    if sc.dt_s > period / CONTROL_SAMPLES_PER_PERIOD:
        steps = int(period / CONTROL_SAMPLES_PER_PERIOD / sc.fine_dt_s + 1e-9)
        raise ParameterError(
            f"dt_s: the control period {sc.dt_s * 1e3:g} ms gives {period / sc.dt_s:.1f} samples "
            f"per period of the shuffle mode at {f_hz:.4g} Hz; at least "
            f"{CONTROL_SAMPLES_PER_PERIOD} are needed: --dt {steps * sc.fine_dt_s:g} or less"
        )
    return f_hz


def _torque_envelope(vehicle, sc: AntijerkScenario) -> tuple[float, float]:
    """The motor's torque limits [N·m] at the highest speed of the scenario: the start speed
    plus the quasi-static acceleration of the request over the hold (the power limit binds
    above its corner speed)."""
    nm = vehicle.numeric
    r = nm.parameters["r_wh"]
    q = _rigid_direction(nm)
    n = float(nm.speed_map[nm.inputs[0][2:]] @ q)
    v0 = sc.speed_kph / 3.6
    j_tot = float(q @ nm.mass_matrix @ q)
    accel = r * (n * sc.torque_nm - r * float(vehicle.road_load.force(v0))) / j_tot
    v_top = v0 + max(accel, 0.0) * (sc.t_tip_out_s - sc.t_tip_in_s)
    w_motor = n * v_top / r
    motor = vehicle.motor
    return float(motor.min_torque(w_motor)), float(motor.max_torque(w_motor))


def _request(sc: AntijerkScenario, t: np.ndarray) -> np.ndarray:
    return np.where((t >= sc.t_tip_in_s) & (t < sc.t_tip_out_s), sc.torque_nm, 0.0)


def _initial_state(pb: Problem) -> np.ndarray:
    """Coasting at the scenario speed with the twist settled (2 s pre-roll at zero torque)."""
    nm, r = pb.vehicle.numeric, pb.vehicle.numeric.parameters["r_wh"]
    w = pb.scenario.speed_kph / 3.6 / r
    x = np.zeros(nm.A.shape[0])
    x[: nm.mass_matrix.shape[0]] = w
    Af, Bf, Hf = pb.fine
    road = pb.vehicle.road_load
    for _ in range(round(2.0 / pb.scenario.fine_dt_s)):
        x = Af @ x + Hf * float(road.force(r * x[nm.states.index("w_wh")]))
    return x


def _mpc_controller(
    pb: Problem, jerk_limit: float, x_true0: np.ndarray, y0: np.ndarray, nonlinear: bool = False
):
    """The MPC + Kalman filter as ``control(k, y, u_prev, request) -> u`` and its MPC and log.

    It starts as a real controller would: the speeds from the first measurement, twist and
    road force unknown (0); the filter converges before the tip-in."""
    nm, sc = pb.vehicle.numeric, pb.scenario
    mpc: Any = pb.nmpc(jerk_limit) if nonlinear else pb.mpc(jerk_limit)
    mpc.record = True
    kf = SteadyKalman(pb.model, ("w_mot", "w_wh"), sc.noise_std)
    nq = nm.mass_matrix.shape[0]
    meas = np.array([pb.model.output(n)[0] for n in ("w_mot", "w_wh")])
    x_start = np.zeros_like(x_true0)
    x_start[:nq] = np.linalg.lstsq(meas[:, :nq], y0, rcond=None)[0]
    kf.reset(x_start, 0.0)
    estimates: list[np.ndarray] = []

    def control(y: np.ndarray, u_prev: float, request: float) -> float:
        xh, lh = kf.update(y)
        estimates.append(xh)
        a_ref = _quasi_static_accel(pb, request, lh)
        # the nonlinear MPC takes the residual beyond its road law (grade, model error)
        l_mpc = lh - pb.road_law(xh) if nonlinear else lh
        u = float(mpc.step(xh, [u_prev], l_mpc, [a_ref, request])[0])
        kf.predict([u])
        return u

    return control, mpc, estimates


def simulate_controller(pb: Problem, kind: str, *, rate_nm_s=None, jerk_limit=None) -> dict:
    """One closed-loop run of ``kind`` (``open_loop``, ``rate_limited`` at ``rate_nm_s``
    [N·m/s], ``mpc`` or ``nmpc`` (ipopt) at ``jerk_limit`` [m/s³]) on the truth plant: time
    series (SI), counters."""
    sc, nm = pb.scenario, pb.vehicle.numeric
    r = nm.parameters["r_wh"]
    iw, ith = nm.states.index("w_wh"), nm.states.index(f"dtheta_{pb.shaft}")
    n_ctrl = round(sc.t_end_s / sc.dt_s)
    req = _request(sc, np.arange(n_ctrl) * sc.dt_s)
    Af, Bf, Hf = pb.fine
    road = pb.vehicle.road_load
    rng = np.random.default_rng(sc.seed)
    meas = np.array([pb.model.output(n)[0] for n in ("w_mot", "w_wh")])
    x = _initial_state(pb)
    mpc, estimates, control = None, [], None
    if kind in ("mpc", "nmpc"):
        y0 = meas @ x + rng.normal(0.0, sc.noise_std)
        control, mpc, estimates = _mpc_controller(pb, jerk_limit, x, y0, kind == "nmpc")
    u, twist_true = 0.0, []
    fine_x, fine_u, fine_l = [], [], []
    u_ctrl = np.zeros(n_ctrl)
    for k in range(n_ctrl):
        y = meas @ x + rng.normal(0.0, sc.noise_std)
        if control is not None:
            twist_true.append(x[ith])
            u = control(y, u, req[k])
        elif kind == "rate_limited":
            step = rate_nm_s * sc.dt_s
            u = u + float(np.clip(req[k] - u, -step, step))
        else:
            u = req[k]
        u_ctrl[k] = u
        for _ in range(pb.substeps):
            lf = float(road.force(r * x[iw]))
            fine_x.append(x)
            fine_u.append(u)
            fine_l.append(lf)
            x = Af @ x + Bf[:, 0] * u + Hf * lf
    X, U, L = np.array(fine_x), np.array(fine_u), np.array(fine_l)
    accel = r * (X @ nm.A[iw] + nm.B[iw, 0] * U + nm.H[iw, 0] * L)
    t = np.arange(len(U)) * sc.fine_dt_s
    return {
        "t": t,
        "request": _request(sc, t),
        "u": U,
        "u_ctrl": u_ctrl,
        "accel": accel,
        "jerk": np.gradient(accel, sc.fine_dt_s),
        "twist": X[:, ith],
        "shaft_torque": X @ pb.model.output(f"T_{pb.shaft}")[0],
        "twist_est_error": np.array([e[ith] for e in estimates]) - np.array(twist_true),
        "solve_times_s": np.array(mpc.solve_times_s if mpc else []),
        "mpc": mpc,
        "fallbacks": mpc.fallbacks if mpc else 0,
    }


def _rigid_direction(nm) -> np.ndarray:
    """Speeds of the rigid motion (no twist rate), the wheel speed 1: the kernel of the twist
    rows of ``A``."""
    from scipy.linalg import null_space

    nq = nm.mass_matrix.shape[0]
    rows = [nm.A[i, :nq] for i, s in enumerate(nm.states) if s.startswith("dtheta_")]
    q = null_space(np.array(rows))[:, 0]
    return q / q[nm.states.index("w_wh")]


def _quasi_static_accel(pb: Problem, torque_nm: float, road_n: float) -> float:
    """The rigid-body acceleration of a motor torque against a road force [m/s²]."""
    nm = pb.vehicle.numeric
    r = nm.parameters["r_wh"]
    q = _rigid_direction(nm)
    n = float(nm.speed_map[nm.inputs[0][2:]] @ q)
    j_tot = float(q @ nm.mass_matrix @ q)
    return r * (n * torque_nm - r * road_n) / j_tot


def metrics(pb: Problem, run: dict, reference: dict) -> dict:
    """Peak jerk, rise time, twist overshoot and violations of one run (module docstring)."""
    sc = pb.scenario
    t, a, tw = run["t"], run["accel"], run["twist"]
    f_d = pb.shuffle_hz
    before = t < sc.t_tip_in_s
    hold = (t >= sc.t_tip_in_s) & (t < sc.t_tip_out_s)
    window = hold & (t >= sc.t_tip_out_s - 2.0 / f_d)
    ref = reference or run
    a0, a_qs = float(a[before][-1]), float(np.mean(ref["accel"][window]))
    tw0, tw_qs = float(tw[before][-1]), float(np.mean(ref["twist"][window]))
    reached = np.nonzero(hold & (a - a0 >= 0.9 * (a_qs - a0)))[0]
    rise = float(t[reached[0]] - sc.t_tip_in_s) if reached.size else float("inf")
    inside = np.abs(a - a_qs) <= 0.1 * abs(a_qs - a0)
    out_idx = np.nonzero(hold & ~inside)[0]
    settle = float(t[out_idx[-1]] + sc.fine_dt_s - sc.t_tip_in_s) if out_idx.size else 0.0
    du = np.diff(np.concatenate([[0.0], run["u_ctrl"]]))
    tol = 1e-6
    violations = {
        "motor_torque": int(
            np.sum((run["u_ctrl"] > pb.u_max + tol) | (run["u_ctrl"] < pb.u_min - tol))
        ),
        "torque_rate": int(np.sum(np.abs(du) > sc.torque_rate_nm_s * sc.dt_s * (1 + tol))),
        "twist_bound": int(np.sum(np.abs(tw) > pb.twist_bound * (1 + tol))),
    }
    return {
        "peak_jerk_mps3": float(np.max(np.abs(run["jerk"]))),
        "accel_step_mps2": a_qs - a0,
        "rise_time_s": rise,
        "settling_time_s": settle,
        "twist_overshoot_pct": 100.0 * (float(np.max(tw[hold])) - tw_qs) / (tw_qs - tw0),
        "violations": violations,
    }


def _tune_rate(pb: Problem, budget_s: float) -> tuple[float, dict, dict]:
    """The slowest rate limit [N·m/s] whose rise (or settling) time is within ``budget_s``
    (bisection)."""
    ol = simulate_controller(pb, "open_loop")
    lo, hi = 100.0, pb.scenario.torque_rate_nm_s  # the fastest is the actuator's own limit
    best = hi
    for _ in range(14):
        mid = np.sqrt(lo * hi)
        run = simulate_controller(pb, "rate_limited", rate_nm_s=mid)
        if metrics(pb, run, ol)[pb.scenario.rise_metric] <= budget_s:
            best, hi = mid, mid
        else:
            lo = mid
    run = simulate_controller(pb, "rate_limited", rate_nm_s=best)
    return best, run, ol


def run_antijerk(vehicle, scenario: AntijerkScenario | None = None, progress=None) -> dict:
    """The three controllers on one vehicle, tuned to the same rise-time budget (SI units).

    Returns the figures (``peak_jerk_mps3``, ``rise_time_s``, ``twist_overshoot_pct``, ... each
    ``{open_loop, rate_limited, mpc}``), the solve times, the tuning and the runs themselves.
    """
    pb = antijerk_problem(vehicle, scenario)
    sc = pb.scenario
    ol = simulate_controller(pb, "open_loop")
    m_ol = metrics(pb, ol, ol)
    key = sc.rise_metric
    budget = sc.rise_budget * m_ol[key]
    rate, rl, _ = _tune_rate(pb, budget)
    tried: list[dict] = []
    runs_tried: list[tuple[float, dict, dict]] = []  # (limit, metrics, run)

    def attempt(frac: float) -> bool:  # a jerk limit as a fraction of the open loop's peak
        lim = frac * m_ol["peak_jerk_mps3"]
        run = simulate_controller(pb, "mpc", jerk_limit=lim)
        m = metrics(pb, run, ol)
        tried.append({"jerk_limit_mps3": lim, "peak_jerk_mps3": m["peak_jerk_mps3"], key: m[key]})
        runs_tried.append((lim, m, run))
        if progress:
            progress(lim)
        return m[key] <= budget

    if sc.jerk_limits is not None:
        for frac in sc.jerk_limits:
            attempt(frac)
    else:  # bisection on the limit, as for the rate limiter (the time grows as it tightens)
        lo, hi = 0.02, 1.2
        attempt(hi)
        for _ in range(sc.jerk_bisections):
            mid = float(np.sqrt(lo * hi))
            lo, hi = (lo, mid) if attempt(mid) else (mid, hi)
    within = [r for r in runs_tried if r[1][key] <= budget]
    # the lowest peak jerk within the budget; none within it: the fastest, reported as such
    chosen = (
        min(within, key=lambda r: r[1]["peak_jerk_mps3"])
        if within
        else min(runs_tried, key=lambda r: r[1][key])
    )
    runs = {"open_loop": ol, "rate_limited": rl, "mpc": chosen[2]}
    ms = {"open_loop": m_ol, "rate_limited": metrics(pb, rl, ol), "mpc": chosen[1]}
    a_step = m_ol["accel_step_mps2"]
    return {"problem": pb, "runs": runs, "metrics": ms, "rate_nm_s": rate, "accel_step_mps2": a_step,
            "jerk_limit_mps3": chosen[0], "tried": tried, "rise_budget_s": budget}  # fmt: skip


def _codegen_report(mpc) -> dict:
    """Whether the chosen MPC ran generated code, and why not."""
    res = getattr(mpc, "codegen", None)
    if res is None:
        return {"requested": False, "compiled": False, "note": None}
    return {"requested": True, "compiled": bool(res.compiled), "note": res.note}


def summary(out: dict) -> dict:
    """The JSON figures of :func:`run_antijerk` (SI units, goal verdicts)."""
    pb, ms, sc = out["problem"], out["metrics"], out["problem"].scenario
    kinds = ("open_loop", "rate_limited", "mpc")

    def shape(key):
        return {k: ms[k][key] for k in kinds}

    st = out["runs"]["mpc"]["solve_times_s"] * 1e3
    st_min = out["runs"]["mpc"]["mpc"].retime(5) * 1e3
    ol, mp = ms["open_loop"], ms["mpc"]
    err = out["runs"]["mpc"]["twist_est_error"]
    half = err[len(err) // 2 :]
    reduction = 1.0 - mp["peak_jerk_mps3"] / ol["peak_jerk_mps3"]
    key = sc.rise_metric
    violations = sum(mp["violations"].values())
    # no controller can beat a ramp: covering 90 % of the step by the budget needs this jerk
    a_step = out["accel_step_mps2"]
    bound = 0.9 * abs(a_step) / out["rise_budget_s"] if key == "rise_time_s" else None
    return {
        "vehicle": pb.vehicle.name,
        "shaft": pb.shaft,
        "dt_s": sc.dt_s,
        "horizon": sc.horizon,
        "solver": sc.solver,
        "codegen": _codegen_report(out["runs"]["mpc"]["mpc"]),
        "scenario": {
            "speed_kph": sc.speed_kph,
            "torque_nm": sc.torque_nm,
            "t_tip_in_s": sc.t_tip_in_s,
            "t_tip_out_s": sc.t_tip_out_s,
            "torque_rate_limit_nm_s": sc.torque_rate_nm_s,
            "motor_torque_limits_nm": [pb.u_min, pb.u_max],
            "twist_bound_rad": pb.twist_bound,
            "noise_std_rad_s": list(sc.noise_std),
        },  # fmt: skip
        "peak_jerk_mps3": shape("peak_jerk_mps3"),
        "rise_time_s": shape("rise_time_s"),
        "settling_time_s": shape("settling_time_s"),
        "twist_overshoot_pct": shape("twist_overshoot_pct"),
        "violations": {k: ms[k]["violations"] for k in kinds},
        "constraint_violations": violations,
        "fallbacks": out["runs"]["mpc"]["fallbacks"],
        "solve_time_ms_median": float(np.median(st)),
        "solve_time_ms_max": float(np.max(st)),
        "solve_time_ms_p99": float(np.percentile(st, 99)),
        "solve_time_ms_repeat": {"median": float(np.median(st_min)), "max": float(np.max(st_min))},
        "solve_steps": int(st.size),
        "twist_estimate_rms_error_rad": float(np.sqrt(np.mean(half**2))),
        "tuning": {
            "budget_metric": key,
            "budget_s": out["rise_budget_s"],
            "rate_limit_nm_s": out["rate_nm_s"],
            "mpc_jerk_limit_mps3": out["jerk_limit_mps3"],
            "mpc_tried": out["tried"],
        },  # fmt: skip
        "peak_jerk_bound_at_budget_mps3": bound,
        "goals": {
            "jerk_reduction_pct": 100.0 * reduction,
            "jerk_reduction_ge_50pct": bool(reduction >= 0.5),
            f"{key}_within_budget": bool(mp[key] <= out["rise_budget_s"] + 1e-12),
            "no_violations": violations == 0,
            "solve_median_le_0.1ms": bool(np.median(st) <= 0.1),
            "solve_max_le_0.5ms": bool(np.max(st) <= 0.5),
            "solve_repeat_max_le_0.5ms": bool(np.max(st_min) <= 0.5),
        },
    }
