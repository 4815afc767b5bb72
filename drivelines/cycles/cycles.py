"""Drive cycles: bundled EPA schedules, CSV loading, composition and the EPA speed tolerance.

Everything inside is SI: time in s, speed in m/s, distance in m. Values in other units carry the
unit in their name (``distance_mi``, ``max_speed_mph``) and are converted only at the edges.
Road grade is the dimensionless fraction rise/run, as in FASTSim (``0.02`` is a 2 % climb).

Bundled cycles (``drivelines/data/cycles/``, see ``PROVENANCE.md`` there):

``udds``
    EPA Urban Dynamometer Driving Schedule, 1369 s, 7.45 mi.
``hwfet``
    EPA Highway Fuel Economy Test, 765 s, 10.26 mi.
``us06``
    EPA US06 supplemental (aggressive) schedule, 600 s, 8.01 mi.
``ftp75``
    EPA FTP-75, built from UDDS by :func:`ftp75` (1874 s driving + 600 s soak, 11.04 mi).

Other cycles are read from CSV files, either by path or by name from a user directory
(``cycle_dir=`` or the environment variable ``DRIVELINES_CYCLE_DIR``); see :func:`load_cycle`.
"""

from __future__ import annotations

import csv
import difflib
import functools
import io
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import numpy.typing as npt

from drivelines.errors import InputFileError, ParameterError, suggest
from drivelines.units import M_PER_MI, MPS_PER_KPH, MPS_PER_MPH

__all__ = [
    "BUNDLED_CYCLES",
    "CYCLE_DIR_ENV",
    "STANDSTILL_MPS",
    "Cycle",
    "TraceCheck",
    "add_soak",
    "available_cycles",
    "check_trace",
    "cycles_summary",
    "ftp75",
    "ftp75_bags",
    "load_cycle",
    "repeat",
    "stitch",
]

#: Speeds at or below this value (m/s) count as standstill for ``stops`` and ``idle_fraction``.
#: The smallest non-zero speed in the EPA schedules is 0.1 mph (0.0447 m/s).
STANDSTILL_MPS = 0.01

#: Environment variable naming user cycle directories (several joined with ``os.pathsep``).
CYCLE_DIR_ENV = "DRIVELINES_CYCLE_DIR"

# numpy >= 2.0 has trapezoid; 1.26 (allowed by pyproject) only trapz
_trapezoid = getattr(np, "trapezoid", None) or np.trapz

#: Cycles stored as CSV files inside the package.
_BUNDLED_FILES = {"udds": "udds.csv", "hwfet": "hwfet.csv", "us06": "us06.csv"}
#: Every cycle name available without a user directory, in presentation order.
BUNDLED_CYCLES = ("udds", "hwfet", "us06", "ftp75")

# FTP-75 bag boundaries on the UDDS time axis (s).
_UDDS_BAG1_END_S = 505.0
_UDDS_END_S = 1369.0
FTP75_SOAK_S = 600.0

# --- CSV header conventions ------------------------------------------------------------------
_TIME_COLUMNS = ("time_s", "time_seconds", "time", "t", "cycSecs")
_SPEED_COLUMNS = {  # header -> unit stated by the header (None: given by ``units=``)
    "speed_mps": "mps",
    "speed_meters_per_second": "mps",
    "cycMps": "mps",
    "speed_kph": "kph",
    "speed_kmh": "kph",
    "speed_mph": "mph",
    "speed": None,
}
_GRADE_COLUMNS = ("grade", "cycGrade")
_UNIT_ALIASES = {
    "mps": "mps",
    "m/s": "mps",
    "kph": "kph",
    "kmh": "kph",
    "km/h": "kph",
    "mph": "mph",
}
_UNIT_FACTOR = {"mps": 1.0, "kph": MPS_PER_KPH, "mph": MPS_PER_MPH}
_UNIT_LABEL = {"mps": "m/s", "kph": "km/h", "mph": "mph"}


# =============================================================================================
# Cycle
# =============================================================================================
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
    grade: np.ndarray | None = None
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
        path = Path(path)
        lines = ["time_s,speed_mps,grade"]
        lines += [
            f"{_fmt(t)},{_fmt(v)},{_fmt(g)}"
            for t, v, g in zip(self.time_s, self.speed_mps, self.grade, strict=True)
        ]
        try:
            path.write_text("\n".join(lines) + "\n", encoding="utf-8")
        except OSError as exc:
            raise InputFileError(f"cycle file '{path}': cannot write ({exc.strerror})") from exc
        return path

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


# =============================================================================================
# Loading
# =============================================================================================
def load_cycle(
    name_or_path: str | os.PathLike,
    cycle_dir: str | os.PathLike | None = None,
    *,
    units: str | None = None,
) -> Cycle:
    """Load a drive cycle by name or from a CSV file.

    Resolution order:

    1. a path-like object, or a string containing a path separator or ending in ``.csv``,
       is read as a CSV file;
    2. a bundled name (``udds``, ``hwfet``, ``us06``, ``ftp75``; case-insensitive);
    3. ``<name>.csv`` (case-insensitive) in ``cycle_dir``, then in each directory listed in
       the environment variable ``DRIVELINES_CYCLE_DIR`` (joined with ``os.pathsep``).
       Bundled names take precedence over user files of the same name; give the path to
       read such a file.

    CSV format: one header row, then one row per sample; blank rows and rows starting with
    ``#`` are skipped. Header names are matched case-insensitively:

    - time in s: ``time_s``, ``time_seconds``, ``time``, ``t`` or ``cycSecs``;
    - speed: ``speed_mps``, ``speed_meters_per_second``, ``cycMps`` (m/s), ``speed_kph``,
      ``speed_kmh`` (km/h), ``speed_mph`` (mph), or ``speed`` with ``units=`` given;
    - grade (optional, rise/run fraction within [-1, 1]): ``grade`` or ``cycGrade``.

    Other columns are ignored. Row numbers in error messages are file line numbers counting
    the header as row 1, as a spreadsheet shows them.

    Parameters
    ----------
    name_or_path : str or path-like
        Cycle name or CSV path.
    cycle_dir : str or path-like, optional
        User directory searched for ``<name>.csv``.
    units : {'mps', 'kph', 'mph'}, optional
        Unit of a bare ``speed`` column (aliases ``m/s``, ``kmh``, ``km/h``). If the header
        states a unit, ``units`` must agree with it.

    Returns
    -------
    Cycle
        Speed converted to m/s; the name is the cycle name or the file stem.

    Raises
    ------
    InputFileError
        Unknown name, missing or unreadable file, missing time or speed column, non-numeric
        cell, NaN/negative speed, non-increasing time, fewer than 2 rows, unknown or
        conflicting unit, missing ``cycle_dir``.
    """
    unit = _normalise_unit(units, "load_cycle")
    if isinstance(name_or_path, os.PathLike) or _looks_like_path(str(name_or_path)):
        return _read_cycle_file(Path(name_or_path), unit)
    if not isinstance(name_or_path, str):
        raise InputFileError(
            f"load_cycle: expected a cycle name or a CSV path, got {type(name_or_path).__name__}"
        )
    key = name_or_path.strip().lower()
    if key in BUNDLED_CYCLES:
        if unit not in (None, "mps"):
            raise InputFileError(
                f"cycle '{key}': bundled cycles are stored in m/s, got units='{units}' "
                f"(units= only describes a CSV file's bare 'speed' column)"
            )
        return ftp75() if key == "ftp75" else _bundled(key)
    dirs = _search_dirs(cycle_dir)
    for directory in dirs:
        found = _find_in_dir(directory, key)
        if found is not None:
            return _read_cycle_file(found, unit)
    if dirs:
        searched = "in " + ", ".join(f"'{d}'" for d in dirs)
    else:
        searched = f"(no user directory: pass cycle_dir= or set ${CYCLE_DIR_ENV})"
    raise InputFileError(
        f"cycle '{name_or_path}': unknown cycle name, neither bundled nor <name>.csv "
        f"{searched} ({suggest(key, available_cycles(cycle_dir))})"
    )


def available_cycles(cycle_dir: str | os.PathLike | None = None) -> list[str]:
    """Names accepted by :func:`load_cycle`: bundled cycles plus ``*.csv`` in user directories.

    Parameters
    ----------
    cycle_dir : str or path-like, optional
        User directory; directories in ``DRIVELINES_CYCLE_DIR`` are listed too.

    Returns
    -------
    list of str
        Sorted, lower-case names, each once.

    Raises
    ------
    InputFileError
        If ``cycle_dir`` is given but is not a directory.
    """
    names = set(BUNDLED_CYCLES)
    for directory in _search_dirs(cycle_dir):
        names.update(p.stem.lower() for p in _csv_files(directory))
    return sorted(names)


def cycles_summary(cycle_dir: str | os.PathLike | None = None) -> list[dict]:
    """One summary dict per available cycle, bundled ones first (``udds, hwfet, us06, ftp75``).

    Cycles from user directories (``cycle_dir``, ``DRIVELINES_CYCLE_DIR``) follow, sorted by
    name. Meant to back ``drivelines cycles --json``.

    Parameters
    ----------
    cycle_dir : str or path-like, optional
        User directory to include.

    Returns
    -------
    list of dict
        Keys ``name``, ``duration_s``, ``distance_mi``, ``max_speed_mph``, ``stops`` and
        ``source``; values are plain Python numbers and strings.

    Raises
    ------
    InputFileError
        If ``cycle_dir`` is not a directory or a user file is malformed.
    """
    names = list(BUNDLED_CYCLES)
    names += [n for n in available_cycles(cycle_dir) if n not in BUNDLED_CYCLES]
    out = []
    for name in names:
        cyc = load_cycle(name, cycle_dir)
        out.append(
            {
                "name": name,
                "duration_s": cyc.duration_s,
                "distance_mi": cyc.distance_mi,
                "max_speed_mph": cyc.max_speed_mps / MPS_PER_MPH,
                "stops": cyc.stops,
                "source": cyc.source,
            }
        )
    return out


@functools.cache
def _bundled(key: str) -> Cycle:
    res = resources.files("drivelines").joinpath("data", "cycles", _BUNDLED_FILES[key])
    text = res.read_text(encoding="utf-8")
    t, v, g = _parse_cycle_csv(text, f"bundled cycle '{key}'", None)
    return Cycle(
        name=key,
        time_s=t,
        speed_mps=v,
        grade=g,
        source=f"US EPA {key.upper()} schedule (fastsim 2.1.5 wheel), "
        f"drivelines/data/cycles/{_BUNDLED_FILES[key]}",
    )


def _read_cycle_file(path: Path, unit: str | None) -> Cycle:
    where = f"cycle file '{path}'"
    try:
        raw = path.read_bytes()
    except FileNotFoundError as exc:
        raise InputFileError(f"{where}: file not found (cwd '{Path.cwd()}')") from exc
    except IsADirectoryError as exc:
        raise InputFileError(f"{where}: is a directory, expected a CSV file") from exc
    except OSError as exc:
        raise InputFileError(f"{where}: cannot read ({exc.strerror})") from exc
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputFileError(
            f"{where}: not UTF-8 text (byte {exc.start}); save it as UTF-8 CSV"
        ) from exc
    t, v, g = _parse_cycle_csv(text, where, unit)
    return Cycle(name=path.stem, time_s=t, speed_mps=v, grade=g, source=str(path))


def _parse_cycle_csv(
    text: str, where: str, unit: str | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Parse cycle CSV text into (time_s, speed_mps, grade); ``where`` prefixes errors."""
    reader = csv.reader(io.StringIO(text))
    header: list[str] | None = None
    header_row = 0
    for row in reader:
        if _skippable(row):
            continue
        header = [c.strip() for c in row]
        header_row = reader.line_num
        break
    if header is None:
        raise InputFileError(f"{where}: empty file, expected a header row and data rows")

    lower = [h.lower() for h in header]
    found = ", ".join(f"'{h}'" for h in header)
    t_col = _pick_column(lower, header, [c.lower() for c in _TIME_COLUMNS], where, "time")
    if t_col is None:
        raise InputFileError(
            f"{where}: no time column, found {found} "
            f"(expected one of {', '.join(_TIME_COLUMNS)}{_close(lower, _TIME_COLUMNS)})"
        )
    speed_keys = list(_SPEED_COLUMNS)
    v_col = _pick_column(lower, header, [c.lower() for c in speed_keys], where, "speed")
    if v_col is None:
        raise InputFileError(
            f"{where}: no speed column, found {found} "
            f"(expected one of {', '.join(speed_keys)}{_close(lower, speed_keys)})"
        )
    g_col = _pick_column(lower, header, [c.lower() for c in _GRADE_COLUMNS], where, "grade")

    v_name = header[v_col]
    header_unit = _SPEED_COLUMNS[speed_keys[[k.lower() for k in speed_keys].index(lower[v_col])]]
    if header_unit is None:
        if unit is None:
            raise InputFileError(
                f"{where}: column '{v_name}' does not state its unit; pass units='mps', "
                f"'kph' or 'mph', or name the column speed_mps, speed_kph or speed_mph"
            )
        header_unit = unit
    elif unit is not None and unit != header_unit:
        raise InputFileError(
            f"{where}: column '{v_name}' is in {_UNIT_LABEL[header_unit]} but units='{unit}' "
            f"was given (drop units= or rename the column)"
        )
    factor = _UNIT_FACTOR[header_unit]
    label = _UNIT_LABEL[header_unit]
    t_name = header[t_col]
    need = max(c for c in (t_col, v_col, g_col) if c is not None) + 1

    times: list[float] = []
    speeds: list[float] = []
    grades: list[float] = []
    for row in reader:
        if _skippable(row):
            continue
        n = reader.line_num
        if len(row) < need:
            raise InputFileError(
                f"{where}: row {n} has {len(row)} cells, expected at least {need} "
                f"(header at row {header_row}: {found})"
            )
        t = _cell(row, t_col, t_name, n, where)
        v = _cell(row, v_col, v_name, n, where)
        g = 0.0 if g_col is None else _cell(row, g_col, header[g_col], n, where)
        if not math.isfinite(t):
            raise InputFileError(f"{where}: row {n}, column '{t_name}': time is {t}")
        if math.isnan(v):
            raise InputFileError(f"{where}: row {n}, column '{v_name}': speed is NaN")
        if math.isinf(v):
            raise InputFileError(f"{where}: row {n}, column '{v_name}': speed is {v}")
        if v < 0:
            raise InputFileError(
                f"{where}: row {n}, column '{v_name}': negative speed, got {v:g} {label}"
            )
        if g_col is not None and not (-1.0 <= g <= 1.0):
            raise InputFileError(
                f"{where}: row {n}, column '{header[g_col]}': grade outside [-1, 1], got {g:g} "
                f"(grade is rise/run, 0.02 for 2 %, not percent)"
            )
        if times and t <= times[-1]:
            raise InputFileError(
                f"{where}: column '{t_name}' is not monotonic at row {n} "
                f"(t={t} s after {times[-1]} s)"
            )
        times.append(t)
        speeds.append(v)
        grades.append(g)
    if len(times) < 2:
        raise InputFileError(
            f"{where}: {len(times)} data row{'s' if len(times) != 1 else ''}, "
            f"a cycle needs at least 2"
        )
    return np.array(times), np.array(speeds) * factor, np.array(grades)


def _pick_column(
    lower: list[str], header: list[str], aliases: list[str], where: str, what: str
) -> int | None:
    hits = [i for i, h in enumerate(lower) if h in aliases]
    if len(hits) > 1:
        names = ", ".join(f"'{header[i]}'" for i in hits)
        raise InputFileError(f"{where}: several {what} columns ({names}); keep only one")
    return hits[0] if hits else None


def _close(lower: list[str], valid: Sequence[str]) -> str:
    by_lower = {v.lower(): v for v in valid}
    for h in lower:
        close = difflib.get_close_matches(h, list(by_lower), n=1, cutoff=0.6)
        if close:
            return f"; did you mean '{by_lower[close[0]]}' for '{h}'?"
    return ""


def _cell(row: list[str], col: int, name: str, n: int, where: str) -> float:
    cell = row[col].strip()
    try:
        return float(cell)
    except ValueError:
        raise InputFileError(
            f"{where}: row {n}, column '{name}': not a number, got {cell!r}"
        ) from None


def _skippable(row: list[str]) -> bool:
    return not any(c.strip() for c in row) or row[0].lstrip().startswith("#")


def _normalise_unit(units: str | None, where: str) -> str | None:
    if units is None:
        return None
    key = str(units).strip().lower()
    if key not in _UNIT_ALIASES:
        raise InputFileError(
            f"{where}: unknown speed unit, got units={units!r} ({suggest(key, _UNIT_ALIASES)})"
        )
    return _UNIT_ALIASES[key]


def _looks_like_path(text: str) -> bool:
    seps = [os.sep] + ([os.altsep] if os.altsep else [])
    return any(s in text for s in seps) or text.lower().endswith(".csv")


def _search_dirs(cycle_dir: str | os.PathLike | None) -> list[Path]:
    dirs: list[Path] = []
    if cycle_dir is not None:
        d = Path(cycle_dir)
        if not d.is_dir():
            raise InputFileError(f"cycle directory '{d}': not found or not a directory")
        dirs.append(d)
    for entry in os.environ.get(CYCLE_DIR_ENV, "").split(os.pathsep):
        if entry.strip():
            d = Path(entry.strip())
            if d.is_dir() and d not in dirs:  # a stale entry is skipped, not fatal
                dirs.append(d)
    return dirs


def _csv_files(directory: Path) -> list[Path]:
    return sorted(p for p in directory.iterdir() if p.suffix.lower() == ".csv" and p.is_file())


def _find_in_dir(directory: Path, key: str) -> Path | None:
    exact = directory / f"{key}.csv"
    if exact.is_file():
        return exact
    for p in _csv_files(directory):
        if p.stem.lower() == key:
            return p
    return None


# =============================================================================================
# FTP-75 and composition
# =============================================================================================
def ftp75(include_soak: bool = True) -> Cycle:
    """The EPA FTP-75 (city) schedule, built from the bundled UDDS.

    Bag 1 "cold start transient" is UDDS 0–505 s and bag 2 "stabilised" UDDS 505–1369 s,
    i.e. the full UDDS; after a 10 min (600 s) soak at standstill, bag 3 "hot start
    transient" repeats bag 1. That is 1874 s of driving, 2474 s in all with the soak, and
    11.04 mi (7.45 + 3.59). The soak is represented as 600 s of zero speed on the cycle's
    time step; the engine-off condition of the real test is up to the simulation
    (see :func:`ftp75_bags` for the bag boundaries).

    Parameters
    ----------
    include_soak : bool, default True
        Insert the 600 s soak between bag 2 and bag 3. Without it bag 3 follows bag 2
        directly (1874 s).

    Returns
    -------
    Cycle
        Named ``"ftp75"``.
    """
    udds = _bundled("udds")
    bag1 = udds.segment(0.0, _UDDS_BAG1_END_S, name="ftp75 bag 3")
    first = add_soak(udds, FTP75_SOAK_S) if include_soak else udds
    cyc = stitch([first, bag1], name="ftp75")
    soak = f" + {FTP75_SOAK_S:g} s soak" if include_soak else ""
    return Cycle(
        name="ftp75",
        time_s=cyc.time_s,
        speed_mps=cyc.speed_mps,
        grade=cyc.grade,
        source=f"FTP-75 = UDDS (bags 1+2){soak} + UDDS 0-505 s (bag 3); {udds.source}",
    )


def ftp75_bags(include_soak: bool = True) -> dict[str, tuple[float, float]]:
    """Start and end times in s of the FTP-75 bags on the :func:`ftp75` time axis.

    Parameters
    ----------
    include_soak : bool, default True
        Must match the argument given to :func:`ftp75`.

    Returns
    -------
    dict
        ``{"bag1": (0, 505), "bag2": (505, 1369), "bag3": (1969, 2474)}`` with the soak,
        ``bag3`` at ``(1369, 1874)`` without; the soak, when included, is ``"soak"``.
    """
    bags = {"bag1": (0.0, _UDDS_BAG1_END_S), "bag2": (_UDDS_BAG1_END_S, _UDDS_END_S)}
    start3 = _UDDS_END_S
    if include_soak:
        bags["soak"] = (_UDDS_END_S, _UDDS_END_S + FTP75_SOAK_S)
        start3 += FTP75_SOAK_S
    bags["bag3"] = (start3, start3 + _UDDS_BAG1_END_S)
    return bags


def stitch(cycles: Iterable[Cycle], name: str | None = None) -> Cycle:
    """Join cycles end to end into one, time strictly increasing.

    Each cycle is shifted so that it starts where the previous one ended. When the speed at
    the join is the same on both sides (the usual case: both at standstill) the two join
    samples are merged into one, keeping the first cycle's grade, so duration and distance
    are exactly the sums of the parts. Otherwise the next cycle's first sample is placed one
    of its own time steps after the join, and the joining interval (linear between the two
    speeds) adds that step to the duration and its trapezoid to the distance.

    Parameters
    ----------
    cycles : iterable of Cycle
        At least one cycle.
    name : str, optional
        Name of the result; default the names joined with ``+``.

    Returns
    -------
    Cycle

    Raises
    ------
    ParameterError
        If no cycles are given or an item is not a :class:`Cycle`.
    """
    parts = list(cycles)
    if not parts:
        raise ParameterError("stitch: no cycles given, expected at least one")
    for i, c in enumerate(parts):
        if not isinstance(c, Cycle):
            raise ParameterError(f"stitch: item {i} is not a Cycle, got {type(c).__name__}")
    ts, vs, gs = [parts[0].time_s], [parts[0].speed_mps], [parts[0].grade]
    t_end, v_end = float(parts[0].time_s[-1]), float(parts[0].speed_mps[-1])
    for c in parts[1:]:
        t = c.time_s - c.time_s[0] + t_end
        if abs(float(c.speed_mps[0]) - v_end) <= 1e-9:
            t, v, g = t[1:], c.speed_mps[1:], c.grade[1:]
        else:
            t, v, g = t + (c.time_s[1] - c.time_s[0]), c.speed_mps, c.grade
        ts.append(t)
        vs.append(v)
        gs.append(g)
        t_end, v_end = float(t[-1]), float(v[-1])
    names = [c.name for c in parts]
    return Cycle(
        name=name or "+".join(names),
        time_s=np.concatenate(ts),
        speed_mps=np.concatenate(vs),
        grade=np.concatenate(gs),
        source="stitch(" + ", ".join(names) + ")",
    )


def repeat(cycle: Cycle, n: int) -> Cycle:
    """Drive a cycle ``n`` times in a row (see :func:`stitch` for the joins).

    Parameters
    ----------
    cycle : Cycle
    n : int
        Number of repetitions, at least 1.

    Returns
    -------
    Cycle
        Named ``"<name>x<n>"``.

    Raises
    ------
    ParameterError
        If ``n`` is not an integer >= 1.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ParameterError(f"repeat: n must be an integer >= 1, got {n!r}")
    out = stitch([cycle] * int(n), name=f"{cycle.name}x{int(n)}")
    return Cycle(out.name, out.time_s, out.speed_mps, out.grade, f"repeat({cycle.name}, {n})")


def add_soak(cycle: Cycle, seconds: float, where: str = "end") -> Cycle:
    """Add a standstill period (soak) before or after a cycle.

    The soak is sampled on a uniform step close to the cycle's median time step (the soak
    divided into ``ceil(seconds / step)`` equal steps so it lasts exactly ``seconds``), at
    zero speed and at the grade of the adjacent sample.
    With ``where="start"`` the result starts at the original first time and the original
    samples are shifted by ``seconds``.

    Parameters
    ----------
    cycle : Cycle
        Must be at standstill (speed <= :data:`STANDSTILL_MPS`) at the end where the soak goes.
    seconds : float
        Soak duration in s, >= 0 (0 returns the cycle unchanged).
    where : {'end', 'start'}, default 'end'

    Returns
    -------
    Cycle
        Same name.

    Raises
    ------
    ParameterError
        If ``seconds`` is negative or not finite, ``where`` is not 'end' or 'start', or the
        vehicle is moving at that end.
    """
    if where not in ("end", "start"):
        raise ParameterError(
            f"add_soak: where must be 'end' or 'start', got {where!r} "
            f"({suggest(str(where), ['end', 'start'])})"
        )
    if not _is_real(seconds) or not math.isfinite(seconds) or seconds < 0:
        raise ParameterError(f"add_soak: seconds must be a finite number >= 0, got {seconds!r}")
    if seconds == 0:
        return cycle
    i = -1 if where == "end" else 0
    if cycle.speed_mps[i] > STANDSTILL_MPS:
        raise ParameterError(
            f"add_soak: cycle '{cycle.name}' is moving at its {where} "
            f"({cycle.speed_mps[i]:g} m/s); a soak needs the vehicle at standstill"
        )
    step = float(np.median(np.diff(cycle.time_s)))
    k = max(1, math.ceil(seconds / step - 1e-9))
    offsets = np.linspace(0.0, float(seconds), k + 1)
    zeros = np.zeros(k)
    if where == "end":
        t = np.concatenate([cycle.time_s, cycle.time_s[-1] + offsets[1:]])
        v = np.concatenate([cycle.speed_mps, zeros])
        g = np.concatenate([cycle.grade, np.full(k, cycle.grade[-1])])
    else:
        t = np.concatenate([cycle.time_s[0] + offsets[:-1], cycle.time_s + seconds])
        v = np.concatenate([zeros, cycle.speed_mps])
        g = np.concatenate([np.full(k, cycle.grade[0]), cycle.grade])
    return Cycle(
        name=cycle.name,
        time_s=t,
        speed_mps=v,
        grade=g,
        source=f"{cycle.source} + {seconds:g} s soak at {where}".strip(),
    )


# =============================================================================================
# EPA speed tolerance
# =============================================================================================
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
    ts, vs = schedule.time_s, schedule.speed_mps
    eps_t = 1e-9 * max(1.0, abs(float(ts[-1])))
    if t[0] < ts[0] - eps_t or t[-1] > ts[-1] + eps_t:
        raise ParameterError(
            f"{where}: driven times {t[0]:g}..{t[-1]:g} s fall outside the schedule "
            f"{ts[0]:g}..{ts[-1]:g} s"
        )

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


# =============================================================================================
# helpers
# =============================================================================================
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


def _fmt(x: float) -> str:
    x = float(x)
    if x.is_integer() and abs(x) < 1e15:
        return str(int(x))
    return repr(x)
