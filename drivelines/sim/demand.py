"""The exogenous demand of a vehicle on a cycle: what the drive asks of the DC bus, step by step.

:func:`traction_demand` runs the compiled driveline backward over the cycle (wheel -> mover speeds
and torques through the speed map and mass matrix, motor maps, brake blending) and keeps the
traction-side electrical power of every step. When the vehicle cannot follow the schedule exactly
(a few seconds of motor torque or traction short, as the BEVx on US06), the forward simulation's
driver follows it as closely as the powertrain allows; the demand is accepted when the driven
trace keeps the EPA tolerance (±2 mph within 1 s) and the shortfall is kept in ``trace_note``.
Nothing downstream (plant, strategies, DP) re-derives it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from drivelines.errors import InfeasibleError, ParameterError

__all__ = ["TractionDemand", "traction_demand", "manoeuvre_power"]

#: Issues of the backward run that concern the battery only: the demand is the drive's, the
#: battery side is the plant's (its own step and SOC window).
_BATTERY_SIDE = ("soc_window", "battery_power", "battery_charge")


@dataclass(frozen=True)
class TractionDemand:
    """Per-step traction demand of one vehicle on one cycle.

    Attributes
    ----------
    cycle_name : str
    time_s : ndarray (n + 1,)
        Sample times, s.
    speed_mps : ndarray (n + 1,)
        Vehicle speed at the samples (the schedule, or the driven trace), m/s.
    dt_s : ndarray (n,)
        Step lengths, s.
    accel_mps2 : ndarray (n,)
        Mean acceleration of each step, m/s².
    traction_w : ndarray (n,)
        Traction electrical power of each step at the DC bus (motor side, no auxiliaries), W,
        positive = drawn from the bus.
    distance_m : float
        Distance of the cycle (trapezoidal), m.
    trace_note : str
        Empty when the schedule is followed exactly, else the shortfall and the trace error.
    """

    cycle_name: str
    time_s: NDArray[np.float64]
    speed_mps: NDArray[np.float64]
    dt_s: NDArray[np.float64]
    accel_mps2: NDArray[np.float64]
    traction_w: NDArray[np.float64]
    distance_m: float
    trace_note: str = ""

    @property
    def n_steps(self) -> int:
        """Number of steps (samples - 1)."""
        return int(self.dt_s.size)


def traction_demand(vehicle, cycle, soc_initial: float) -> TractionDemand:
    """The traction demand of ``vehicle`` on ``cycle`` (see the module docstring).

    Parameters
    ----------
    vehicle : Vehicle
        Any vehicle (its auxiliary load is not part of the traction demand).
    cycle : Cycle
        The drive cycle.
    soc_initial : float
        SOC the backward run starts from (the battery-side limits of the drive), fraction.

    Returns
    -------
    TractionDemand

    Raises
    ------
    InfeasibleError
        The vehicle cannot keep the driven trace within the EPA tolerance (the message names the
        cycle, the shortfall and the trace error).
    ParameterError
        The cycle's time does not increase strictly.
    """
    from drivelines.budget import check_steps
    from drivelines.cycles import check_trace
    from drivelines.sim import backward, forward

    n = np.asarray(cycle.time_s).size - 1  # the plant's arrays: steps x engine speeds
    check_steps(
        "energy", n, f"energy problem of cycle '{cycle.name}' ({n} steps)", "a shorter cycle"
    )
    drive = vehicle.with_params(aux_w=0.0)
    res = backward(drive, cycle, soc_initial=soc_initial, strict=False)
    serious = [i for i in res.issues if i.kind not in _BATTERY_SIDE]
    t = np.asarray(cycle.time_s, float)
    note = ""
    if not serious:
        traction = np.asarray(res["motor_elec_power_w"], float)[1:]
        speed = np.asarray(res["speed_mps"], float)
    else:
        fwd = forward(drive, cycle, soc_initial=soc_initial)
        trace = check_trace(cycle, fwd["time_s"], fwd["speed_mps"])
        shortfall = "; ".join(i.describe() for i in serious)
        if not trace.ok:
            raise InfeasibleError(
                f"cycle '{cycle.name}' is beyond the powertrain: "
                f"{shortfall}; the driven trace leaves the EPA tolerance "
                f"({trace.summary()})"
            )
        tf = np.asarray(fwd["time_s"], float)
        p = fwd["motor_elec_power_w"]
        energy = np.concatenate(([0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(tf))))
        traction = np.diff(np.interp(t, tf, energy)) / np.diff(t)
        speed = np.interp(t, tf, np.asarray(fwd["speed_mps"], float))
        note = (
            f"schedule not followable exactly ({shortfall}); driven within the EPA "
            f"tolerance, max error {trace.max_error_mph:.2f} mph"
        )
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise ParameterError("cycle time must increase strictly")
    distance = float(np.sum(0.5 * (speed[1:] + speed[:-1]) * dt))
    return TractionDemand(cycle.name, t, speed, dt, np.diff(speed) / dt, traction, distance, note)


class _HeldSoc:
    """The vehicle's own battery seen at one SOC: every table, limit and method is the
    battery's, only Coulomb counting returns 0, so the SOC stays where the run starts."""

    def __init__(self, battery) -> None:
        self._battery = battery

    def __getattr__(self, name: str):
        return getattr(self._battery, name)

    def soc_derivative(self, current_a) -> NDArray[np.float64]:
        return np.zeros(np.shape(current_a))


def manoeuvre_power(vehicle, cycle, soc: float) -> NDArray[np.float64]:
    """Traction electrical power at every sample of a cycle of independent manoeuvres, W.

    A synthetic cycle stitched from separate manoeuvres (R-ECMS's constant-deceleration stops,
    :class:`ems.strategies.recms.RegenPredictor`) jumps between them, and those jumps are
    neither driveable nor part of the question: each manoeuvre starts at ``soc``. The backward
    run therefore sees the vehicle's own battery held at ``soc`` (its charge and discharge
    limits at that SOC, no SOC drift from one manoeuvre to the next), no auxiliary load, and
    no shortfall check. Works for any battery (bundled pack or cell parameters).

    Parameters
    ----------
    vehicle : Vehicle
    cycle : Cycle
        The stitched manoeuvres.
    soc : float
        SOC at which the battery-side limits act, fraction.

    Returns
    -------
    ndarray
        Motor-side electrical power per sample (first sample 0), W, positive = drawn.
    """
    from dataclasses import replace

    from drivelines.sim import backward

    drive = vehicle.with_params(aux_w=0.0)
    held = replace(drive, battery=_HeldSoc(drive.battery))
    res = backward(held, cycle, soc_initial=soc, strict=False)
    return np.asarray(res["motor_elec_power_w"], float)
