"""Simulation of a vehicle over a cycle: backward, forward (PI driver), performance runs.

Names are resolved on first use from the modules below (:mod:`drivelines._exports`).
"""

from typing import TYPE_CHECKING

from drivelines._exports import lazy_exports

_MODULES = ("simulate", "demand", "plant")
__getattr__, __dir__ = lazy_exports(__name__, _MODULES)

if TYPE_CHECKING:
    from drivelines.sim.demand import *  # noqa: F403
    from drivelines.sim.plant import *  # noqa: F403
    from drivelines.sim.simulate import *  # noqa: F403
