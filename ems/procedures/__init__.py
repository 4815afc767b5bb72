"""Test procedures: the BEV label (full depletion) and the charge-sustaining procedures
(CS test, 5-cycle sequence and BEVx label, MDT sweep; :mod:`ems.procedures.charge_sustaining`
re-exports them).

Names are resolved on first use from the modules below (:mod:`drivelines._exports`).
"""

from typing import TYPE_CHECKING

from drivelines._exports import lazy_exports

_MODULES = ("bev", "cs_test", "five_cycle", "mdt_sweep", "cs_report", "charge_sustaining")
__getattr__, __dir__ = lazy_exports(__name__, _MODULES)

if TYPE_CHECKING:
    from ems.procedures.bev import *  # noqa: F403
    from ems.procedures.cs_report import *  # noqa: F403
    from ems.procedures.cs_test import *  # noqa: F403
    from ems.procedures.five_cycle import *  # noqa: F403
    from ems.procedures.mdt_sweep import *  # noqa: F403
