"""Cycle names: the bundled schedules, user cycle directories, and :func:`load_cycle`.

Bundled cycles (``drivelines/data/cycles/``, see ``PROVENANCE.md`` there):

``udds``
    EPA Urban Dynamometer Driving Schedule, 1369 s, 7.45 mi.
``hwfet``
    EPA Highway Fuel Economy Test, 765 s, 10.26 mi.
``us06``
    EPA US06 supplemental (aggressive) schedule, 600 s, 8.01 mi.
``ftp75``
    EPA FTP-75, built from UDDS by :func:`~drivelines.cycles.compose.ftp75` (1874 s driving +
    600 s soak, 11.04 mi).
``sc03``
    EPA SC03 supplemental (air-conditioning) schedule, 600 s, 3.58 mi.
``cmap_<sampno>_<vehno>_<MMDD>_<HHMM>``
    Real-world GPS trips of 0.8-1.3 h (``drivelines/data/cycles/realworld/``, see
    :func:`~drivelines.cycles.bundled.realworld_cycles` and ``docs/realworld.md``). They load by
    name but are not in :data:`BUNDLED_CYCLES` or :func:`available_cycles` (the EPA list).

Other cycles are read from CSV files, either by path or by name from a user directory
(``cycle_dir=`` or the environment variable ``DRIVELINES_CYCLE_DIR``); see :func:`load_cycle`.
"""

from __future__ import annotations

import os
from pathlib import Path

from drivelines.cycles.bundled import bundled_cycle, realworld_cycles
from drivelines.cycles.compose import ftp75
from drivelines.cycles.cycle import Cycle
from drivelines.cycles.files import normalise_unit, read_cycle_csv
from drivelines.errors import InputFileError, suggest
from drivelines.units import MPS_PER_MPH

__all__ = ["BUNDLED_CYCLES", "CYCLE_DIR_ENV", "available_cycles", "cycles_summary", "load_cycle"]

#: Environment variable naming user cycle directories (several joined with ``os.pathsep``).
CYCLE_DIR_ENV = "DRIVELINES_CYCLE_DIR"

#: Every cycle name available without a user directory, in presentation order.
BUNDLED_CYCLES = ("udds", "hwfet", "us06", "ftp75", "sc03")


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
    2. a bundled name (``udds``, ``hwfet``, ``us06``, ``ftp75``, ``sc03``, or a real-world
       trace ``cmap_...``; case-insensitive);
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
        conflicting unit, ``cycle_dir`` given but not a directory (also for a bundled name).
    """
    unit = normalise_unit(units, "load_cycle")
    if isinstance(name_or_path, os.PathLike) or _looks_like_path(str(name_or_path)):
        return _read_file(Path(name_or_path), unit)
    if not isinstance(name_or_path, str):
        raise InputFileError(
            f"load_cycle: expected a cycle name or a CSV path, got {type(name_or_path).__name__}"
        )
    key = name_or_path.strip().lower()
    # a cycle_dir that does not exist is an error even when the name is bundled
    dirs = _search_dirs(cycle_dir)
    if key in BUNDLED_CYCLES or key in realworld_cycles():
        if unit not in (None, "mps"):
            raise InputFileError(
                f"cycle '{key}': bundled cycles are stored in m/s, got units='{units}' "
                f"(units= only describes a CSV file's bare 'speed' column)"
            )
        return ftp75() if key == "ftp75" else bundled_cycle(key)
    for directory in dirs:
        found = _find_in_dir(directory, key)
        if found is not None:
            return _read_file(found, unit)
    stale = [e for e in _env_entries() if not Path(e).is_dir()]
    if stale:  # skipped when searching (not fatal), but named when the name is not found
        searched = f"(${CYCLE_DIR_ENV} entry '{stale[0]}' is not a directory; give --cycle-dir DIR"
        searched += ")" if not dirs else f"; searched {', '.join(repr(str(d)) for d in dirs)})"
    elif dirs:
        searched = "in " + ", ".join(f"'{d}'" for d in dirs)
    else:
        searched = (
            f"(no user directory: give --cycle-dir DIR, cycle_dir= in Python, or set "
            f"${CYCLE_DIR_ENV})"
        )
    raise InputFileError(
        f"cycle '{name_or_path}': unknown cycle name, neither bundled nor <name>.csv "
        f"{searched} ({suggest(key, _names_to_suggest(key, cycle_dir))})"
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


def cycles_summary(
    cycle_dir: str | os.PathLike | None = None, *, errors: list[InputFileError] | None = None
) -> list[dict]:
    """One summary dict per available cycle, bundled ones first (:data:`BUNDLED_CYCLES`).

    Cycles from user directories (``cycle_dir``, ``DRIVELINES_CYCLE_DIR``) follow, sorted by
    name. Meant to back ``drivelines cycles --json``.

    Parameters
    ----------
    cycle_dir : str or path-like, optional
        User directory to include.
    errors : list, optional
        When given, a malformed user file does not stop the listing: its
        :class:`~drivelines.errors.InputFileError` is appended here and the file left out.

    Returns
    -------
    list of dict
        Keys ``name``, ``duration_s``, ``distance_mi``, ``max_speed_mph``, ``stops`` and
        ``source``; values are plain Python numbers and strings.

    Raises
    ------
    InputFileError
        If ``cycle_dir`` is not a directory, or a user file is malformed and ``errors`` is None.
    """
    names = list(BUNDLED_CYCLES)
    names += [n for n in available_cycles(cycle_dir) if n not in BUNDLED_CYCLES]
    out = []
    for name in names:
        try:
            cyc = load_cycle(name, cycle_dir)
        except InputFileError as exc:
            if errors is None:
                raise
            errors.append(exc)
            continue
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


def _names_to_suggest(key: str, cycle_dir: str | os.PathLike | None) -> list[str]:
    # the real-world traces are listed only for a name that looks like one (there are many)
    names = available_cycles(cycle_dir)
    return names + list(realworld_cycles()) if key.startswith("cmap") else names


def _read_file(path: Path, unit: str | None) -> Cycle:
    t, v, g = read_cycle_csv(path, unit)
    return Cycle(name=path.stem, time_s=t, speed_mps=v, grade=g, source=str(path))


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
    for entry in _env_entries():
        d = Path(entry)
        if d.is_dir() and d not in dirs:  # a stale entry is skipped, not fatal
            dirs.append(d)
    return dirs


def _env_entries() -> list[str]:
    return [e.strip() for e in os.environ.get(CYCLE_DIR_ENV, "").split(os.pathsep) if e.strip()]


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
