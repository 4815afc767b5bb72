"""Engine fuel models and the unit relations they rest on (thesis Eq. 5.1-5.3): BSFC tables
and the Willans line; used by :class:`drivelines.components.engine.Engine` (see its module
docstring for the derivations).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from drivelines.components._common import (
    J_PER_KWH,
    as_axis,
    as_float,
    as_table,
    bilinear,
    interp1,
)
from drivelines.errors import ParameterError

__all__ = [
    "Q_LHV_GASOLINE_J_PER_KG",
    "Q_LHV_THESIS_J_PER_KG",
    "BsfcTable",
    "FuelModel",
    "WillansFuelModel",
    "bmep_from_torque",
    "bsfc_from_efficiency",
    "efficiency_from_bsfc",
    "torque_from_bmep",
]

#: Lower heating value of gasoline used by default, J/kg (typical market/certification gasoline
#: is about 42.5-44 MJ/kg; see docs/validation.md).
Q_LHV_GASOLINE_J_PER_KG = 43.0e6
#: The thesis value (Appendix C: 0.013 kWh/g = 46.8 MJ/kg, closer to gasoline's higher heating
#: value).
Q_LHV_THESIS_J_PER_KG = 0.013 * J_PER_KWH * 1000.0

_TOL = 1e-9


# ---------------------------------------------------------------------------------------------
# conversions
# ---------------------------------------------------------------------------------------------
def torque_from_bmep(
    bmep_bar: ArrayLike, n_cyl: int, v_cyl_m3: float, n_r: int = 2
) -> NDArray[np.float64]:
    """Brake torque from brake mean effective pressure (thesis Eq. 5.1, corrected).

    Parameters
    ----------
    bmep_bar : array_like
        Brake mean effective pressure, bar.
    n_cyl : int
        Number of cylinders.
    v_cyl_m3 : float
        Displacement of one cylinder, m^3.
    n_r : int, optional
        Crankshaft revolutions per working cycle (2 for four-stroke, 1 for two-stroke).

    Returns
    -------
    numpy.ndarray
        Torque, N m: ``n_cyl v_cyl bmep 1e5 / (2 pi n_r)``.
    """
    return n_cyl * v_cyl_m3 * np.asarray(bmep_bar, dtype=float) * 1e5 / (2.0 * np.pi * n_r)


def bmep_from_torque(
    torque_nm: ArrayLike, n_cyl: int, v_cyl_m3: float, n_r: int = 2
) -> NDArray[np.float64]:
    """Inverse of :func:`torque_from_bmep`: bmep in bar from torque in N m."""
    return np.asarray(torque_nm, dtype=float) * 2.0 * np.pi * n_r / (n_cyl * v_cyl_m3 * 1e5)


def efficiency_from_bsfc(
    bsfc_g_per_kwh: ArrayLike, q_lhv_j_per_kg: float = Q_LHV_GASOLINE_J_PER_KG
) -> NDArray[np.float64]:
    """Brake efficiency ``eta = 3.6e9 / (BSFC [g/kWh] * Q_LHV [J/kg])`` (0 for infinite BSFC)."""
    b = np.asarray(bsfc_g_per_kwh, dtype=float)
    with np.errstate(divide="ignore"):
        return np.where(np.isfinite(b) & (b > 0), J_PER_KWH * 1000.0 / (b * q_lhv_j_per_kg), 0.0)


def bsfc_from_efficiency(
    efficiency: ArrayLike, q_lhv_j_per_kg: float = Q_LHV_GASOLINE_J_PER_KG
) -> NDArray[np.float64]:
    """BSFC in g/kWh from brake efficiency (``inf`` where the efficiency is <= 0)."""
    e = np.asarray(efficiency, dtype=float)
    with np.errstate(divide="ignore"):
        return np.where(
            e > 0, J_PER_KWH * 1000.0 / (np.maximum(e, 1e-300) * q_lhv_j_per_kg), np.inf
        )


# ---------------------------------------------------------------------------------------------
# fuel models
# ---------------------------------------------------------------------------------------------
class FuelModel(Protocol):
    """Fuel-consumption model: fuel mass rate from speed and torque."""

    def fuel_rate_g_per_s(
        self,
        speed_radps: NDArray[np.float64],
        torque_nm: NDArray[np.float64],
        q_lhv_j_per_kg: float,
    ) -> NDArray[np.float64]:
        """Fuel mass rate in g/s (>= 0, finite) at the operating points."""
        ...


class BsfcTable:
    """Tabulated BSFC over (speed, torque), bilinear interpolation clamped at the grid edges.

    Parameters
    ----------
    speed_radps : array_like
        Speed breakpoints, rad/s, strictly increasing.
    torque_nm : array_like
        Torque breakpoints, N m, strictly increasing.
    bsfc_g_per_kwh : array_like
        BSFC table, shape (n_speed, n_torque), g/kWh, finite and > 0.

    Notes
    -----
    ``mdot = BSFC * P / 3.6e6`` (g/s), so zero torque gives zero fuel: a measured BSFC map has no
    idle-fuel information.
    """

    def __init__(self, speed_radps: ArrayLike, torque_nm: ArrayLike, bsfc_g_per_kwh: ArrayLike):
        where = "BsfcTable"
        self.speed_radps = as_axis(where, "speed_radps", speed_radps)
        self.torque_nm = as_axis(where, "torque_nm", torque_nm)
        self.bsfc = as_table(
            where, "bsfc_g_per_kwh", bsfc_g_per_kwh, (self.speed_radps.size, self.torque_nm.size)
        )
        if np.any(self.bsfc <= 0):
            raise ParameterError(f"{where}: bsfc_g_per_kwh must be > 0, got {self.bsfc.min():g}")

    def bsfc_g_per_kwh(self, speed_radps: ArrayLike, torque_nm: ArrayLike) -> NDArray[np.float64]:
        """Interpolated BSFC, g/kWh."""
        return bilinear(speed_radps, torque_nm, self.speed_radps, self.torque_nm, self.bsfc)

    def fuel_rate_g_per_s(
        self,
        speed_radps: ArrayLike,
        torque_nm: ArrayLike,
        q_lhv_j_per_kg: float = Q_LHV_GASOLINE_J_PER_KG,
    ) -> NDArray[np.float64]:
        """Fuel rate ``BSFC * max(P, 0) / 3.6e6`` in g/s."""
        w, t = np.broadcast_arrays(np.asarray(speed_radps, float), np.asarray(torque_nm, float))
        power = np.maximum(w * t, 0.0)
        return self.bsfc_g_per_kwh(w, t) * power / J_PER_KWH


class WillansFuelModel:
    """Willans-line fuel model with Chen-Flynn friction and throttling losses.

    Brake mean effective pressure is written as indicated minus losses (Guzzella & Onder's
    Willans form ``p_me = e p_mphi - p_me0``)::

        p_me  = p_mi - p_mf - p_mp
        p_mf  = A + B p_max + C c_m + D c_m^2           (Chen & Flynn 1965 friction)
        p_max = k_pmax p_mi                             (peak pressure grows with load)
        p_mp  = k_p (1 - p_mi / p_mi_wot(n))            (throttling: k_p at zero load, 0 at WOT)
        p_mphi = p_mi / e(n, x)                         (fuel mep, x = p_mi / p_mi_wot)
        e(n, x) = e_max [1 - k_n ((n - n_opt)/n_opt)^2] [1 - k_en max(0, (x - x_en)/(1 - x_en))^2]

    with ``c_m = 2 stroke n`` the mean piston speed (m/s), ``n`` in rev/s, all pressures in bar.
    For a given brake torque these are linear in ``p_mi`` and solved in closed form; the brake
    efficiency is ``eta = p_me / p_mphi = e p_me / (p_me + p_mf + p_mp)`` and the fuel rate
    ``mdot = p_mphi 1e5 V_d n / (n_r Q_LHV)``.

    Parameters
    ----------
    n_cyl, v_cyl_m3, n_r : int, float, int
        Cylinder count, single-cylinder displacement (m^3), revolutions per cycle.
    stroke_m : float
        Piston stroke, m.
    wot_speed_radps, wot_torque_nm : array_like
        Full-load (wide-open-throttle) torque curve used for ``p_mi_wot``.
    e_max : float
        Peak indicated fuel-conversion efficiency.
    n_opt_radps : float
        Speed of the highest indicated efficiency, rad/s.
    k_n : float
        Curvature of the speed penalty on ``e``.
    friction_bar : tuple of float
        Chen-Flynn ``(A bar, B -, C bar/(m/s), D bar/(m/s)^2)``.
    k_pmax : float
        Peak cylinder pressure per bar of indicated mep.
    k_p_bar : float
        Pumping mep at zero load, bar.
    x_en, k_en : float
        Full-load enrichment onset (load fraction) and efficiency penalty at WOT.
    """

    def __init__(
        self,
        n_cyl: int,
        v_cyl_m3: float,
        n_r: int,
        stroke_m: float,
        wot_speed_radps: ArrayLike,
        wot_torque_nm: ArrayLike,
        *,
        e_max: float,
        n_opt_radps: float,
        k_n: float,
        friction_bar: tuple[float, float, float, float],
        k_pmax: float,
        k_p_bar: float,
        x_en: float,
        k_en: float,
    ):
        where = "WillansFuelModel"
        self.n_cyl = int(n_cyl)
        self.v_cyl_m3 = as_float(where, "v_cyl_m3", v_cyl_m3, positive=True)
        self.n_r = int(n_r)
        self.stroke_m = as_float(where, "stroke_m", stroke_m, positive=True)
        self.wot_speed_radps = as_axis(where, "wot_speed_radps", wot_speed_radps)
        self.wot_torque_nm = as_table(
            where, "wot_torque_nm", wot_torque_nm, self.wot_speed_radps.shape
        )
        self.e_max = as_float(where, "e_max", e_max, positive=True)
        if self.e_max >= 1:
            raise ParameterError(f"{where}: e_max must be < 1, got {self.e_max:g}")
        self.n_opt_radps = as_float(where, "n_opt_radps", n_opt_radps, positive=True)
        self.k_n = as_float(where, "k_n", k_n, nonnegative=True)
        if len(friction_bar) != 4:
            raise ParameterError(
                f"{where}: friction_bar must be (A, B, C, D), got {len(friction_bar)} values"
            )
        self.a_bar, self.b, self.c_bar, self.d_bar = (
            as_float(where, n, v, nonnegative=True)
            for n, v in zip(("A", "B", "C", "D"), friction_bar)
        )
        self.k_pmax = as_float(where, "k_pmax", k_pmax, nonnegative=True)
        if self.b * self.k_pmax >= 1:
            raise ParameterError(f"{where}: B*k_pmax must be < 1, got {self.b * self.k_pmax:g}")
        self.k_p_bar = as_float(where, "k_p_bar", k_p_bar, nonnegative=True)
        self.x_en = as_float(where, "x_en", x_en, nonnegative=True)
        if self.x_en >= 1:
            raise ParameterError(f"{where}: x_en must be < 1, got {self.x_en:g}")
        self.k_en = as_float(where, "k_en", k_en, nonnegative=True)
        if self.k_en >= 1:
            raise ParameterError(f"{where}: k_en must be < 1, got {self.k_en:g}")

    @property
    def displacement_m3(self) -> float:
        """Total displacement, m^3."""
        return self.n_cyl * self.v_cyl_m3

    def _bmep_bar(self, torque_nm: NDArray[np.float64]) -> NDArray[np.float64]:
        return bmep_from_torque(torque_nm, self.n_cyl, self.v_cyl_m3, self.n_r)

    def breakdown(
        self, speed_radps: ArrayLike, torque_nm: ArrayLike
    ) -> dict[str, NDArray[np.float64]]:
        """Mean effective pressures (bar) and efficiencies at the operating points.

        Returns
        -------
        dict
            ``p_me, p_mi, p_mf, p_mp, p_mphi`` (bar), ``c_m`` (m/s), ``load`` (``p_mi/p_mi_wot``),
            ``e`` (indicated efficiency) and ``eta`` (brake efficiency, 0 where ``p_me <= 0``).
        """
        w, t = np.broadcast_arrays(np.asarray(speed_radps, float), np.asarray(torque_nm, float))
        w_eval = np.maximum(w, 1e-6)
        n = w_eval / (2.0 * np.pi)
        c_m = 2.0 * self.stroke_m * n
        f0 = self.a_bar + self.c_bar * c_m + self.d_bar * c_m**2
        bk = self.b * self.k_pmax
        p_me_wot = self._bmep_bar(interp1(w_eval, self.wot_speed_radps, self.wot_torque_nm))
        p_mi_wot = (np.maximum(p_me_wot, 0.0) + f0) / (1.0 - bk)
        p_me = self._bmep_bar(t)
        p_mi = (p_me + f0 + self.k_p_bar) / (1.0 - bk + self.k_p_bar / p_mi_wot)
        p_mi = np.maximum(p_mi, 0.0)  # motored beyond friction: fuel cut
        load = p_mi / p_mi_wot
        speed_factor = 1.0 - self.k_n * ((w_eval - self.n_opt_radps) / self.n_opt_radps) ** 2
        speed_factor = np.maximum(speed_factor, 0.05)
        rich = np.maximum(0.0, (load - self.x_en) / (1.0 - self.x_en))
        e = self.e_max * speed_factor * (1.0 - self.k_en * np.minimum(rich, 1.5) ** 2)
        e = np.maximum(e, 0.01)
        p_mphi = p_mi / e
        p_mf = self.a_bar + self.b * self.k_pmax * p_mi + self.c_bar * c_m + self.d_bar * c_m**2
        p_mp = np.maximum(self.k_p_bar * (1.0 - load), 0.0)
        eta = np.zeros_like(p_me)
        np.divide(p_me, p_mphi, out=eta, where=(p_me > 0) & (p_mphi > 0))
        return {
            "p_me": p_me,
            "p_mi": p_mi,
            "p_mf": p_mf,
            "p_mp": p_mp,
            "p_mphi": p_mphi,
            "c_m": c_m,
            "load": load,
            "e": e,
            "eta": eta,
        }

    def fuel_rate_g_per_s(
        self,
        speed_radps: ArrayLike,
        torque_nm: ArrayLike,
        q_lhv_j_per_kg: float = Q_LHV_GASOLINE_J_PER_KG,
    ) -> NDArray[np.float64]:
        """Fuel rate ``p_mphi 1e5 V_d n / (n_r Q_LHV)`` converted to g/s (0 at zero speed)."""
        w, t = np.broadcast_arrays(np.asarray(speed_radps, float), np.asarray(torque_nm, float))
        p_mphi = self.breakdown(w, t)["p_mphi"]
        n = np.maximum(w, 0.0) / (2.0 * np.pi)
        return p_mphi * 1e5 * self.displacement_m3 * n / (self.n_r * q_lhv_j_per_kg) * 1000.0


# ---------------------------------------------------------------------------------------------
# engine
# ---------------------------------------------------------------------------------------------
