"""The physical domain of a road-load law's coefficients (checked when the vehicle is built,
:class:`drivelines.vehicle.roadload.RoadLoadLaw`): a road load opposes motion at every speed."""

from __future__ import annotations

import numpy as np

from drivelines.errors import ParameterError

__all__ = ["LAW_NAMES", "coastdown_domain"]

#: The coefficients' names by law kind, for messages when the caller gives none.
LAW_NAMES = {
    "epa_coastdown": ("a_lbf", "b_lbf_per_mph", "c_lbf_per_mph2"),
    "physical": ("f0", "fs_s_per_m", "cd", "frontal_area_m2"),
}


def coastdown_domain(a: float, b: float, c: float, names: tuple[str, ...]) -> None:
    """The physical domain of coast-down coefficients: the road load opposes motion at every
    forward speed, ``A + B v + C v^2 >= 0`` for ``v >= 0``: ``A >= 0``, ``C >= 0`` and
    ``B >= -2 sqrt(A C)`` (a fitted B may be negative, not below that)."""
    for name, value, what in ((names[0], a, "rolling"), (names[2], c, "aerodynamic")):
        if value < 0:
            raise ParameterError(
                f"parameter '{name}': must be >= 0 (the {what} term of the road load "
                f"opposes motion), got {value:g}"
            )
    b_min = -2.0 * float(np.sqrt(a * c))
    if b < b_min:
        v = -b / (2.0 * c) if c > 0 else float("inf")
        at = f"around {v:.3g} mph" if np.isfinite(v) else "at high speed"
        raise ParameterError(
            f"parameter '{names[1]}': must be >= -2 sqrt(A C) = {b_min:.4g}, got {b:g} (the "
            f"road load A + B v + C v^2 would push the vehicle {at})"
        )
