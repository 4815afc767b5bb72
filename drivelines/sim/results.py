"""The result of one simulation run: :class:`SimResult` (time series and summary) and
:class:`Issue` (one kind of shortfall), following :class:`drivelines.results.Result`.

Result arrays share one convention: index ``k >= 1`` holds the interval ``(t[k-1], t[k]]``,
index 0 the initial state (zero power). SOC and speeds are end-of-interval values.
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from drivelines.fileio import write_atomic
from drivelines.results import jsonable
from drivelines.units import J_PER_WH, M_PER_MI

if TYPE_CHECKING:
    from drivelines.vehicle import Vehicle

__all__ = ["NO_DISTANCE_NOTE", "Issue", "SimResult", "find_issues", "sim_result", "write_atomic"]

#: Why the per-distance figures of a run that covers no distance are null.
NO_DISTANCE_NOTE = "the run covers no distance: the per-distance figures (Wh/mi, Wh/km) are null"

_DESCRIBE = {
    "motor_torque": "motor torque short",
    "motor_speed": "motor speed above limit",
    "traction": "driven-axle adhesion short",
    "battery_power": "battery power short",
    "battery_charge": "battery charge limit exceeded",
    "soc_window": "SOC outside the window",
}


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
        End time of the first affected interval, s.
    worst_time_s : float
        End time of the interval with the largest shortfall, s.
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
        """One readable line: what, by how much, when."""
        return (
            f"{_DESCRIBE[self.kind]} by up to {self.max_shortfall:.4g} {self.unit} at "
            f"t={self.worst_time_s:g} s (first at t={self.first_time_s:g} s, "
            f"{self.count} intervals)"
        )

    def to_dict(self) -> dict[str, Any]:
        """The fields as plain data."""
        return {
            "kind": self.kind,
            "count": self.count,
            "first_time_s": self.first_time_s,
            "worst_time_s": self.worst_time_s,
            "max_shortfall": self.max_shortfall,
            "unit": self.unit,
        }


def find_issues(
    checks: Iterable[tuple[str, np.ndarray, np.ndarray, str]], t: np.ndarray
) -> list[Issue]:
    """One :class:`Issue` per ``(kind, mask, amount, unit)`` check with a true mask entry.

    Index 0 (the initial state) never counts. ``t`` (s) gives the times of the intervals.
    """
    issues = []
    for kind, mask, amount, unit in checks:
        mask = np.asarray(mask, bool).copy()
        mask[0] = False
        idx = np.flatnonzero(mask)
        if idx.size == 0:
            continue
        worst = idx[np.argmax(amount[idx])]
        issues.append(
            Issue(
                kind, int(idx.size), float(t[idx[0]]), float(t[worst]), float(amount[worst]), unit
            )
        )
    return issues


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
    series: dict[str, np.ndarray]
    feasible: bool
    issues: list[Issue] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)
    trace: Any = None

    def __getitem__(self, key: str) -> np.ndarray:
        return self.series[key]

    @property
    def time_s(self) -> np.ndarray:
        """Time, s."""
        return self.series["time_s"]

    @property
    def soc(self) -> np.ndarray:
        """State of charge (-), end of each interval."""
        return self.series["soc"]

    @property
    def distance_m(self) -> float:
        """Distance driven, m (trapezoidal speed)."""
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

    def summary(self) -> dict[str, Any]:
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

        def per_mi(e: float) -> float | None:
            # no distance, no per-distance figure: null with the reason (``per_distance_note``)
            return e / dist_mi if dist_mi > 0 else None

        friction_j = np.sum(s["friction_brake_force_n"][1:] * _mean_speed(s) * np.diff(s["time_s"]))
        out = {
            "vehicle": self.vehicle,
            "cycle": self.cycle,
            "method": self.method,
            "duration_s": float(s["time_s"][-1] - s["time_s"][0]),
            "distance_mi": dist_mi,
            "distance_km": dist_m / 1000.0,
            "mass_kg": m["mass_kg"],
            "wh_per_mi": per_mi(e_batt),
            "wh_per_km": e_batt / (dist_m / 1000.0) if dist_m > 0 else None,
            "wh_per_mi_ac": per_mi(e_wall),
            "battery_energy_wh": e_batt,
            "wall_energy_wh": e_wall,
            "recharge_dc_wh": m["recharge_wh"],
            "soc_initial": float(s["soc"][0]),
            "soc_final": float(s["soc"][-1]),
            "traction_energy_wh": self.energy_wh("motor_mech_power_w", "positive"),
            "regen_energy_wh": -self.energy_wh("motor_mech_power_w", "negative"),
            "friction_brake_energy_wh": float(friction_j / J_PER_WH),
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
        if dist_m <= 0:
            out["per_distance_note"] = NO_DISTANCE_NOTE
        if self.trace is not None and not self.trace.ok:
            out["trace_first_violation_s"] = self.trace.first_violation_s
        return out

    def to_csv(self, path: str | os.PathLike[str]) -> Path:
        """Write the time series as CSV (one column per series, header with units), atomically."""
        cols = list(self.series)
        data = np.column_stack([np.asarray(self.series[c], dtype=float) for c in cols])

        def write(fh: IO[str]) -> None:
            w = csv.writer(fh)
            w.writerow(cols)
            for row in data:
                w.writerow([repr(float(x)) for x in row])

        return write_atomic(path, write)

    def to_json(self, path: str | os.PathLike[str]) -> Path:
        """Write ``{"summary": ..., "series": {...}}`` as JSON, atomically."""
        doc = {
            "summary": jsonable(self.summary()),
            "series": {k: [float(x) for x in v] for k, v in self.series.items()},
        }
        return write_atomic(path, lambda fh: json.dump(doc, fh))


def _mean_speed(s: Mapping[str, np.ndarray]) -> np.ndarray:
    v = s["speed_mps"]
    return 0.5 * (v[1:] + v[:-1])


def sim_result(
    vehicle: Vehicle,
    run_name: str,
    method: str,
    series: dict[str, np.ndarray],
    issues: list[Issue],
    soc0: float,
    trace: Any = None,
    extra: Mapping[str, Any] | None = None,
) -> SimResult:
    """The :class:`SimResult` of a run: the series plus the figures its summary needs (the
    vehicle's mass and charger, the recharge energy back to ``soc0``, the battery loss)."""
    from drivelines.sim.battery_side import battery_loss_wh, recharge_energy_wh

    meta = {
        "mass_kg": vehicle.mass_kg,
        "charger_eff": vehicle.charger_eff,
        "recharge_wh": recharge_energy_wh(vehicle, float(series["soc"][-1]), soc0),
        "battery_loss_wh": battery_loss_wh(vehicle, series, soc0),
        "soc_initial": soc0,
    }
    meta.update(extra or {})
    return SimResult(vehicle.name, run_name, method, series, not issues, issues, meta, trace)
