"""Drive cycles: bundled EPA schedules, CSV files, composition, EPA trace tolerance.

Names are resolved on first use from the modules below (:mod:`drivelines._exports`).
"""

from typing import TYPE_CHECKING

from drivelines._exports import lazy_exports

_MODULES = ("cycles",)
__getattr__, __dir__ = lazy_exports(__name__, _MODULES)

if TYPE_CHECKING:
    from drivelines.cycles.cycles import *  # noqa: F403
