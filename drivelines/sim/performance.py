"""Performance: full-pedal acceleration from standstill and top speed (a forward pedal run)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from drivelines.sim.forward import forward
from drivelines.sim.settings import PerfSettings

if TYPE_CHECKING:
    from drivelines.vehicle import Vehicle

__all__ = ["performance", "tested_vehicle"]

#: 1 ft roll-out (the drag-strip convention), m.
ROLLOUT_M = 0.3048
#: Reported intervals: key -> (from, to) km/h.
MARKS = {
    "t_0_48_s": (0, 48),
    "t_0_96_s": (0, 96),
    "t_0_100_s": (0, 100),
    "t_60_100_s": (60, 100),
    "t_80_120_s": (80, 120),
}


def _crossing(t: np.ndarray, kph: np.ndarray, target_kph: float) -> float | None:
    """First time the speed reaches ``target_kph`` (linear between samples), s."""
    idx = np.flatnonzero(kph >= target_kph)
    if idx.size == 0:
        return None
    j = int(idx[0])
    if j == 0:
        return float(t[0])
    f = (target_kph - kph[j - 1]) / (kph[j] - kph[j - 1])
    return float(t[j - 1] + f * (t[j] - t[j - 1]))


def tested_vehicle(vehicle: Vehicle, load_kg: float | None) -> Vehicle:
    """The vehicle as tested: with ``load_kg`` on top of its curb mass, unless its ``m`` or
    ``load_kg`` was set explicitly (``None``: the vehicle as it is)."""
    if load_kg is not None and not ({"m", "load_kg"} & set(vehicle.overridden)):
        return vehicle.with_params(load_kg=load_kg)
    return vehicle


def performance(
    vehicle: Vehicle,
    *,
    load_kg: float | None = PerfSettings.load_kg,
    dt_s: float = PerfSettings.dt_s,
    duration_s: float = PerfSettings.duration_s,
    soc_initial: float | None = PerfSettings.soc_initial,
) -> dict[str, Any]:
    """Full-pedal acceleration from standstill, traction-limited (forward simulation).

    Parameters
    ----------
    vehicle : Vehicle
    load_kg : float or None, optional
        Load on top of the curb mass for the test, kg (default one driver, 75 kg), unless the
        vehicle's ``m`` or ``load_kg`` was set explicitly; ``None`` keeps the vehicle's mass.
    dt_s : float, optional
        Step, s (default 0.01).
    duration_s : float, optional
        Length of the run, s (default 120); the top speed is the highest speed reached.
    soc_initial : float, optional
        Initial SOC (default: the battery's ``soc_max``, a full battery).

    Defaults: :class:`~drivelines.sim.PerfSettings`.

    Returns
    -------
    dict
        ``top_speed_kph``, ``t_0_48_s``, ``t_0_96_s``, ``t_0_100_s``, ``t_60_100_s``,
        ``t_80_120_s`` (``None`` when a speed is never reached), ``mass_kg``, and the same
        times with a 1 ft roll-out subtracted (``t_0_48_rollout_s``, ...).
    """
    settings = PerfSettings(load_kg, dt_s, duration_s, soc_initial)
    vehicle = tested_vehicle(vehicle, settings.load_kg)
    soc0 = vehicle.battery.soc_max if soc_initial is None else soc_initial
    res = forward(
        vehicle, pedal=1.0, duration_s=duration_s, dt_s=dt_s, soc_initial=soc0, name="wot"
    )
    t, v = res.time_s, res.series["speed_mps"]
    kph = v * 3.6
    x = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))))
    t_roll = float(np.interp(ROLLOUT_M, x, t)) if x[-1] > ROLLOUT_M else None
    out: dict[str, Any] = {
        "vehicle": vehicle.name,
        "mass_kg": vehicle.mass_kg,
        "top_speed_kph": float(np.max(kph)),
    }
    for key, (lo, hi) in MARKS.items():
        t_hi = _crossing(t, kph, hi)
        t_lo = 0.0 if lo == 0 else _crossing(t, kph, lo)
        out[key] = None if t_hi is None or t_lo is None else t_hi - t_lo
    for key in ("t_0_48_s", "t_0_96_s", "t_0_100_s"):
        out[key.replace("_s", "_rollout_s")] = (
            None if out[key] is None or t_roll is None else out[key] - t_roll
        )
    s = res.series
    out["traction_limited_s"] = float(
        np.sum(np.diff(t) * (s["traction_force_n"][1:] >= s["traction_limit_n"][1:] * (1 - 1e-3)))
    )
    out["feasible"] = res.feasible
    out["issues"] = [i.to_dict() for i in res.issues]
    out["dt_s"] = dt_s
    return out
