"""The cycle CSV format: parsing, reading and writing files, and their error messages.

Array level only (no :class:`~drivelines.cycles.cycle.Cycle` here): readers return
``(time_s, speed_mps, grade)`` in s, m/s and rise/run; the cycle modules build cycles from them.
"""

from __future__ import annotations

import csv
import difflib
import io
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from drivelines.errors import InputFileError, suggest
from drivelines.units import MPS_PER_KPH, MPS_PER_MPH

__all__ = ["normalise_unit", "parse_cycle_csv", "read_cycle_csv", "write_cycle_csv"]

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


def read_cycle_csv(path: Path, unit: str | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read a cycle CSV file into ``(time_s, speed_mps, grade)``; errors name the file.

    Parameters
    ----------
    path : pathlib.Path
        The CSV file.
    unit : {'mps', 'kph', 'mph'} or None
        Unit of a bare ``speed`` column (normalised, see :func:`normalise_unit`).

    Returns
    -------
    tuple of numpy.ndarray
        Time in s, speed in m/s, grade (rise/run).

    Raises
    ------
    InputFileError
        Missing or unreadable file, not UTF-8, or malformed content (see :func:`parse_cycle_csv`).
    """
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
    return parse_cycle_csv(text, where, unit)


def parse_cycle_csv(
    text: str, where: str, unit: str | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Parse cycle CSV text into ``(time_s, speed_mps, grade)``.

    The format (headers, units, skipped rows) is described in
    :func:`drivelines.cycles.library.load_cycle`.

    Parameters
    ----------
    text : str
        The file's content.
    where : str
        Prefix of every error message, e.g. ``"cycle file 'x.csv'"``.
    unit : {'mps', 'kph', 'mph'} or None
        Unit of a bare ``speed`` column (see :func:`normalise_unit`).

    Returns
    -------
    tuple of numpy.ndarray
        Time in s, speed in m/s, grade (rise/run).

    Raises
    ------
    InputFileError
        On any malformed header, cell or row; the message names the row and column.
    """
    reader = _Rows(text, where)
    cols = _header(reader, where, unit)
    t_col, v_col, g_col, header, header_row, factor, label = cols
    found = ", ".join(f"'{h}'" for h in header)
    t_name, v_name = header[t_col], header[v_col]
    need = max(c for c in (t_col, v_col, g_col) if c is not None) + 1

    times: list[float] = []
    speeds: list[float] = []
    grades: list[float] = []
    for row in reader:
        if _skippable(row):
            continue
        n = reader.line_num
        if len(row) < need:
            _check_delimiter(row, n, where)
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


class _Rows:
    """The CSV rows of ``text`` with any line ending (``\\n``, ``\\r\\n``, old-Mac ``\\r``); a
    ``csv.Error`` becomes an :class:`InputFileError` naming the row."""

    def __init__(self, text: str, where: str):
        self._reader = csv.reader(io.StringIO(text, newline=None))
        self._where = where

    @property
    def line_num(self) -> int:
        return self._reader.line_num

    def __iter__(self) -> _Rows:
        return self

    def __next__(self) -> list[str]:
        before = self._reader.line_num
        try:
            return next(self._reader)
        except csv.Error as exc:
            raise InputFileError(
                f"{self._where}: row {before + 1} is not readable as CSV ({exc})"
            ) from None


def _header(
    reader, where: str, unit: str | None
) -> tuple[int, int, int | None, list[str], int, float, str]:
    """Read the header row: time, speed and grade columns, the header, its row, speed unit."""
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
    if len(header) == 1:
        _check_delimiter(header, header_row, where, spaces=True)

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
                f"{where}: column '{v_name}' does not state its unit; name the column "
                f"speed_mps, speed_kph or speed_mph (in Python also load_cycle(..., "
                f"units='mps'|'kph'|'mph'))"
            )
        header_unit = unit
    elif unit is not None and unit != header_unit:
        raise InputFileError(
            f"{where}: column '{v_name}' is in {_UNIT_LABEL[header_unit]} but units='{unit}' "
            f"was given (drop units= or rename the column)"
        )
    factor = _UNIT_FACTOR[header_unit]
    label = _UNIT_LABEL[header_unit]
    return t_col, v_col, g_col, header, header_row, factor, label


_DELIMITERS = ((";", "';'"), ("\t", "tabs"), ("|", "'|'"))


def _check_delimiter(cells: list[str], n: int, where: str, spaces: bool = False) -> None:
    """A row whose cells are joined by another separator than the comma: say so (only commas
    are read, so that a decimal comma such as ``1,5`` is never taken for two cells)."""
    text = ",".join(cells).strip()
    found = [name for sep, name in _DELIMITERS if sep in text]
    if not found and spaces and len(text.split()) > 1:
        found = ["spaces"]
    if found:
        raise InputFileError(
            f"{where}: row {n} is separated by {found[0]}, not commas ({text[:40]!r}); "
            f"save the file as comma-separated CSV with '.' as the decimal point"
        )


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
        _check_delimiter(row, n, where)
        raise InputFileError(
            f"{where}: row {n}, column '{name}': not a number, got {cell!r}"
        ) from None


def _skippable(row: list[str]) -> bool:
    return not any(c.strip() for c in row) or row[0].lstrip().startswith("#")


def normalise_unit(units: str | None, where: str) -> str | None:
    """The canonical speed unit (``'mps'``, ``'kph'`` or ``'mph'``) of a ``units=`` argument.

    Parameters
    ----------
    units : str or None
        A unit or alias (``m/s``, ``kmh``, ``km/h``), any case; None passes through.
    where : str
        Prefix of the error message.

    Returns
    -------
    str or None

    Raises
    ------
    InputFileError
        If the unit is not known (with a close-match hint).
    """
    if units is None:
        return None
    key = str(units).strip().lower()
    if key not in _UNIT_ALIASES:
        raise InputFileError(
            f"{where}: unknown speed unit, got units={units!r} ({suggest(key, _UNIT_ALIASES)})"
        )
    return _UNIT_ALIASES[key]


def write_cycle_csv(
    path: str | os.PathLike, time_s: np.ndarray, speed_mps: np.ndarray, grade: np.ndarray
) -> Path:
    """Write a cycle as CSV with columns ``time_s,speed_mps,grade``.

    Values are written with the shortest representation that reads back exactly.

    Parameters
    ----------
    path : str or path-like
        File to write; its directory must exist.
    time_s, speed_mps, grade : numpy.ndarray, shape (n,)
        Time in s, speed in m/s, grade (rise/run).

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
        f"{_fmt(t)},{_fmt(v)},{_fmt(g)}" for t, v, g in zip(time_s, speed_mps, grade, strict=True)
    ]
    try:
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    except OSError as exc:
        raise InputFileError(f"cycle file '{path}': cannot write ({exc.strerror})") from exc
    return path


def _fmt(x: float) -> str:
    x = float(x)
    if x.is_integer() and abs(x) < 1e15:
        return str(int(x))
    return repr(x)
