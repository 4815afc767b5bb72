"""Regenerative-braking blending and auxiliary loads (thesis §2.5.3, Fig. 2.10).

The thesis defines the blending factor as the split between regenerative and friction braking
and calibrates it "as a function of the vehicle speed" so that the simulated SOC matches the
INL/ANL measurements on UDDS and HWFET (Fig. 2.10; the curve itself is only given as a
figure). Regeneration has to fade out at low speed because the machine cannot hold the car at
standstill and its generating efficiency collapses at low speed.

:class:`BrakeBlending` returns the fraction of the braking demand at the wheels sent to the
motor, as a piecewise-linear function of speed that is exactly 0 at standstill; the regenerative
part is then limited by the motor's generating torque, and the rest goes to the friction brakes.
Sign convention: braking torques/forces/powers are **negative** (same sign as the demand).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from drivelines.components._common import as_axis, as_float, as_table, interp1
from drivelines.errors import ParameterError
from drivelines.units import MPS_PER_MPH

__all__ = ["AuxiliaryLoad", "BrakeBlending"]


class BrakeBlending:
    """Fraction of the braking demand sent to the electric machine, over vehicle speed.

    Parameters
    ----------
    speed_mps : array_like
        Speed breakpoints, m/s, strictly increasing, starting at 0.
    fraction : array_like
        Regenerative fraction at the breakpoints, in [0, 1]; must be 0 at 0 m/s. Constant
        beyond the last breakpoint.

    Notes
    -----
    The default (:meth:`ramp` with 1.5 -> 5 m/s) ramps linearly from 0 below 1.5 m/s (5.4 km/h)
    to 1 at 5 m/s (18 km/h), which is the shape of FASTSim's logistic regen curve (about 0.4 at
    5 mph and 0.97 at 10 mph, see :meth:`fastsim`) with an exact zero at standstill.
    """

    def __init__(self, speed_mps: ArrayLike, fraction: ArrayLike):
        where = "BrakeBlending"
        self.speed_mps = as_axis(where, "speed_mps", speed_mps)
        self.fraction = as_table(where, "fraction", fraction, self.speed_mps.shape)
        if self.speed_mps[0] != 0.0:
            raise ParameterError(f"{where}: speed_mps must start at 0, got {self.speed_mps[0]:g}")
        if self.fraction[0] != 0.0:
            raise ParameterError(
                f"{where}: fraction must be 0 at standstill, got {self.fraction[0]:g}"
            )
        if np.any(self.fraction < 0) or np.any(self.fraction > 1):
            raise ParameterError(
                f"{where}: fraction must be in [0, 1], got "
                f"{self.fraction.min():g}..{self.fraction.max():g}"
            )

    @classmethod
    def ramp(
        cls, v_start_mps: float = 1.5, v_full_mps: float = 5.0, max_fraction: float = 1.0
    ) -> BrakeBlending:
        """0 up to ``v_start_mps``, linear to ``max_fraction`` at ``v_full_mps``, then flat.

        Parameters
        ----------
        v_start_mps : float, optional
            Speed below which there is no regeneration, m/s (>= 0).
        v_full_mps : float, optional
            Speed from which ``max_fraction`` applies, m/s (> ``v_start_mps``).
        max_fraction : float, optional
            Regenerative fraction at speed, in (0, 1].

        Returns
        -------
        BrakeBlending
        """
        v0 = as_float("BrakeBlending.ramp", "v_start_mps", v_start_mps, nonnegative=True)
        v1 = as_float("BrakeBlending.ramp", "v_full_mps", v_full_mps, positive=True)
        f = as_float("BrakeBlending.ramp", "max_fraction", max_fraction, positive=True)
        if v1 <= v0:
            raise ParameterError(
                f"BrakeBlending.ramp: v_full_mps must exceed v_start_mps, got {v1:g} <= {v0:g}"
            )
        if v0 == 0.0:
            return cls([0.0, v1], [0.0, f])
        return cls([0.0, v0, v1], [0.0, 0.0, f])

    @classmethod
    def fastsim(
        cls,
        max_regen: float = 0.98,
        regen_a: float = 500.0,
        regen_b: float = 0.99,
        v_max_mps: float = 45.0,
        n_points: int = 91,
    ) -> BrakeBlending:
        """FASTSim's regen limit ``max_regen / (1 + a exp(-b (mph + 1)))`` sampled on a table.

        FASTSim 2.1.5 (simdrive.py, ``regen_contrl_lim_kw_perc``) with the 2016 Spark EV
        ``max_regen = 0.98`` and the defaults ``regen_a = 500``, ``regen_b = 0.99``. The logistic
        is 0.0052 at 0 mph; the first table point is set to exactly 0 (standstill).

        Parameters
        ----------
        max_regen, regen_a, regen_b : float, optional
            FASTSim parameters (``regen_b`` per mph).
        v_max_mps : float, optional
            Last table speed, m/s.
        n_points : int, optional
            Number of table points.

        Returns
        -------
        BrakeBlending
        """
        v = np.linspace(
            0.0,
            as_float("BrakeBlending.fastsim", "v_max_mps", v_max_mps, positive=True),
            int(n_points),
        )
        f = max_regen / (1.0 + regen_a * np.exp(-regen_b * (v / MPS_PER_MPH + 1.0)))
        f[0] = 0.0
        return cls(v, f)

    def factor(self, v_mps: ArrayLike) -> NDArray[np.float64]:
        """Regenerative fraction at speed ``|v_mps|`` (m/s), in [0, 1]."""
        return interp1(np.abs(np.asarray(v_mps, dtype=float)), self.speed_mps, self.fraction)

    def split(
        self,
        v_mps: ArrayLike,
        brake_demand: ArrayLike,
        regen_limit: ArrayLike,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Split a braking demand into regenerative and friction parts.

        Parameters
        ----------
        v_mps : array_like
            Vehicle speed, m/s.
        brake_demand : array_like
            Braking demand (torque in N m, force in N or power in W at the wheels), <= 0.
            Positive values (traction) pass through as zero braking.
        regen_limit : array_like
            Most negative regenerative value the machine can take, in the same quantity and
            frame (e.g. ``motor.min_torque(w) * gear_ratio`` at the wheels), <= 0.

        Returns
        -------
        regen : numpy.ndarray
            Part sent to the machine (<= 0), ``max(factor * demand, regen_limit)``.
        friction : numpy.ndarray
            Part for the friction brakes (<= 0), ``demand - regen``.
        """
        v, d, lim = np.broadcast_arrays(
            np.asarray(v_mps, float),
            np.asarray(brake_demand, float),
            np.asarray(regen_limit, float),
        )
        braking = np.minimum(d, 0.0)
        regen = np.maximum(self.factor(v) * braking, np.minimum(lim, 0.0))
        return regen, braking - regen

    def __repr__(self) -> str:
        return f"BrakeBlending({self.speed_mps.size} points, max {self.fraction.max():g})"


class AuxiliaryLoad:
    """Constant electrical auxiliary load (HVAC, 12 V DC/DC, electronics).

    Parameters
    ----------
    power_w : float, optional
        Electrical power drawn from the high-voltage bus, W (>= 0; default 0). The FASTSim
        2016 Spark EV record uses ``aux_kw = 0.25`` (250 W).
    """

    def __init__(self, power_w: float = 0.0):
        self.power_w = as_float("AuxiliaryLoad", "power_w", power_w, nonnegative=True)

    def power(self, like: ArrayLike = 0.0) -> NDArray[np.float64]:
        """The load as an array shaped like ``like`` (e.g. the time vector), W."""
        return np.full(np.shape(like), self.power_w)

    def __repr__(self) -> str:
        return f"AuxiliaryLoad(power_w={self.power_w:g})"
