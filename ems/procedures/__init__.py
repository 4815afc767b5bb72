"""Test procedures: the BEV label (full depletion) and the charge-sustaining procedures.

Names are resolved on first use from the modules below (:mod:`drivelines._exports`).
"""

from typing import TYPE_CHECKING

from drivelines._exports import lazy_exports

_MODULES = ("bev", "charge_sustaining")
__getattr__, __dir__ = lazy_exports(__name__, _MODULES)

if TYPE_CHECKING:
    from ems.procedures.bev import *  # noqa: F403
    from ems.procedures.charge_sustaining import *  # noqa: F403
