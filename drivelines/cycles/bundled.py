"""The drive cycles stored inside the package (``drivelines/data/cycles/``, see its
``PROVENANCE.md``): which files there are, where each came from, and reading them once.
"""

from __future__ import annotations

import functools
from importlib import resources

from drivelines.cycles.cycle import Cycle
from drivelines.cycles.files import parse_cycle_csv

__all__ = ["BUNDLED_FILES", "bundled_cycle"]

#: Cycles stored as CSV files inside the package: name -> (file, where the data came from).
BUNDLED_FILES: dict[str, tuple[str, str]] = {
    "udds": ("udds.csv", "US EPA UDDS schedule (fastsim 2.1.5 wheel)"),
    "hwfet": ("hwfet.csv", "US EPA HWFET schedule (fastsim 2.1.5 wheel)"),
    "us06": ("us06.csv", "US EPA US06 schedule (fastsim 2.1.5 wheel)"),
    "sc03": ("sc03.csv", "US EPA SC03 schedule (FASTSim repository, fastsim-core)"),
}


@functools.cache
def bundled_cycle(key: str) -> Cycle:
    """One stored cycle, read from the package data on first use and cached.

    Parameters
    ----------
    key : str
        A key of :data:`BUNDLED_FILES` (lower case).

    Returns
    -------
    Cycle
        Named ``key``; ``source`` names the origin and the file.

    Raises
    ------
    KeyError
        If ``key`` is not a stored cycle (callers check names first, see
        :func:`drivelines.cycles.library.load_cycle`).
    """
    filename, origin = BUNDLED_FILES[key]
    res = resources.files("drivelines").joinpath("data", "cycles", filename)
    text = res.read_text(encoding="utf-8")
    t, v, g = parse_cycle_csv(text, f"bundled cycle '{key}'", None)
    return Cycle(
        name=key,
        time_s=t,
        speed_mps=v,
        grade=g,
        source=f"{origin}, drivelines/data/cycles/{filename}",
    )
