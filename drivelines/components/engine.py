"""Internal-combustion engine model for the APU (thesis §5.2.1, Eq. 5.1-5.3, Appendix C).

Units: speed in rad/s, torque in N m, power in W, fuel mass rate in g/s, BSFC in g/kWh, lower
heating value in J/kg, mean effective pressures in bar (1 bar = 1e5 Pa) where named ``_bar``.

Relations used (derived independently of the printed thesis equations):

* Mean effective pressure to torque (Eq. 5.1): one cycle produces ``p_me V_d`` of work and takes
  ``n_r`` revolutions (``n_r = 2`` for a four-stroke), so
  ``T = N_cyl V_cyl p_me / (2 pi n_r)`` with ``p_me`` in Pa, i.e.
  ``T = N_cyl V_cyl p_me_bar 1e5 / (2 pi n_r)``. (The thesis calls ``n_r`` "S, revolutions per
  stroke" and gives the torque unit as N/m.)
* Efficiency and BSFC (Eq. 5.2): ``eta = P / (mdot Q_LHV)`` and ``BSFC = mdot / P``, hence
  ``eta = 3.6e9 / (BSFC_g_per_kWh * Q_LHV_J_per_kg)``, i.e. ``eta = 1/(BSFC * Q_LHV)`` with
  BSFC in g/kWh and Q_LHV in kWh/g. (Printed as ``1/BSFC * Q_LHV``.)
* Fuel rate (Eq. 5.3): ``mdot_g_per_s = BSFC * T * w / 3.6e6`` with ``w`` in **rad/s** (the
  thesis says rev/s, which would need a factor 2 pi).

Engine on/off convention: the engine is either **off** (speed 0, torque 0, zero fuel, feasible)
or **running** with ``idle <= speed <= max_speed`` and ``0 <= torque <= max_torque(speed)``.
:meth:`Engine.max_torque` is 0 below idle speed, so any positive torque below idle is
infeasible; a running engine at zero torque burns idle fuel (Willans model). Negative torque
(motoring the engine) is outside the model and flagged infeasible.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from drivelines.components._common import (
    RADPS_TO_RPM,
    RPM_TO_RADPS,
    as_axis,
    as_float,
    as_table,
    interp1,
)
from drivelines.components.fuel_models import (
    _TOL,
    Q_LHV_GASOLINE_J_PER_KG,
    Q_LHV_THESIS_J_PER_KG,
    BsfcTable,
    WillansFuelModel,
    bmep_from_torque,
    bsfc_from_efficiency,
    efficiency_from_bsfc,
    torque_from_bmep,
)
from drivelines.errors import ParameterError

__all__ = [
    "Q_LHV_GASOLINE_J_PER_KG",
    "Q_LHV_THESIS_J_PER_KG",
    "BsfcTable",
    "Engine",
    "OperatingLine",
    "WillansFuelModel",
    "apu_engine",
    "bmep_from_torque",
    "bsfc_from_efficiency",
    "efficiency_from_bsfc",
    "torque_from_bmep",
]


@dataclass(frozen=True)
class OperatingLine:
    """Maximum-efficiency torque for each speed (thesis Fig. 5.3, dashed line).

    Attributes
    ----------
    speed_radps : numpy.ndarray
        Speeds, rad/s.
    torque_nm : numpy.ndarray
        Torque of maximum brake efficiency at each speed, N m.
    efficiency : numpy.ndarray
        That efficiency.
    power_w : numpy.ndarray
        ``torque * speed``, W.
    bsfc_g_per_kwh : numpy.ndarray
        BSFC at those points, g/kWh.
    """

    speed_radps: NDArray[np.float64]
    torque_nm: NDArray[np.float64]
    efficiency: NDArray[np.float64]
    power_w: NDArray[np.float64]
    bsfc_g_per_kwh: NDArray[np.float64]

    @property
    def speed_rpm(self) -> NDArray[np.float64]:
        """Speeds in rpm."""
        return self.speed_radps * RADPS_TO_RPM


class Engine:
    """Spark-ignition engine: full-load curve, speed range and a fuel model.

    Parameters
    ----------
    name : str
        Identifier used in messages.
    fuel_model : BsfcTable or WillansFuelModel
        Object with ``fuel_rate_g_per_s(speed, torque, q_lhv)``.
    max_torque_speed_radps, max_torque_nm : array_like
        Full-load torque curve breakpoints: rad/s and N m.
    idle_speed_radps, max_speed_radps : float
        Running speed range, rad/s.
    n_cyl : int
        Number of cylinders.
    v_cyl_m3 : float
        Single-cylinder displacement, m^3.
    n_r : int, optional
        Revolutions per cycle (2 = four-stroke).
    q_lhv_j_per_kg : float, optional
        Fuel lower heating value, J/kg (default 43.0e6, gasoline).
    mass_kg : float, optional
        Mass, kg (informational).
    inertia_kgm2 : float, optional
        Rotating inertia, kg m^2 (informational).
    """

    def __init__(
        self,
        name: str,
        fuel_model: Any,
        max_torque_speed_radps: ArrayLike,
        max_torque_nm: ArrayLike,
        idle_speed_radps: float,
        max_speed_radps: float,
        n_cyl: int,
        v_cyl_m3: float,
        n_r: int = 2,
        q_lhv_j_per_kg: float = Q_LHV_GASOLINE_J_PER_KG,
        mass_kg: float | None = None,
        inertia_kgm2: float = 0.0,
    ):
        where = f"engine '{name}'"
        self.name = str(name)
        if not callable(getattr(fuel_model, "fuel_rate_g_per_s", None)):
            raise ParameterError(
                f"{where}: fuel_model needs a fuel_rate_g_per_s() method, got "
                f"{type(fuel_model).__name__}"
            )
        self.fuel_model = fuel_model
        self.curve_speed_radps = as_axis(where, "max_torque_speed_radps", max_torque_speed_radps)
        self.curve_torque_nm = as_table(
            where, "max_torque_nm", max_torque_nm, self.curve_speed_radps.shape
        )
        if np.any(self.curve_torque_nm < 0):
            raise ParameterError(
                f"{where}: max_torque_nm must be >= 0, got {self.curve_torque_nm.min():g}"
            )
        self.idle_speed_radps = as_float(where, "idle_speed_radps", idle_speed_radps, positive=True)
        self.max_speed_radps = as_float(where, "max_speed_radps", max_speed_radps, positive=True)
        if self.max_speed_radps <= self.idle_speed_radps:
            raise ParameterError(
                f"{where}: max_speed_radps must exceed idle_speed_radps, got "
                f"{self.max_speed_radps:g} <= {self.idle_speed_radps:g}"
            )
        if not (isinstance(n_cyl, (int, np.integer)) and n_cyl > 0):
            raise ParameterError(f"{where}: n_cyl must be a positive integer, got {n_cyl!r}")
        if n_r not in (1, 2):
            raise ParameterError(
                f"{where}: n_r (revolutions per cycle) must be 1 or 2, got {n_r!r}"
            )
        self.n_cyl = int(n_cyl)
        self.v_cyl_m3 = as_float(where, "v_cyl_m3", v_cyl_m3, positive=True)
        self.n_r = int(n_r)
        self.q_lhv_j_per_kg = as_float(where, "q_lhv_j_per_kg", q_lhv_j_per_kg, positive=True)
        self.mass_kg = (
            None if mass_kg is None else as_float(where, "mass_kg", mass_kg, positive=True)
        )
        self.inertia_kgm2 = as_float(where, "inertia_kgm2", inertia_kgm2, nonnegative=True)

    # --- geometry ----------------------------------------------------------------------------
    @property
    def displacement_m3(self) -> float:
        """Total displacement, m^3."""
        return self.n_cyl * self.v_cyl_m3

    def torque_from_bmep(self, bmep_bar: ArrayLike) -> NDArray[np.float64]:
        """Torque (N m) from bmep (bar), Eq. 5.1."""
        return torque_from_bmep(bmep_bar, self.n_cyl, self.v_cyl_m3, self.n_r)

    def bmep_from_torque(self, torque_nm: ArrayLike) -> NDArray[np.float64]:
        """Bmep (bar) from torque (N m)."""
        return bmep_from_torque(torque_nm, self.n_cyl, self.v_cyl_m3, self.n_r)

    # --- envelope ----------------------------------------------------------------------------
    def max_torque(self, speed_radps: ArrayLike) -> NDArray[np.float64]:
        """Full-load torque at ``speed_radps`` (rad/s), N m; 0 outside [idle, max speed]."""
        w = np.asarray(speed_radps, dtype=float)
        t = interp1(w, self.curve_speed_radps, self.curve_torque_nm)
        running = (w >= self.idle_speed_radps * (1 - _TOL)) & (
            w <= self.max_speed_radps * (1 + _TOL)
        )
        return np.where(running, t, 0.0)

    @property
    def max_power_w(self) -> float:
        """Highest power on the full-load curve, W (sampled finely)."""
        w = np.linspace(self.idle_speed_radps, self.max_speed_radps, 2001)
        return float(np.max(w * self.max_torque(w)))

    def is_off(self, speed_radps: ArrayLike, torque_nm: ArrayLike) -> NDArray[np.bool_]:
        """``True`` where the operating point is the engine-off state (0 speed, 0 torque)."""
        w, t = np.broadcast_arrays(np.asarray(speed_radps, float), np.asarray(torque_nm, float))
        return (w == 0.0) & (t == 0.0)

    def feasible(self, speed_radps: ArrayLike, torque_nm: ArrayLike) -> NDArray[np.bool_]:
        """Engine off, or running with ``idle <= w <= max`` and ``0 <= T <= max_torque(w)``."""
        w, t = np.broadcast_arrays(np.asarray(speed_radps, float), np.asarray(torque_nm, float))
        running = (
            (w >= self.idle_speed_radps * (1 - _TOL))
            & (w <= self.max_speed_radps * (1 + _TOL))
            & (t >= 0.0)
            & (t <= self.max_torque(w) * (1 + _TOL) + _TOL)
        )
        return (running | self.is_off(w, t)) & np.isfinite(w) & np.isfinite(t)

    # --- evaluation --------------------------------------------------------------------------
    def _fuel(self, w: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
        ws = np.where(np.isfinite(w), np.maximum(w, 0.0), 0.0)
        ts = np.where(np.isfinite(t), t, 0.0)
        m = np.asarray(self.fuel_model.fuel_rate_g_per_s(ws, ts, self.q_lhv_j_per_kg), float)
        return np.where(self.is_off(w, t), 0.0, np.maximum(m, 0.0))

    def fuel_rate(
        self,
        speed_radps: ArrayLike,
        torque_nm: ArrayLike,
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Fuel mass rate and feasibility (thesis Eq. 5.3).

        Parameters
        ----------
        speed_radps : array_like
            Crankshaft speed, rad/s.
        torque_nm : array_like
            Brake torque, N m.

        Returns
        -------
        mdot_g_per_s : numpy.ndarray
            Fuel rate, g/s (0 when off; finite everywhere, also where infeasible).
        feasible : numpy.ndarray of bool
            See :meth:`feasible`.
        """
        w, t = np.broadcast_arrays(np.asarray(speed_radps, float), np.asarray(torque_nm, float))
        return self._fuel(w, t), self.feasible(w, t)

    def fuel_rate_or_inf(self, speed_radps: ArrayLike, torque_nm: ArrayLike) -> NDArray[np.float64]:
        """Fuel rate in g/s with ``+inf`` at infeasible points (DP cost convenience)."""
        m, ok = self.fuel_rate(speed_radps, torque_nm)
        return np.where(ok, m, np.inf)

    def efficiency(self, speed_radps: ArrayLike, torque_nm: ArrayLike) -> NDArray[np.float64]:
        """Brake efficiency ``P / (mdot Q_LHV)`` (0 where P <= 0 or no fuel)."""
        w, t = np.broadcast_arrays(np.asarray(speed_radps, float), np.asarray(torque_nm, float))
        power = w * t
        m_kg = self._fuel(w, t) / 1000.0
        eta = np.zeros(power.shape)
        np.divide(power, m_kg * self.q_lhv_j_per_kg, out=eta, where=(power > 0) & (m_kg > 0))
        return eta

    def bsfc(self, speed_radps: ArrayLike, torque_nm: ArrayLike) -> NDArray[np.float64]:
        """BSFC in g/kWh (``inf`` where the brake power is <= 0)."""
        return bsfc_from_efficiency(self.efficiency(speed_radps, torque_nm), self.q_lhv_j_per_kg)

    # --- optimal operation -------------------------------------------------------------------
    def optimal_operating_line(
        self, speed_radps: ArrayLike | None = None, n_torque: int = 801
    ) -> OperatingLine:
        """Torque of maximum brake efficiency at each speed (thesis Fig. 5.3).

        Parameters
        ----------
        speed_radps : array_like, optional
            Speeds to evaluate, rad/s (default: 71 points from idle to max speed).
        n_torque : int, optional
            Torque grid size between 0 and ``max_torque(speed)`` (exhaustive search).

        Returns
        -------
        OperatingLine
            Points within the torque limits; at speeds outside the running range the torque is
            0 and the efficiency 0.
        """
        if speed_radps is None:
            speed_radps = np.linspace(self.idle_speed_radps, self.max_speed_radps, 71)
        w = np.atleast_1d(np.asarray(speed_radps, dtype=float))
        if n_torque < 2:
            raise ParameterError(f"engine '{self.name}': n_torque must be >= 2, got {n_torque}")
        t_max = self.max_torque(w)
        frac = np.linspace(0.0, 1.0, int(n_torque))
        t_grid = t_max[:, None] * frac[None, :]
        eta = self.efficiency(w[:, None], t_grid)
        k = np.argmax(eta, axis=1)
        rows = np.arange(w.size)
        t_best = t_grid[rows, k]
        eta_best = eta[rows, k]
        return OperatingLine(
            w, t_best, eta_best, w * t_best, bsfc_from_efficiency(eta_best, self.q_lhv_j_per_kg)
        )

    def best_torque_for_power(
        self,
        power_w: ArrayLike,
        n_speed: int = 701,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """Most efficient (speed, torque) that delivers a given brake power.

        Searches a speed grid between idle and max speed with ``T = P / w``.

        Parameters
        ----------
        power_w : array_like
            Requested brake power, W.
        n_speed : int, optional
            Speed grid size.

        Returns
        -------
        speed_radps, torque_nm, efficiency : numpy.ndarray
            Best point for each power (off state ``(0, 0, 0)`` for ``P == 0``; for
            unreachable powers the maximum-power point).
        feasible : numpy.ndarray of bool
            ``False`` for negative powers or powers above :attr:`max_power_w`.
        """
        p = np.asarray(power_w, dtype=float)
        flat = p.ravel()
        w = np.linspace(self.idle_speed_radps, self.max_speed_radps, int(n_speed))
        t_lim = self.max_torque(w)
        w_best = np.empty(flat.size)
        t_best = np.empty(flat.size)
        eta_best = np.empty(flat.size)
        reachable = np.empty(flat.size, dtype=bool)
        chunk = max(1, 2_000_000 // w.size)  # bound the (n_power, n_speed) work arrays
        for start in range(0, flat.size, chunk):
            pc = flat[start : start + chunk]
            t = np.where(pc[:, None] > 0, np.maximum(pc[:, None], 0.0) / w[None, :], 0.0)
            ok = t <= t_lim[None, :] * (1 + _TOL)
            eta = np.where(ok, self.efficiency(w[None, :], t), -1.0)
            k = np.argmax(eta, axis=1)
            rows = np.arange(pc.size)
            sl = slice(start, start + pc.size)
            reachable[sl] = ok[rows, k] & (pc > 0)
            w_best[sl] = w[k]
            t_best[sl] = t[rows, k]
            eta_best[sl] = np.maximum(eta[rows, k], 0.0)
        # unreachable powers: report the maximum-power point
        w_full = w[np.argmax(w * self.max_torque(w))]
        w_best = np.where(reachable, w_best, w_full)
        t_best = np.where(reachable, t_best, self.max_torque(w_full))
        eta_best = np.where(reachable, eta_best, self.efficiency(w_full, self.max_torque(w_full)))
        off = flat == 0
        w_best = np.where(off, 0.0, w_best)
        t_best = np.where(off, 0.0, t_best)
        eta_best = np.where(off, 0.0, eta_best)
        feasible = reachable | off
        shape = p.shape
        return (
            w_best.reshape(shape),
            t_best.reshape(shape),
            eta_best.reshape(shape),
            feasible.reshape(shape),
        )

    # --- constructors ------------------------------------------------------------------------
    @classmethod
    def from_bsfc_map(
        cls,
        name: str,
        speed_rpm: ArrayLike,
        bsfc_g_per_kwh: ArrayLike,
        *,
        torque_nm: ArrayLike | None = None,
        bmep_bar: ArrayLike | None = None,
        max_torque_speed_rpm: ArrayLike,
        max_torque_nm: ArrayLike,
        idle_speed_rpm: float,
        max_speed_rpm: float,
        n_cyl: int,
        v_cyl_m3: float,
        n_r: int = 2,
        **kwargs: Any,
    ) -> Engine:
        """Engine from a tabulated BSFC map over speed and torque **or** bmep (Fig. 5.1a).

        Parameters
        ----------
        name : str
            Identifier.
        speed_rpm : array_like
            Speed breakpoints, rpm.
        bsfc_g_per_kwh : array_like
            BSFC table (n_speed, n_load), g/kWh.
        torque_nm, bmep_bar : array_like
            Exactly one: the load axis in N m, or in bar (converted with Eq. 5.1).
        max_torque_speed_rpm, max_torque_nm : array_like
            Full-load curve, rpm and N m.
        idle_speed_rpm, max_speed_rpm : float
            Speed range, rpm.
        n_cyl, v_cyl_m3, n_r : int, float, int
            Geometry.
        **kwargs
            Passed to :class:`Engine` (``q_lhv_j_per_kg``, ``mass_kg``, ...).

        Returns
        -------
        Engine
        """
        if (torque_nm is None) == (bmep_bar is None):
            raise ParameterError(
                f"engine '{name}': give exactly one of torque_nm or bmep_bar "
                f"for the BSFC map load axis"
            )
        load = (
            np.asarray(torque_nm, float)
            if torque_nm is not None
            else torque_from_bmep(bmep_bar, n_cyl, v_cyl_m3, n_r)  # type: ignore[arg-type]
        )
        table = BsfcTable(np.asarray(speed_rpm, float) * RPM_TO_RADPS, load, bsfc_g_per_kwh)
        return cls(
            name,
            table,
            np.asarray(max_torque_speed_rpm, float) * RPM_TO_RADPS,
            max_torque_nm,
            idle_speed_rpm * RPM_TO_RADPS,
            max_speed_rpm * RPM_TO_RADPS,
            n_cyl,
            v_cyl_m3,
            n_r,
            **kwargs,
        )

    @classmethod
    def willans(
        cls,
        name: str,
        *,
        max_torque_speed_rpm: ArrayLike,
        max_torque_nm: ArrayLike,
        idle_speed_rpm: float,
        max_speed_rpm: float,
        n_cyl: int,
        v_cyl_m3: float,
        stroke_m: float,
        n_r: int = 2,
        e_max: float = 0.40,
        n_opt_rpm: float = 2800.0,
        k_n: float = 0.20,
        friction_bar: tuple[float, float, float, float] | None = None,
        k_pmax: float = 4.0,
        k_p_bar: float = 0.8,
        x_en: float = 0.75,
        k_en: float = 0.10,
        **kwargs: Any,
    ) -> Engine:
        """Engine with a physics-based :class:`WillansFuelModel`.

        Parameters
        ----------
        name : str
            Identifier.
        max_torque_speed_rpm, max_torque_nm : array_like
            Full-load curve, rpm and N m.
        idle_speed_rpm, max_speed_rpm : float
            Speed range, rpm.
        n_cyl, v_cyl_m3, stroke_m, n_r : int, float, float, int
            Geometry (m^3, m).
        e_max, n_opt_rpm, k_n, k_pmax, k_p_bar, x_en, k_en : float
            See :class:`WillansFuelModel` (``n_opt`` in rpm here). Defaults are the APU values
            documented in docs/validation.md.
        friction_bar : tuple of float, optional
            Chen-Flynn ``(A, B, C, D)``. Default: Heywood's Barnes-Moss full-load correlation
            ``0.97 + 0.15 N + 0.05 N^2`` (bar, N in 1000 rpm) rewritten in mean piston speed for
            this stroke, with ``B = 0.005`` and ``A = 0.97 - B k_pmax * 16 bar``.
        **kwargs
            Passed to :class:`Engine`.

        Returns
        -------
        Engine
        """
        stroke = as_float(f"engine '{name}'", "stroke_m", stroke_m, positive=True)
        if friction_bar is None:
            krpm_per_cm = 1.0 / (2.0 * stroke * 1000.0 / 60.0)  # N/1000 per (m/s) of c_m
            b = 0.005
            friction_bar = (0.97 - b * k_pmax * 16.0, b, 0.15 * krpm_per_cm, 0.05 * krpm_per_cm**2)
        speed = np.asarray(max_torque_speed_rpm, float) * RPM_TO_RADPS
        model = WillansFuelModel(
            n_cyl,
            v_cyl_m3,
            n_r,
            stroke,
            speed,
            max_torque_nm,
            e_max=e_max,
            n_opt_radps=n_opt_rpm * RPM_TO_RADPS,
            k_n=k_n,
            friction_bar=friction_bar,
            k_pmax=k_pmax,
            k_p_bar=k_p_bar,
            x_en=x_en,
            k_en=k_en,
        )
        return cls(
            name,
            model,
            speed,
            max_torque_nm,
            idle_speed_rpm * RPM_TO_RADPS,
            max_speed_rpm * RPM_TO_RADPS,
            n_cyl,
            v_cyl_m3,
            n_r,
            **kwargs,
        )

    def __repr__(self) -> str:
        return (
            f"Engine('{self.name}', {self.displacement_m3 * 1e3:.2f} L, "
            f"{self.n_cyl} cyl, idle {self.idle_speed_radps * RADPS_TO_RPM:.0f} rpm, "
            f"max {self.max_speed_radps * RADPS_TO_RPM:.0f} rpm, "
            f"fuel={type(self.fuel_model).__name__})"
        )


#: Assumed full-load curve of the APU engine (Appendix C gives only 112 N m at 2500 rpm).
APU_ENGINE_WOT_RPM = np.array([1000.0, 1500.0, 2000.0, 2500.0, 3000.0, 3500.0, 4000.0, 4500.0])
APU_ENGINE_WOT_NM = np.array([88.0, 98.0, 106.0, 112.0, 111.0, 107.0, 101.0, 94.0])


def apu_engine(q_lhv_j_per_kg: float = Q_LHV_GASOLINE_J_PER_KG) -> Engine:
    """The 1.0 L APU engine of thesis Appendix C as a Willans model.

    Four cylinders of 0.25 L (bore 68.7 mm and stroke 67.5 mm assumed), four-stroke, idle
    1000 rpm, maximum 4500 rpm, 112 N m at 2500 rpm (bmep 14.1 bar), 90 kg. Peak brake
    efficiency about 0.343 (BSFC about 244 g/kWh with Q_LHV = 43 MJ/kg) near 2400 rpm and
    88 N m. See docs/validation.md, "Engine (APU) model", for every coefficient.

    Parameters
    ----------
    q_lhv_j_per_kg : float, optional
        Fuel lower heating value, J/kg. Pass :data:`Q_LHV_THESIS_J_PER_KG` (46.8 MJ/kg) to use
        the thesis value; this changes BSFC (g/kWh) but not the brake efficiency.

    Returns
    -------
    Engine
    """
    return Engine.willans(
        "apu_engine",
        max_torque_speed_rpm=APU_ENGINE_WOT_RPM,
        max_torque_nm=APU_ENGINE_WOT_NM,
        idle_speed_rpm=1000.0,
        max_speed_rpm=4500.0,
        n_cyl=4,
        v_cyl_m3=0.25e-3,
        stroke_m=0.0675,
        n_r=2,
        q_lhv_j_per_kg=q_lhv_j_per_kg,
        mass_kg=90.0,
    )
