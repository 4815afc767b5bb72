"""Compatibility module: the drive-cycle names under their old dotted path.

``drivelines.cycles.cycles`` was split into :mod:`~drivelines.cycles.cycle` (the Cycle type),
:mod:`~drivelines.cycles.files` (CSV format), :mod:`~drivelines.cycles.bundled` (stored data),
:mod:`~drivelines.cycles.library` (names, ``load_cycle``), :mod:`~drivelines.cycles.compose`
(FTP-75, stitch, repeat, soak) and :mod:`~drivelines.cycles.tolerance` (``check_trace``). This
module only re-exports them, with the unit constants it used to expose, so that existing
``from drivelines.cycles.cycles import ...`` keeps working; new code imports from
``drivelines.cycles``.
"""

from __future__ import annotations

from drivelines.cycles.compose import (
    FTP75_SOAK_S,
    add_soak,
    ftp75,
    ftp75_bags,
    repeat,
    stitch,
)
from drivelines.cycles.cycle import STANDSTILL_MPS, Cycle
from drivelines.cycles.library import (
    BUNDLED_CYCLES,
    CYCLE_DIR_ENV,
    available_cycles,
    cycles_summary,
    load_cycle,
)
from drivelines.cycles.tolerance import TraceCheck, check_trace
from drivelines.units import M_PER_MI, MPS_PER_KPH, MPS_PER_MPH

__all__ = [
    "BUNDLED_CYCLES",
    "CYCLE_DIR_ENV",
    "FTP75_SOAK_S",
    "M_PER_MI",
    "MPS_PER_KPH",
    "MPS_PER_MPH",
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
