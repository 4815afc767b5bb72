"""The driver of a forward run: a PI speed controller with the schedule's acceleration as feed
forward (:class:`PIDriver`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from drivelines.errors import ParameterError

__all__ = ["PIDriver"]


@dataclass(frozen=True)
class PIDriver:
    """PI speed controller with the schedule's acceleration as feed forward.

    Desired acceleration ``a = (v_ref(t + dt) - v_ref(t)) / dt + kp e + ki ∫e``,
    ``e = v_ref(t) - v(t)``; the integral is frozen while the actuators saturate
    (anti-windup) and reset while the vehicle stands at a standing schedule. ``kp`` in 1/s,
    ``ki`` in 1/s².
    """

    kp: float = 2.0
    ki: float = 0.5

    def __post_init__(self) -> None:
        for name in ("kp", "ki"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ParameterError(
                    f"PIDriver: {name} must be a finite number >= 0, got {value!r}"
                )

    def desired_accel(
        self, v_ref: float, v_ref_next: float, v: float, integral: float, dt_s: float
    ) -> float:
        """Acceleration asked for over the next step, m/s² (speeds m/s, integral m, step s)."""
        e = v_ref - v
        return (v_ref_next - v_ref) / dt_s + self.kp * e + self.ki * integral

    @staticmethod
    def integrate(
        integral: float, v_ref: float, v: float, dt_s: float, *, standing: bool, saturated: bool
    ) -> float:
        """The speed-error integral after a step, m: reset at a standstill the schedule asks
        for, frozen while the actuators saturate."""
        if standing and v_ref <= 0:
            return 0.0
        if saturated:
            return integral
        return integral + (v_ref - v) * dt_s
