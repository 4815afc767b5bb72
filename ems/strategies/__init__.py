"""Causal energy-management strategies (ECMS, R-ECMS, thermostat), their costs, the shared
simulation loop and the strategy registry.

Names are resolved on first use from the modules below (:mod:`drivelines._exports`).
"""

from typing import TYPE_CHECKING

from drivelines._exports import lazy_exports

_MODULES = ("problem", "loop", "ecms", "recms", "rule_based", "registry", "costs", "settings")
__getattr__, __dir__ = lazy_exports(__name__, _MODULES)

if TYPE_CHECKING:
    from ems.strategies.costs import *  # noqa: F403
    from ems.strategies.ecms import *  # noqa: F403
    from ems.strategies.loop import *  # noqa: F403
    from ems.strategies.problem import *  # noqa: F403
    from ems.strategies.recms import *  # noqa: F403
    from ems.strategies.registry import *  # noqa: F403
    from ems.strategies.rule_based import *  # noqa: F403
    from ems.strategies.settings import *  # noqa: F403
