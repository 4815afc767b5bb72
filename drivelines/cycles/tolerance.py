"""The EPA driver's trace tolerance (40 CFR 86.115-78(b)): does a driven trace follow a schedule?"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from drivelines.cycles.cycle import Cycle, _as_1d, _is_real
from drivelines.errors import ParameterError
from drivelines.units import MPS_PER_MPH

__all__ = ["TraceCheck", "check_trace"]


@dataclass(frozen=True)
class TraceCheck:
    """Result of :func:`check_trace`.

    Attributes
    ----------
    ok : bool
        True if every driven point lies within the tolerance band.
    max_error_mph : float
        Largest plain deviation ``|driven - schedule|`` in mph, the schedule interpolated at
        the driven times (no window, no tolerance).
    max_violation_mph : float
        Largest distance in mph by which a driven point lies outside the band; 0 when ``ok``.
    violations : list of tuple
        ``(time_s, driven_mph, lower_mph, upper_mph)`` for each point outside the band.
    tol_mph, window_s : float
        The tolerance used.
    n_points : int
        Number of driven points checked.
    schedule_name : str
    """

    ok: bool
    max_error_mph: float
    max_violation_mph: float
    violations: list[tuple[float, float, float, float]] = field(default_factory=list)
    tol_mph: float = 2.0
    window_s: float = 1.0
    n_points: int = 0
    schedule_name: str = ""

    @property
    def first_violation_s(self) -> float | None:
        """Time in s of the first violation, or None."""
        return self.violations[0][0] if self.violations else None

    def summary(self) -> str:
        """One line: pass/fail, the first violation and the largest errors."""
        rule = f"±{self.tol_mph:g} mph, ±{self.window_s:g} s"
        if self.ok:
            return (
                f"trace follows '{self.schedule_name}' within tolerance ({rule}) at all "
                f"{self.n_points} points; max |error| {self.max_error_mph:.2f} mph"
            )
        t, v, lo, hi = self.violations[0]
        return (
            f"trace leaves the '{self.schedule_name}' tolerance band ({rule}) at "
            f"{len(self.violations)} of {self.n_points} points, first at t={t:g} s "
            f"(driven {v:.2f} mph, allowed {lo:.2f}..{hi:.2f} mph); "
            f"max violation {self.max_violation_mph:.2f} mph, "
            f"max |error| {self.max_error_mph:.2f} mph"
        )


def check_trace(
    schedule: Cycle,
    time_s: npt.ArrayLike,
    speed_mps: npt.ArrayLike,
    tol_mph: float = 2.0,
    window_s: float = 1.0,
) -> TraceCheck:
    """Check a driven speed trace against a schedule with the EPA driver's trace tolerance.

    40 CFR 86.115-78(b): at any time the upper limit is ``tol_mph`` (2 mph) above the highest
    point of the schedule trace within ``window_s`` (1 s) of that time, and the lower limit
    is ``tol_mph`` below the lowest point within ``window_s``. The schedule is taken as linear
    between its samples and the window is clipped to the schedule's time span. The driven
    trace is checked at its own sample times.

    Consequences: any trace lagging or leading the schedule by less than ``window_s`` passes
    even with ``tol_mph=0``, and the limits are widest where the schedule changes speed.
    Not applied: the regulation's allowances for excursions shorter than 2 s (gear changes)
    and for low speed at full power; the check here is strict.

    Parameters
    ----------
    schedule : Cycle
        The prescribed schedule.
    time_s : array_like of float, shape (m,)
        Driven sample times in s, strictly increasing, within the schedule's time span.
    speed_mps : array_like of float, shape (m,)
        Driven speed in m/s.
    tol_mph : float, default 2.0
        Speed tolerance in mph, >= 0.
    window_s : float, default 1.0
        Time window half-width in s, >= 0.

    Returns
    -------
    TraceCheck

    Raises
    ------
    ParameterError
        On mismatched lengths, non-finite values, times not increasing or outside the
        schedule, or a negative tolerance or window.
    """
    t, v = _driven_trace(schedule, time_s, speed_mps, tol_mph, window_s)
    ts, vs = schedule.time_s, schedule.speed_mps
    vmin, vmax = _schedule_band(ts, vs, t, window_s)
    driven_mph = v / MPS_PER_MPH
    upper_mph = vmax / MPS_PER_MPH + tol_mph
    lower_mph = vmin / MPS_PER_MPH - tol_mph
    excess = np.maximum(driven_mph - upper_mph, lower_mph - driven_mph)
    outside = np.flatnonzero(excess > 1e-9)
    error_mph = np.abs(v - np.interp(t, ts, vs)) / MPS_PER_MPH
    violations = [
        (float(t[k]), float(driven_mph[k]), float(lower_mph[k]), float(upper_mph[k]))
        for k in outside
    ]
    return TraceCheck(
        ok=not violations,
        max_error_mph=float(error_mph.max()),
        max_violation_mph=float(excess[outside].max()) if violations else 0.0,
        violations=violations,
        tol_mph=float(tol_mph),
        window_s=float(window_s),
        n_points=len(t),
        schedule_name=schedule.name,
    )


def _driven_trace(
    schedule: Cycle,
    time_s: npt.ArrayLike,
    speed_mps: npt.ArrayLike,
    tol_mph: float,
    window_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The driven trace as float arrays, validated against the schedule's time span."""
    where = f"check_trace('{schedule.name}')"
    for label, value in (("tol_mph", tol_mph), ("window_s", window_s)):
        if not _is_real(value) or not math.isfinite(value) or value < 0:
            raise ParameterError(f"{where}: {label} must be a finite number >= 0, got {value!r}")
    t = _as_1d(time_s, where, "time_s", error=ParameterError)
    v = _as_1d(speed_mps, where, "speed_mps", error=ParameterError)
    if len(t) != len(v):
        raise ParameterError(
            f"{where}: time_s and speed_mps must have the same length, got {len(t)} and {len(v)}"
        )
    if len(t) == 0:
        raise ParameterError(f"{where}: empty driven trace")
    for label, arr in (("time_s", t), ("speed_mps", v)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            i = int(bad[0])
            raise ParameterError(f"{where}: {label}[{i}] is not finite, got {arr[i]}")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise ParameterError(
            f"{where}: time_s is not strictly increasing at index {i} "
            f"(t={t[i]} s after {t[i - 1]} s)"
        )
    ts = schedule.time_s
    eps_t = 1e-9 * max(1.0, abs(float(ts[-1])))
    if t[0] < ts[0] - eps_t or t[-1] > ts[-1] + eps_t:
        raise ParameterError(
            f"{where}: driven times {t[0]:g}..{t[-1]:g} s fall outside the schedule "
            f"{ts[0]:g}..{ts[-1]:g} s"
        )
    return t, v


def _schedule_band(
    ts: np.ndarray, vs: np.ndarray, t: np.ndarray, window_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest schedule speed (m/s) within ``window_s`` of each driven time."""
    # Highest/lowest schedule point within [t - w, t + w]: the interpolated ends of the
    # window plus every schedule sample inside it (the trace is linear in between).
    lo_t, hi_t = t - window_s, t + window_s
    v_lo_end = np.interp(lo_t, ts, vs)
    v_hi_end = np.interp(hi_t, ts, vs)
    vmax = np.maximum(v_lo_end, v_hi_end)
    vmin = np.minimum(v_lo_end, v_hi_end)
    i0 = np.searchsorted(ts, lo_t, side="left")
    i1 = np.searchsorted(ts, hi_t, side="right")
    for k in np.flatnonzero(i1 > i0):
        inside = vs[i0[k] : i1[k]]
        vmax[k] = max(vmax[k], inside.max())
        vmin[k] = min(vmin[k], inside.min())
    return vmin, vmax
