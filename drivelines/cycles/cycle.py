"""The drive-cycle type: a speed-versus-time schedule, its statistics and transformations.

Everything inside is SI: time in s, speed in m/s, distance in m. Values in other units carry the
unit in their name (``distance_mi``, ``max_speed_mph``) and are converted only at the edges.
Road grade is the dimensionless fraction rise/run, as in FASTSim (``0.02`` is a 2 % climb).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drivelines.cycles.files import write_cycle_csv
from drivelines.errors import ParameterError
from drivelines.units import M_PER_MI, MPS_PER_KPH, MPS_PER_MPH

__all__ = ["STANDSTILL_MPS", "Cycle"]

#: Speeds at or below this value (m/s) count as standstill for ``stops`` and ``idle_fraction``.
#: The smallest non-zero speed in the EPA schedules is 0.1 mph (0.0447 m/s).
STANDSTILL_MPS = 0.01

# numpy >= 2.0 has trapezoid; 1.26 (allowed by pyproject) only trapz (gone from numpy 2.4)
_TRAPEZOID_NAMES = ("trapezoid", "trapz")
_trapezoid = next(getattr(np, n) for n in _TRAPEZOID_NAMES if hasattr(np, n))


@dataclass(frozen=True, eq=False)
class Cycle:
    """A speed-versus-time schedule, sampled at strictly increasing times.

    The trace between samples is taken as linear (this is how distance, resampling and the
    trace tolerance are computed). Arrays are copied to read-only float arrays on construction.
    Two cycles compare equal only if they are the same object; compare the arrays to test
    data.

    Parameters
    ----------
    name : str
        Short name, e.g. ``"udds"``.
    time_s : array_like of float, shape (n,)
        Sample times in s, strictly increasing; need not start at 0. ``n >= 2``.
    speed_mps : array_like of float, shape (n,)
        Vehicle speed in m/s, finite and non-negative.
    grade : array_like of float, shape (n,), optional
        Road grade as the fraction rise/run (dimensionless, FASTSim's ``cycGrade``; ``0.02``
        is a 2 % climb, not an angle). Zero when omitted.
    source : str, optional
        Where the data came from (file path, bundled data set, or the operation that made it).

    Raises
    ------
    ParameterError
        If the arrays have different lengths, fewer than 2 samples, non-finite values, negative
        speeds or non-increasing times.
    """

    name: str
    time_s: np.ndarray
    speed_mps: np.ndarray
    # None (zero grade) is turned into an array by __post_init__: after construction it is one
    grade: np.ndarray = None  # type: ignore[assignment]
    source: str = ""

    def __post_init__(self) -> None:
        where = f"cycle '{self.name}'"
        t = _as_1d(self.time_s, where, "time_s")
        v = _as_1d(self.speed_mps, where, "speed_mps")
        g = np.zeros_like(t) if self.grade is None else _as_1d(self.grade, where, "grade")
        if not (len(t) == len(v) == len(g)):
            raise ParameterError(
                f"{where}: time_s, speed_mps and grade must have the same length, "
                f"got {len(t)}, {len(v)} and {len(g)}"
            )
        if len(t) < 2:
            raise ParameterError(f"{where}: a cycle needs at least 2 samples, got {len(t)}")
        for label, arr in (("time_s", t), ("speed_mps", v), ("grade", g)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                i = int(bad[0])
                raise ParameterError(f"{where}: {label}[{i}] is not finite, got {arr[i]}")
        steps = np.diff(t)
        bad = np.flatnonzero(steps <= 0)
        if bad.size:
            i = int(bad[0]) + 1
            raise ParameterError(
                f"{where}: time_s is not strictly increasing at index {i} "
                f"(t={t[i]} s after {t[i - 1]} s)"
            )
        bad = np.flatnonzero(v < 0)
        if bad.size:
            i = int(bad[0])
            raise ParameterError(f"{where}: speed_mps[{i}] is negative, got {v[i]} m/s")
        for arr in (t, v, g):
            arr.setflags(write=False)
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "speed_mps", v)
        object.__setattr__(self, "grade", g)

    def __repr__(self) -> str:
        return (
            f"Cycle({self.name!r}, {len(self.time_s)} samples, {self.duration_s:g} s, "
            f"{self.distance_mi:.3f} mi)"
        )

    def __len__(self) -> int:
        return len(self.time_s)

    # --- scalar properties -------------------------------------------------------------------
    @property
    def duration_s(self) -> float:
        """Duration in s: last sample time minus first."""
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def distance_m(self) -> float:
        """Distance driven in m, by trapezoidal integration of the speed trace."""
        return float(_trapezoid(self.speed_mps, self.time_s))

    @property
    def distance_mi(self) -> float:
        """Distance driven in miles (1 mi = 1609.344 m)."""
        return self.distance_m / M_PER_MI

    @property
    def max_speed_mps(self) -> float:
        """Highest speed in m/s."""
        return float(self.speed_mps.max())

    @property
    def mean_speed_mps(self) -> float:
        """Time-weighted mean speed over the whole cycle, stops included, in m/s.

        Equal to ``distance_m / duration_s``.
        """
        return self.distance_m / self.duration_s

    @property
    def driving_time_s(self) -> float:
        """Time spent moving, in s.

        A sample interval counts as moving unless the speed is at or below
        :data:`STANDSTILL_MPS` at both of its ends.
        """
        stopped = self.speed_mps <= STANDSTILL_MPS
        idle = stopped[:-1] & stopped[1:]
        return float(np.diff(self.time_s)[~idle].sum())

    @property
    def mean_driving_speed_mps(self) -> float:
        """Mean speed while moving (stops excluded), in m/s; 0 for a cycle that never moves.

        Equal to ``distance_m / driving_time_s``.
        """
        moving = self.driving_time_s
        return self.distance_m / moving if moving > 0 else 0.0

    @property
    def idle_fraction(self) -> float:
        """Fraction of the duration spent at standstill (0..1), see :attr:`driving_time_s`."""
        return 1.0 - self.driving_time_s / self.duration_s

    @property
    def stops(self) -> int:
        """Number of times the vehicle comes to a standstill after moving.

        A stop is a sample at or below :data:`STANDSTILL_MPS` whose predecessor is above it;
        the final stop at the end of a cycle counts, an initial standstill does not.
        """
        moving = self.speed_mps > STANDSTILL_MPS
        return int(np.count_nonzero(moving[:-1] & ~moving[1:]))

    # --- derived arrays and transformations ---------------------------------------------------
    def acceleration_mps2(self) -> np.ndarray:
        """Acceleration in m/s², by forward difference, aligned with :attr:`time_s`.

        ``a[i] = (v[i+1] - v[i]) / (t[i+1] - t[i])`` is the constant acceleration that takes
        the vehicle from sample ``i`` to sample ``i+1``, which is what a backward
        (quasi-static) simulation stepping from ``t[i]`` to ``t[i+1]`` must demand. The last
        element is 0 (no interval follows the last sample).

        Returns
        -------
        numpy.ndarray, shape (n,)
            Acceleration in m/s².
        """
        a = np.zeros_like(self.speed_mps)
        a[:-1] = np.diff(self.speed_mps) / np.diff(self.time_s)
        return a

    def segment(self, start_s: float, end_s: float, name: str | None = None) -> Cycle:
        """Return the part of the cycle between two sample times, times kept as they are.

        Parameters
        ----------
        start_s, end_s : float
            Times in s of the first and last sample to keep; both must be sample times.
        name : str, optional
            Name of the result; default ``"<name>[start:end]"``.

        Returns
        -------
        Cycle

        Raises
        ------
        ParameterError
            If a bound is not a sample time or ``end_s <= start_s``.
        """
        where = f"cycle '{self.name}'"
        idx = []
        for label, value in (("start_s", start_s), ("end_s", end_s)):
            hits = np.flatnonzero(np.isclose(self.time_s, value, rtol=0.0, atol=1e-9))
            if not hits.size:
                raise ParameterError(
                    f"{where}: segment {label} must be a sample time, got {value} s "
                    f"(cycle spans {self.time_s[0]:g}..{self.time_s[-1]:g} s)"
                )
            idx.append(int(hits[0]))
        i0, i1 = idx
        if i1 <= i0:
            raise ParameterError(
                f"{where}: segment end_s must be after start_s, got {start_s} s to {end_s} s"
            )
        return Cycle(
            name=name or f"{self.name}[{start_s:g}:{end_s:g}]",
            time_s=self.time_s[i0 : i1 + 1],
            speed_mps=self.speed_mps[i0 : i1 + 1],
            grade=self.grade[i0 : i1 + 1],
            source=f"{self.source} [{start_s:g} s..{end_s:g} s]".strip(),
        )

    def resample(self, dt_s: float) -> Cycle:
        """Return the cycle linearly interpolated onto a uniform time step.

        The new samples are ``t0, t0 + dt_s, t0 + 2 dt_s, ...``; when the duration is not a
        multiple of ``dt_s`` the original last sample is appended so that duration and final
        state are kept. Up-sampling preserves the distance exactly; down-sampling may not.

        Parameters
        ----------
        dt_s : float
            Time step in s, positive.

        Returns
        -------
        Cycle
            Same name, speed and grade interpolated linearly.

        Raises
        ------
        ParameterError
            If ``dt_s`` is not a positive finite number.
        """
        if not _is_real(dt_s) or not math.isfinite(dt_s) or dt_s <= 0:
            raise ParameterError(
                f"cycle '{self.name}': resample dt_s must be a positive number of seconds, "
                f"got {dt_s!r}"
            )
        t0, t1 = float(self.time_s[0]), float(self.time_s[-1])
        n = int(math.floor(self.duration_s / dt_s + 1e-9)) + 1
        t = t0 + dt_s * np.arange(n)
        if t1 - t[-1] > 1e-9 * max(1.0, dt_s):
            t = np.append(t, t1)
        else:
            t[-1] = min(t[-1], t1)
        if len(t) < 2:  # dt_s longer than the cycle: keep its two ends
            t = np.array([t0, t1])
        return Cycle(
            name=self.name,
            time_s=t,
            speed_mps=np.interp(t, self.time_s, self.speed_mps),
            grade=np.interp(t, self.time_s, self.grade),
            source=f"{self.source} resampled to {dt_s:g} s".strip(),
        )

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write the cycle as CSV with columns ``time_s,speed_mps,grade``.

        Values are written with the shortest representation that reads back exactly, so
        ``load_cycle(path)`` returns the same arrays.

        Parameters
        ----------
        path : str or path-like
            File to write; its directory must exist.

        Returns
        -------
        pathlib.Path
            The path written.

        Raises
        ------
        InputFileError
            If the file cannot be written.
        """
        return write_cycle_csv(path, self.time_s, self.speed_mps, self.grade)

    def stats(self) -> dict:
        """Summary statistics as a JSON-ready dict (plain Python numbers and strings).

        Returns
        -------
        dict
            ``name``, ``source``, ``samples``, ``duration_s``, ``distance_m``, ``distance_mi``,
            ``max_speed_mps``, ``max_speed_kph``, ``max_speed_mph``, ``mean_speed_mps``,
            ``mean_speed_kph``, ``mean_speed_mph`` (stops included),
            ``mean_driving_speed_mps``, ``mean_driving_speed_kph``, ``mean_driving_speed_mph``
            (stops excluded), ``idle_fraction`` and ``stops``.
        """
        out: dict = {
            "name": self.name,
            "source": self.source,
            "samples": len(self.time_s),
            "duration_s": self.duration_s,
            "distance_m": self.distance_m,
            "distance_mi": self.distance_mi,
        }
        for key, mps in (
            ("max_speed", self.max_speed_mps),
            ("mean_speed", self.mean_speed_mps),
            ("mean_driving_speed", self.mean_driving_speed_mps),
        ):
            out[f"{key}_mps"] = mps
            out[f"{key}_kph"] = mps / MPS_PER_KPH
            out[f"{key}_mph"] = mps / MPS_PER_MPH
        out["idle_fraction"] = self.idle_fraction
        out["stops"] = self.stops
        return out


# --- validation helpers shared by the cycle modules -----------------------------------------
def _as_1d(values, where: str, label: str, error: type[Exception] = ParameterError) -> np.ndarray:
    try:
        arr = np.array(values, dtype=float)  # always a copy
    except (TypeError, ValueError) as exc:
        raise error(f"{where}: {label} must be numeric, got {type(values).__name__}") from exc
    if arr.ndim != 1:
        raise error(f"{where}: {label} must be one-dimensional, got shape {arr.shape}")
    return arr


def _is_real(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)
