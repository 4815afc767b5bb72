"""Composing drive cycles: FTP-75 from UDDS, stitching, repeating and soaks."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from drivelines.cycles.bundled import bundled_cycle
from drivelines.cycles.cycle import STANDSTILL_MPS, Cycle, _is_real
from drivelines.errors import ParameterError, suggest

__all__ = ["FTP75_SOAK_S", "add_soak", "ftp75", "ftp75_bags", "repeat", "stitch"]

# FTP-75 bag boundaries on the UDDS time axis (s).
_UDDS_BAG1_END_S = 505.0
_UDDS_END_S = 1369.0
#: The FTP-75 soak between bag 2 and bag 3, in s.
FTP75_SOAK_S = 600.0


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
    udds = bundled_cycle("udds")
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
