"""Settings of the simulations, with their defaults (the functions' keyword defaults and the
CLI help read them from here)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from drivelines.errors import ParameterError
from drivelines.vehicle.loads import DRIVER_KG

__all__ = ["PerfSettings", "SimSettings"]


def _check(
    owner: str, name: str, value: object, *, positive: bool, upper: float | None = None
) -> None:
    ok = False
    if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
        ok = (value > 0 if positive else value >= 0) and (upper is None or value <= upper)
    if not ok:
        bound = f"in (0, {upper:g}]" if upper is not None else "> 0" if positive else ">= 0"
        raise ParameterError(f"{owner}: {name} must be {bound}, got {value!r}")


@dataclass(frozen=True)
class SimSettings:
    """A forward run's step and start.

    Attributes
    ----------
    dt_s : float
        Integration step, s (0 < dt <= 1).
    soc_initial : float or None
        Initial SOC (-); ``None``: :data:`~drivelines.sim.DEFAULT_SOC_INITIAL`.
    """

    dt_s: float = 0.1
    soc_initial: float | None = None

    def __post_init__(self) -> None:
        _check("forward", "dt_s", self.dt_s, positive=True, upper=1.0)


@dataclass(frozen=True)
class PerfSettings:
    """The full-pedal acceleration test (:func:`~drivelines.sim.performance`).

    Attributes
    ----------
    load_kg : float or None
        Load on top of the curb mass for the test, kg (default one driver, 75 kg), unless the
        vehicle's ``m`` or ``load_kg`` was set explicitly; ``None`` keeps the vehicle's mass.
    dt_s : float
        Step, s.
    duration_s : float
        Length of the run, s; the top speed is the highest speed reached.
    soc_initial : float or None
        Initial SOC (-); ``None``: the battery's ``soc_max`` (a full battery).
    """

    load_kg: float | None = DRIVER_KG
    dt_s: float = 0.01
    duration_s: float = 120.0
    soc_initial: float | None = None

    def __post_init__(self) -> None:
        if self.load_kg is not None:
            _check("performance", "load_kg", self.load_kg, positive=False)
        _check("performance", "dt_s", self.dt_s, positive=True, upper=1.0)
        _check("performance", "duration_s", self.duration_s, positive=True)

    @classmethod
    def help(cls, name: str) -> str:
        """The default of field ``name`` as CLI help text (``"0.01"``)."""
        if name not in {f.name for f in fields(cls)}:
            raise ParameterError(f"PerfSettings: no setting '{name}'")
        default = getattr(cls, name)
        return f"{default:g}" if isinstance(default, float) else str(default)
