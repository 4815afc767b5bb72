"""Vehicles: vehicle files (spec), their assembly (build), the Vehicle, road load, lateral model.

Names are resolved on first use from the modules below (:mod:`drivelines._exports`).
"""

from typing import TYPE_CHECKING

from drivelines._exports import lazy_exports

_MODULES = ("vehicle", "spec", "build", "roadload", "lateral", "loads")
__getattr__, __dir__ = lazy_exports(__name__, _MODULES)

if TYPE_CHECKING:
    from drivelines.vehicle.build import *  # noqa: F403
    from drivelines.vehicle.lateral import *  # noqa: F403
    from drivelines.vehicle.loads import *  # noqa: F403
    from drivelines.vehicle.roadload import *  # noqa: F403
    from drivelines.vehicle.spec import *  # noqa: F403
    from drivelines.vehicle.vehicle import *  # noqa: F403
