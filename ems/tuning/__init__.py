"""Tuning strategy parameters (NSGA-II over batched runs, executors, checkpoints).

Names are resolved on first use from the modules below (:mod:`drivelines._exports`).
"""

from typing import TYPE_CHECKING

from drivelines._exports import lazy_exports

_MODULES = ("nsga",)
__getattr__, __dir__ = lazy_exports(__name__, _MODULES)

if TYPE_CHECKING:
    from ems.tuning.nsga import *  # noqa: F403
