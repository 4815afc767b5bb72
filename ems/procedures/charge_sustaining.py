"""Former home of the charge-sustaining procedures, kept so that its imports keep working.

The procedures now live in one module per job: :mod:`ems.procedures.cs_test` (the CS test of
one cycle, J1711, the cycles), :mod:`ems.procedures.five_cycle` (the stitched 5-cycle
sequence and the BEVx label), :mod:`ems.procedures.mdt_sweep` (Table 5.20) and
:mod:`ems.procedures.cs_report` (the report type, its text and figure). This module only
re-exports their names (``ems.procedures`` exports them too).
"""

from __future__ import annotations

from ems.procedures.cs_report import ProcedureReport, format_report, plot_report
from ems.procedures.cs_test import (
    AC_OFF_W,
    AC_ON_W,
    CS_CYCLES,
    CYCLE_AUX_W,
    J1711_LIMIT,
    CSSettings,
    apu_best_efficiency,
    charge_sustaining_test,
    corrected_fuel_g,
    cs_cycles,
    cs_run,
    default_cycle_dir,
    dwell_episodes,
    j1711,
    load_cs_cycle,
    short_dwells,
)
from ems.procedures.five_cycle import (
    FIVE_CYCLE_SEQUENCE,
    LABEL_MDT_S,
    MIN_ELECTRIC_RANGE_MI,
    THESIS_LABEL,
    bevx_label,
    five_cycle,
    five_cycle_problem,
)
from ems.procedures.mdt_sweep import THESIS_MDTS_S, mdt_sweep

__all__ = [
    "AC_OFF_W",
    "AC_ON_W",
    "CS_CYCLES",
    "CYCLE_AUX_W",
    "FIVE_CYCLE_SEQUENCE",
    "J1711_LIMIT",
    "LABEL_MDT_S",
    "MIN_ELECTRIC_RANGE_MI",
    "THESIS_LABEL",
    "THESIS_MDTS_S",
    "CSSettings",
    "ProcedureReport",
    "apu_best_efficiency",
    "bevx_label",
    "charge_sustaining_test",
    "corrected_fuel_g",
    "cs_cycles",
    "cs_run",
    "default_cycle_dir",
    "dwell_episodes",
    "five_cycle",
    "five_cycle_problem",
    "format_report",
    "j1711",
    "load_cs_cycle",
    "mdt_sweep",
    "plot_report",
    "short_dwells",
]
