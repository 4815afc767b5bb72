"""What every result object offers, and the JSON conversion they share.

Simulation, strategy, DP, tuning and procedure results all follow :class:`Result`:
``summary()`` gives the headline numbers as plain JSON-ready values (what ``--json`` prints),
``to_json(path)`` writes them (and, where a result has time series, the series) atomically.
Live objects (vehicles, problems, solvers) are never part of a summary.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["Result", "jsonable"]


@runtime_checkable
class Result(Protocol):
    """The result protocol: headline numbers as JSON-ready data, and a JSON file."""

    def summary(self) -> dict[str, Any]:
        """Headline numbers (floats, ints, strings, lists, dicts; non-finite floats as None)."""
        ...

    def to_json(self, path: str | os.PathLike[str]) -> Path:
        """Write the result as JSON to ``path`` atomically; returns the path."""
        ...


def jsonable(obj: Any) -> Any:
    """A JSON-safe copy: numpy scalars and arrays to Python, non-finite floats to ``None``.

    Dictionary keys become strings; tuples become lists. Anything else is returned unchanged
    (``json.dumps`` then rejects what it cannot write).
    """
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
