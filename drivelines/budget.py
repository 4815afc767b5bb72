"""Size limits: what a request will cost, estimated before anything is allocated, and the
budget it must fit in.

Every computation whose size the user chooses (a forward run's steps, a cycle's length, a DP
grid, a tuning population) asks :func:`check` first with an :class:`Estimate` of its peak
memory and run time; beyond the budget it raises :class:`BudgetError`, one line with the
estimate, the budget and how to raise it, before it allocates anything.

The budget is one mechanism for both command lines and the Python API: the environment
variables ``DRIVELINES_MAX_MIB`` (peak memory, MiB; default 4096) and
``DRIVELINES_MAX_SECONDS`` (run time, s; default 3600); ``0`` or ``inf`` switches a limit off.
The cost constants below were measured on the project's 2-core test machine (peak RSS with
``/usr/bin/time -v``; ``docs/limits.md`` has the measurements and how close the estimates are).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass

from drivelines.errors import ParameterError

__all__ = [
    "DEFAULT_MAX_MIB",
    "DEFAULT_MAX_SECONDS",
    "ENV_MAX_MIB",
    "ENV_MAX_SECONDS",
    "Budget",
    "BudgetError",
    "Estimate",
    "check",
    "format_bytes",
    "format_seconds",
    "run_estimate",
    "tune_estimate",
    "check_steps",
]

ENV_MAX_MIB = "DRIVELINES_MAX_MIB"
ENV_MAX_SECONDS = "DRIVELINES_MAX_SECONDS"
#: Default peak memory of one request, MiB (a sixth of the 24 GB test machine).
DEFAULT_MAX_MIB = 4096.0
#: Default run time of one request, s (a default ``ems tune`` takes 35-90 s).
DEFAULT_MAX_SECONDS = 3600.0

# Measured costs (docs/limits.md, peak RSS with /usr/bin/time). A forward run (drivelines perf,
# ems run): a Python step loop plus some twenty float64 series and the loop's lists, about
# 530 B and 15 us a step (up to three loops when the battery cannot take the regeneration); a
# backward run, vectorised over the cycle; an energy-management run (plant arrays per step and
# engine speed, the strategy's loop). The base is the process itself (numpy, the compiled model;
# ems with numba loaded).
_RUN_COST = {
    # kind: (base bytes, bytes per step, seconds per step)
    "forward": (60e6, 560.0, 20e-6),
    "backward": (60e6, 150.0, 2e-6),
    "energy": (160e6, 300.0, 10e-6),
}


class BudgetError(ParameterError):
    """A request whose estimated memory or time exceeds the budget (:func:`check`)."""


def format_bytes(n: float) -> str:
    """``1.5 GiB``, ``320 MiB``, ``12 KiB`` (binary units)."""
    for unit, size in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= size:
            v = n / size
            return f"{v:.3g} {unit}" if v >= 10 else f"{v:.2f}".rstrip("0").rstrip(".") + f" {unit}"
    return f"{n:.0f} B"


def format_seconds(s: float) -> str:
    """``3.2 days``, ``4.1 h``, ``12 min``, ``40 s``."""
    for unit, size in (("years", 365.25 * 86400), ("days", 86400), ("h", 3600), ("min", 60)):
        if s >= size:
            return f"{s / size:.3g} {unit}"
    return f"{s:.2g} s"


def _limit(environ: Mapping[str, str], name: str, default: float) -> float:
    text = environ.get(name)
    if text is None or not text.strip():
        return default
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if math.isnan(value) or value < 0:
        raise ParameterError(f"{name}={text!r}: must be a number >= 0 (0 or inf: no limit)")
    return math.inf if value == 0 else value


@dataclass(frozen=True)
class Budget:
    """The limits of one request.

    Attributes
    ----------
    max_bytes : float
        Peak memory, bytes (``inf``: no limit).
    max_seconds : float
        Run time, s (``inf``: no limit).
    """

    max_bytes: float = DEFAULT_MAX_MIB * 2**20
    max_seconds: float = DEFAULT_MAX_SECONDS

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None) -> Budget:
        """The budget set by ``DRIVELINES_MAX_MIB`` / ``DRIVELINES_MAX_SECONDS`` (defaults
        4096 MiB and 3600 s; ``0`` or ``inf``: no limit)."""
        env = os.environ if environ is None else environ
        return cls(
            _limit(env, ENV_MAX_MIB, DEFAULT_MAX_MIB) * 2**20,
            _limit(env, ENV_MAX_SECONDS, DEFAULT_MAX_SECONDS),
        )


@dataclass(frozen=True)
class Estimate:
    """What a request will take.

    Attributes
    ----------
    what : str
        The request in words, for the message (``"forward run of 1e+11 steps of 0.01 s"``).
    bytes : float
        Peak memory of the process, bytes.
    seconds : float
        Run time, s.
    hint : str
        How to make the request smaller (``"a larger --dt or a shorter --duration"``).
    """

    what: str
    bytes: float
    seconds: float
    hint: str = ""

    def text(self) -> str:
        """``about 745 GiB and 17 days``."""
        return f"about {format_bytes(self.bytes)} and {format_seconds(self.seconds)}"


def check(estimate: Estimate, budget: Budget | None = None) -> Estimate:
    """Refuse ``estimate`` when it exceeds ``budget`` (default :meth:`Budget.from_env`).

    Returns
    -------
    Estimate
        ``estimate``, when it fits.

    Raises
    ------
    BudgetError
        One line: the request, its estimate, the limit it exceeds and how to raise it.
    """
    b = Budget.from_env() if budget is None else budget
    over = []
    if estimate.bytes > b.max_bytes:
        over.append(f"{format_bytes(b.max_bytes)} of memory ({ENV_MAX_MIB})")
    if estimate.seconds > b.max_seconds:
        over.append(f"{format_seconds(b.max_seconds)} of run time ({ENV_MAX_SECONDS})")
    if over:
        hint = f"; use {estimate.hint}" if estimate.hint else ""
        raise BudgetError(
            f"{estimate.what}: needs {estimate.text()}, over the budget of "
            f"{' and '.join(over)}{hint}, or raise the limit (0: none)"
        )
    return estimate


def run_estimate(kind: str, n_steps: float, what: str, hint: str = "") -> Estimate:
    """The cost of a simulation of ``n_steps`` steps.

    Parameters
    ----------
    kind : {"forward", "backward", "energy"}
        A forward run (step loop), a backward run, an energy-management problem and run.
    n_steps : float
        Steps (may be astronomically large: nothing is allocated here).
    what, hint : str
        See :class:`Estimate`.
    """
    base, per_byte, per_second = _RUN_COST[kind]
    n = float(n_steps)
    return Estimate(what, base + per_byte * n, per_second * n, hint)


def check_steps(kind: str, n_steps: float, what: str, hint: str = "") -> None:
    """:func:`check` of :func:`run_estimate` (the call the simulations make)."""
    check(run_estimate(kind, n_steps, what, hint))


# ems tune: each generation simulates the population vectorised on each cycle in turn (memory
# per member and step of the longest cycle), about 3 us per member-step, plus NSGA-II's
# non-dominated sorting of the parents and offspring (quadratic in the population).
_TUNE_BASE_BYTES = 180e6
_TUNE_BYTES_PER_MEMBER_STEP = 80.0
_TUNE_SECONDS_PER_MEMBER_STEP = 3e-6
_TUNE_SECONDS_PER_PAIR = 1e-8


def tune_estimate(pop: int, gens: int, cycle_steps: list[int]) -> Estimate:
    """The cost of an NSGA-II tuning run (``ems tune``) in one process.

    Parameters
    ----------
    pop, gens : int
        Population size and generations.
    cycle_steps : list of int
        Steps of each tuning cycle.
    """
    steps = [float(n) for n in cycle_steps] or [0.0]
    p, g = float(pop), float(gens)
    seconds = p * g * sum(steps) * _TUNE_SECONDS_PER_MEMBER_STEP
    seconds += g * len(steps) * (2.0 * p) ** 2 * _TUNE_SECONDS_PER_PAIR
    return Estimate(
        f"tuning with a population of {pop} over {gens} generations on {len(steps)} cycle(s)",
        _TUNE_BASE_BYTES + p * max(steps) * _TUNE_BYTES_PER_MEMBER_STEP,
        seconds,
        "a smaller --pop or fewer --gens",
    )
