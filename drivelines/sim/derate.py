"""How far a derated vehicle lags its trace: the limit between a derate and an infeasible run.

The plant's safety layer (:meth:`drivelines.sim.plant.Plant.settle`) derates the vehicle when no
choice keeps the SOC window; :func:`check_followable` decides whether the derated vehicle still
follows the cycle within the EPA driver's trace tolerance (±2 mph within ±1 s,
:func:`drivelines.cycles.check_trace`), and raises :class:`InfeasibleError` with where and by
how much when it does not.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from drivelines.cycles.tolerance import check_trace
from drivelines.errors import InfeasibleError

__all__ = ["check_followable", "derate_report"]


# long: one sequential estimate (the deficit carried from step to step) and its messages
def check_followable(
    plant: Any, shortfall_w: ArrayLike, baseline_w: ArrayLike | None = None
) -> None:
    """Raise :class:`InfeasibleError` when a derate ``shortfall_w`` [W per step] is too much.

    The limit is the EPA driver's trace tolerance (±2 mph within ±1 s,
    :func:`drivelines.cycles.check_trace`) applied to an estimate of the derated vehicle's
    speed. The deficit at the bus times the share that would have reached the wheels
    (road load and inertia of the trace over the bus power) accumulates over the derated
    steps; it is paid back by the braking energy of the trace (a slower vehicle brakes
    less), by the APU's spare power beyond the demand at steps not derated (the vehicle
    catches up) and by the power a slower vehicle does not need (``P = F v``); it is
    taken from the kinetic energy, ``v_driven = sqrt(v² - 2 E / m)`` (the mass without
    rotating inertia, which overestimates the lag).

    Where the auxiliary load alone exceeds the APU's largest output and the battery
    cannot cover it (a shortfall beyond the step's traction power), no derate helps:
    the auxiliaries cannot be supplied. A short shortfall of that kind (a start's cranking
    step) counts with the traction deficit instead.

    ``baseline_w`` [W per step], the plant's static derate (demand beyond the battery at
    ``soc_min`` plus the APU at full power, which every controller and the DP share; the
    demand's own trace check accepted the cycle), is not held against the run: the trace
    estimate uses the shortfall beyond it, the auxiliary check the whole shortfall.
    """

    short = np.asarray(shortfall_w, float)
    if not np.any(short > 0):
        return
    name = getattr(plant.vehicle, "name", "vehicle")
    cyc = getattr(plant.cycle, "name", "cycle")
    t_end = np.cumsum(plant.dt_s)
    p_apu = float(np.max(plant.apu.power_w)) if plant.has_apu else 0.0
    aux_short = short - np.maximum(plant.traction_w, 0.0)
    bad = np.flatnonzero((aux_short > 1e-6 * np.maximum(1.0, short)) & (plant.aux_w > p_apu))
    if bad.size:
        k = int(bad[0])
        raise InfeasibleError(
            f"'{name}' on '{cyc}': at t = {t_end[k]:g} s the powertrain cannot supply the "
            f"auxiliary load of {plant.aux_w[k] / 1e3:.1f} kW even with the vehicle derated "
            f"to no traction: {aux_short[k] / 1e3:.1f} kW short (SOC window "
            f"[{plant.soc_min:g}, {plant.soc_max:g}] exhausted, APU at most "
            f"{p_apu / 1e3:.1f}"
            f" kW)"
        )
    mass = float(plant.vehicle.mass_kg)
    v = np.asarray(plant.speed_mps, float)
    # what pays the deficit back: the braking energy a slower vehicle does not need and
    # the APU's spare power beyond the demand (the APU alone delivers it at any SOC)
    requested = plant.traction_w + plant.aux_w
    # (no spare APU power at a step derated itself: the APU did not have it there)
    spare = np.where(short > 0, 0.0, np.maximum(p_apu - requested, 0.0))
    braking = np.maximum(-plant.traction_w, 0.0) + spare
    share, p_wheel = _wheel_share(plant)
    if baseline_w is not None:
        short = np.maximum(short - np.asarray(baseline_w, float), 0.0)
    deficit = 0.0
    v_est = v.copy()
    lag_j = np.zeros(short.size)
    for k, (s, b, pw, dt) in enumerate(
        zip(
            (short * share).tolist(),
            braking.tolist(),
            p_wheel.tolist(),
            plant.dt_s.tolist(),
            strict=True,
        )
    ):
        # the slower vehicle needs less power at the same force (P = F v)
        slower = max(pw, 0.0) * (1.0 - v_est[k] / v[k]) if v[k] > 0 else 0.0
        deficit = max(0.0, deficit + (s - b - slower) * dt)
        v_est[k + 1] = math.sqrt(max(0.0, v[k + 1] ** 2 - 2.0 * deficit / mass))
        deficit = min(deficit, 0.5 * mass * v[k + 1] ** 2)  # at most: standing still
        lag_j[k] = deficit
    check = check_trace(plant.cycle, plant.demand.time_s, v_est)
    if check.ok:
        return
    t_bad, driven, low, _ = check.violations[0]
    k = min(int(np.searchsorted(t_end, t_bad - 1e-9)), short.size - 1)
    raise InfeasibleError(
        f"'{name}' cannot follow '{cyc}' within the EPA trace tolerance (±2 mph, ±1 s): "
        f"the demand exceeds the battery inside its SOC window [{plant.soc_min:g}, "
        f"{plant.soc_max:g}] plus the APU; at t = {t_bad:g} s the vehicle derated is "
        f"estimated at {driven:.1f} mph, {low - driven:.1f} mph below the band "
        f"({lag_j[k] / 3600.0:.0f} Wh short by then, "
        f"{float(np.sum(short * plant.dt_s)) / 3600.0:.0f} Wh over the cycle)"
    )


def _wheel_share(plant: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Share of the traction power at the bus that reaches the wheels, per step (the
    road-load and inertial power of the trace over the bus power, in [0.5, 1]; 1 where
    the estimate does not apply: the drive's losses are not part of the lag), and that
    wheel power [W]."""
    road = getattr(plant.vehicle, "road_load", None)
    if road is None or not hasattr(road, "force"):
        return np.ones(plant.n_steps), np.zeros(plant.n_steps)
    v = np.asarray(plant.speed_mps, float)
    v_mid = 0.5 * (v[1:] + v[:-1])
    grade = np.asarray(getattr(plant.cycle, "grade", 0.0), float)
    g_mid = 0.5 * (grade[1:] + grade[:-1]) if grade.ndim and grade.size == v.size else 0.0
    p_wheel = (float(plant.vehicle.mass_kg) * plant.accel_mps2 + road.force(v_mid, g_mid)) * v_mid
    bus = plant.traction_w
    share = np.where(bus > 0, p_wheel / np.where(bus > 0, bus, 1.0), 1.0)
    share = np.clip(np.where(np.isfinite(share), share, 1.0), 0.5, 1.0)
    return share, np.where(np.isfinite(p_wheel), p_wheel, 0.0)


def derate_report(plant: Any, extra_w: ArrayLike | None = None, check: bool = True) -> dict:
    """The derate of a run on ``plant``: its static ``shortfall_w`` plus the run's own
    ``extra_w`` [W per step]; :func:`check_followable` first unless ``check`` is false.

    Returns ``derated_wh``, ``derated_steps``, ``derate_first_s`` (end of the first derated
    step, or None) and ``derate_max_kw``.
    """
    total = plant.shortfall_w.copy()
    if extra_w is not None:
        total = total + np.asarray(extra_w, float)
    if check:
        check_followable(plant, total, plant.shortfall_w)
    hit = np.flatnonzero(total > 0)
    t_end = np.cumsum(plant.dt_s)
    return {
        "derated_wh": float(np.sum(total * plant.dt_s)) / 3600.0,
        "derated_steps": int(hit.size),
        "derate_first_s": float(t_end[hit[0]]) if hit.size else None,
        "derate_max_kw": float(np.max(total)) / 1e3 if total.size else 0.0,
    }
