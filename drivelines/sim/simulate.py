"""Compatibility module: the old home of the simulations, split into
:mod:`drivelines.sim.backward`, :mod:`~drivelines.sim.forward`, :mod:`~drivelines.sim.driver`,
:mod:`~drivelines.sim.performance`, :mod:`~drivelines.sim.results`,
:mod:`~drivelines.sim.battery_side` and :mod:`~drivelines.sim.settings`.

It only re-exports their names so that ``from drivelines.sim.simulate import backward`` keeps
working; new code imports from the package (``from drivelines.sim import backward``).
"""

from drivelines.sim.backward import backward
from drivelines.sim.battery_side import DEFAULT_SOC_INITIAL, recharge_energy_wh
from drivelines.sim.battery_side import SOC_PASSES as _SOC_PASSES
from drivelines.sim.driver import PIDriver
from drivelines.sim.forward import forward
from drivelines.sim.performance import performance
from drivelines.sim.results import Issue, SimResult, write_atomic
from drivelines.sim.settings import PerfSettings, SimSettings

__all__ = [
    "DEFAULT_SOC_INITIAL",
    "Issue",
    "PIDriver",
    "PerfSettings",
    "SimResult",
    "SimSettings",
    "backward",
    "forward",
    "performance",
    "recharge_energy_wh",
    "write_atomic",
]
_ = _SOC_PASSES  # imported by tests/ems/test_physics_once.py under its old name
