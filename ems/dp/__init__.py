"""Dynamic programming: the generic grid solver and the thesis DP on an energy problem.

Names are resolved on first use from the modules below (:mod:`drivelines._exports`).
"""

from typing import TYPE_CHECKING

from drivelines._exports import lazy_exports

_MODULES = ("grid", "problem", "stages", "tables", "strategy")
__getattr__, __dir__ = lazy_exports(__name__, _MODULES)

if TYPE_CHECKING:
    from ems.dp.grid import *  # noqa: F403
    from ems.dp.strategy import *  # noqa: F403
