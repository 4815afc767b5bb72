"""Exception hierarchy shared by :mod:`drivelines` and :mod:`ems`.

Every error the toolkit raises on bad input derives from :class:`DrivelineError` and also from
the built-in exception that fits, so callers can catch either. Messages follow the pattern
``where: what, got X (hint)``; the CLIs print ``str(error)`` on one line and exit with code 2.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class DrivelineError(Exception):
    """Base class of every error raised by the toolkit on bad input or an infeasible request."""


class TopologyError(DrivelineError, ValueError):
    """A topology is malformed: unknown block or port, missing wheel, inconsistent kinematics.

    Parameters
    ----------
    problems : list of str
        Every problem found, one message each; they are all reported together.
    """

    def __init__(self, problems: str | Iterable[str]):
        if isinstance(problems, str):
            problems = [problems]
        self.problems = list(problems)
        if len(self.problems) == 1:
            message = self.problems[0]
        else:
            message = f"{len(self.problems)} problems: " + "; ".join(self.problems)
        super().__init__(message)


class BlockArgumentError(TopologyError, TypeError):
    """A block was constructed with an unknown keyword or a misused positional argument.

    It is a :class:`TopologyError` (one line naming the block kind, name and keyword with a
    close-match hint) and also a ``TypeError``, what Python itself raises for a bad call.
    """


class ParameterError(DrivelineError, ValueError):
    """A parameter value is missing, of the wrong type or outside its physical range."""


class InfeasibleError(DrivelineError, RuntimeError):
    """A problem has no solution (a cycle beyond the powertrain, an unreachable SOC window)."""


class InputFileError(DrivelineError, ValueError):
    """A file (TOML topology, CSV cycle) is missing, unreadable or malformed."""


def suggest(name: str, valid: Iterable[str]) -> str:
    """Return a hint naming the valid choices, with the closest match first when there is one.

    Parameters
    ----------
    name : str
        The name that was not recognised.
    valid : iterable of str
        The names that would have been accepted.

    Returns
    -------
    str
        For example ``"did you mean 'fd'? valid: fd, mot, wh"``.
    """
    valid = sorted(valid)
    close = difflib.get_close_matches(name, valid, n=1, cutoff=0.5)
    listing = "valid: " + ", ".join(valid) if valid else "none defined"
    if close:
        return f"did you mean '{close[0]}'? {listing}"
    return listing


def finite_number(name: str, value: object) -> float:
    """``float(value)`` for a named parameter, or a ParameterError for non-numbers and NaN/inf.

    Booleans are rejected (``True`` is not a mass).
    """
    if isinstance(value, bool):
        raise ParameterError(f"parameter '{name}': must be a number, got {value!r}")
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ParameterError(f"parameter '{name}': must be a number, got {value!r}") from None
    if x != x or x in (float("inf"), float("-inf")):
        raise ParameterError(f"parameter '{name}': must be finite, got {value!r}")
    return x
