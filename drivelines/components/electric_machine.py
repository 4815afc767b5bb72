"""Electric machine (motor / generator) models, vectorised over operating points.

Sign conventions (SI units throughout):

* ``speed`` is the shaft speed in rad/s, ``0 <= speed <= max_speed_radps``. Negative speeds are
  outside the modelled envelope and are flagged infeasible.
* ``torque`` is the shaft torque in N m delivered by the machine: positive = motoring,
  negative = generating (braking the shaft).
* ``P_mech = torque * speed`` (W); ``P_elec`` (W) is the DC power **drawn** from the bus:
  positive when motoring, negative when generating.
* Losses ``P_elec - P_mech >= 0`` always (no model creates energy), so ``P_elec >= P_mech``
  when motoring and ``|P_elec| <= |P_mech|`` when generating.

Three interchangeable efficiency models ("map types") implement
``electrical_power(speed, torque)`` and ``efficiency(speed, torque)``:

:class:`EfficiencyTable`
    Efficiency on a rectilinear (speed, torque) grid, bilinear interpolation, clamped at the
    grid edges; ``P_elec = P_mech / eta`` motoring and ``P_mech * eta`` generating.
:class:`LossModel`
    Analytic losses ``P_loss = k_c T^2 + k_i |w| + k_w |w|^3 + c0`` (copper, iron, windage and
    friction, constant/inverter); ``P_elec = P_mech + P_loss``.
:class:`PowerFractionEfficiency`
    FASTSim 2.1.5 motor model: efficiency as a function of the fraction of peak output power,
    independent of speed (``mc_pwr_out_perc`` / ``mc_eff_map``), with FASTSim's exact
    step-lookup on its 101-point ``mc_perc_out_array`` (or plain linear interpolation); it lives
    in :mod:`drivelines.components.fastsim_motor` with the FASTSim constants and records.

:class:`ElectricMachine` adds the torque envelope (:class:`TorqueLimit`) and the feasibility
mask. Points outside the envelope are **evaluated** (finite numbers) and flagged with
``feasible = False``; nothing is clipped silently.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from drivelines.components._common import (
    RADPS_TO_RPM,
    RPM_TO_RADPS,
    as_axis,
    as_float,
    as_table,
    bilinear,
    interp1,
)
from drivelines.components.fastsim_motor import (
    FASTSIM_LARGE_BASELINE_EFF,
    FASTSIM_MC_PWR_OUT_PERC,
    FASTSIM_MODERN_MAX,
    FASTSIM_SMALL_BASELINE_EFF,
    PowerFractionEfficiency,
    _RowReader,
    fastsim_motor_efficiency_curve,
    load_vehicle_record,
)
from drivelines.errors import ParameterError

__all__ = [
    "APU_GENERATOR_LOSSES",
    "FASTSIM_LARGE_BASELINE_EFF",
    "FASTSIM_MC_PWR_OUT_PERC",
    "FASTSIM_MODERN_MAX",
    "FASTSIM_SMALL_BASELINE_EFF",
    "EfficiencyModel",
    "EfficiencyTable",
    "ElectricMachine",
    "LossModel",
    "PowerFractionEfficiency",
    "TorqueLimit",
    "apu_generator",
    "fastsim_motor_efficiency_curve",
    "load_vehicle_record",
]


_TORQUE_TOL = 1e-9  # relative tolerance on envelope checks (points exactly on a limit line)


# ---------------------------------------------------------------------------------------------
# torque envelope
# ---------------------------------------------------------------------------------------------
class TorqueLimit:
    """Magnitude of a torque limit over shaft speed.

    Either constant torque up to the base speed and constant power above it
    (:meth:`constant_power`) or a piecewise-linear table (:meth:`table`). The limit is 0 for
    negative speeds and above ``max_speed_radps``.

    Parameters
    ----------
    speed_radps : array_like
        Speed breakpoints, rad/s, strictly increasing, first >= 0.
    torque_nm : array_like
        Torque magnitude at the breakpoints, N m (>= 0).
    max_speed_radps : float
        Highest admissible speed, rad/s.
    max_power_w : float, optional
        Additional power cap, W (``T <= P / w``); ``inf`` for none.
    """

    def __init__(
        self,
        speed_radps: ArrayLike,
        torque_nm: ArrayLike,
        max_speed_radps: float,
        max_power_w: float = np.inf,
    ):
        where = "TorqueLimit"
        self.speed_radps = as_axis(where, "speed_radps", speed_radps)
        self.torque_nm = as_table(where, "torque_nm", torque_nm, self.speed_radps.shape)
        if self.speed_radps[0] < 0:
            raise ParameterError(
                f"{where}: speed_radps must start at >= 0, got {self.speed_radps[0]:g}"
            )
        if np.any(self.torque_nm < 0):
            raise ParameterError(
                f"{where}: torque_nm must be >= 0 (a magnitude), got {self.torque_nm.min():g}"
            )
        self.max_speed_radps = as_float(where, "max_speed_radps", max_speed_radps, positive=True)
        self.max_power_w = as_float(where, "max_power_w", max_power_w, positive=True, finite=False)

    @classmethod
    def constant_power(
        cls, max_torque_nm: float, max_power_w: float, max_speed_radps: float
    ) -> TorqueLimit:
        """Constant torque ``max_torque_nm`` up to base speed ``P/T``, constant power above.

        Parameters
        ----------
        max_torque_nm : float
            Torque limit at low speed, N m (> 0).
        max_power_w : float
            Power limit, W (> 0).
        max_speed_radps : float
            Maximum speed, rad/s (> 0).

        Returns
        -------
        TorqueLimit
        """
        t = as_float("TorqueLimit.constant_power", "max_torque_nm", max_torque_nm, positive=True)
        p = as_float("TorqueLimit.constant_power", "max_power_w", max_power_w, positive=True)
        w = as_float(
            "TorqueLimit.constant_power", "max_speed_radps", max_speed_radps, positive=True
        )
        return cls([0.0, w], [t, t], w, max_power_w=p)

    @classmethod
    def table(
        cls, speed_radps: ArrayLike, torque_nm: ArrayLike, max_speed_radps: float | None = None
    ) -> TorqueLimit:
        """Piecewise-linear torque limit; max speed defaults to the last breakpoint."""
        speed = np.asarray(speed_radps, dtype=float)
        w = float(speed[-1]) if max_speed_radps is None and speed.size else max_speed_radps
        return cls(speed, torque_nm, w)  # type: ignore[arg-type]

    @property
    def base_speed_radps(self) -> float:
        """Speed at which the power cap starts to bind, rad/s (``inf`` if never)."""
        if not np.isfinite(self.max_power_w):
            return float("inf")
        return float(self.max_power_w / self.torque_nm[0]) if self.torque_nm[0] > 0 else 0.0

    def __call__(self, speed_radps: ArrayLike) -> NDArray[np.float64]:
        """Torque magnitude limit at ``speed_radps`` (rad/s), N m."""
        w = np.asarray(speed_radps, dtype=float)
        t = interp1(w, self.speed_radps, self.torque_nm)
        if np.isfinite(self.max_power_w):
            with np.errstate(divide="ignore"):
                t = np.minimum(t, np.where(w > 0, self.max_power_w / np.maximum(w, 1e-300), np.inf))
        return np.where((w < 0) | (w > self.max_speed_radps * (1 + _TORQUE_TOL)), 0.0, t)


# ---------------------------------------------------------------------------------------------
# efficiency models
# ---------------------------------------------------------------------------------------------
class EfficiencyModel(Protocol):
    """Interface of a machine efficiency model ("map type")."""

    def electrical_power(
        self, speed_radps: NDArray[np.float64], torque_nm: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """DC power drawn (W; negative when generating) at the given operating points."""
        ...

    def efficiency(
        self, speed_radps: NDArray[np.float64], torque_nm: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Energy-conversion efficiency in [0, 1] in the direction of power flow."""
        ...


def _efficiency_from_powers(
    p_mech: NDArray[np.float64], p_elec: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``P_mech/P_elec`` motoring, ``P_elec/P_mech`` generating, 0 where undefined."""
    out = np.zeros(np.broadcast(p_mech, p_elec).shape)
    motoring = (p_mech > 0) & (p_elec > 0)
    generating = p_mech < 0
    np.divide(p_mech, p_elec, out=out, where=motoring)
    np.divide(p_elec, p_mech, out=out, where=generating)
    return np.clip(out, 0.0, 1.0)


class EfficiencyTable:
    """Efficiency map on a rectilinear (speed, torque) grid, bilinearly interpolated.

    Parameters
    ----------
    speed_radps : array_like
        Speed breakpoints (n_speed,), rad/s, strictly increasing.
    torque_nm : array_like
        Torque breakpoints (n_torque,), N m, strictly increasing. If all are >= 0 the map is
        used for both motoring and generating with ``|T|`` (symmetric map); if the axis spans
        negative torques the signed torque is looked up.
    efficiency : array_like
        Efficiency table (n_speed, n_torque), each value in (0, 1].

    Notes
    -----
    Queries outside the grid take the nearest edge value (bounded, finite). At zero mechanical
    power the electrical power is 0: a pure efficiency map carries no information about
    no-load losses (use :class:`LossModel` for those).
    """

    def __init__(self, speed_radps: ArrayLike, torque_nm: ArrayLike, efficiency: ArrayLike):
        where = "EfficiencyTable"
        self.speed_radps = as_axis(where, "speed_radps", speed_radps)
        self.torque_nm = as_axis(where, "torque_nm", torque_nm)
        self.table = as_table(
            where, "efficiency", efficiency, (self.speed_radps.size, self.torque_nm.size)
        )
        if np.any(self.table <= 0) or np.any(self.table > 1):
            bad = self.table[(self.table <= 0) | (self.table > 1)][0]
            raise ParameterError(
                f"{where}: efficiency values must be in (0, 1], got {bad:g} "
                f"(use a small positive value such as 0.05 at zero torque)"
            )
        self.symmetric = bool(self.torque_nm[0] >= 0)

    def efficiency(self, speed_radps: ArrayLike, torque_nm: ArrayLike) -> NDArray[np.float64]:
        """Interpolated efficiency (dimensionless) at the operating points."""
        t = np.asarray(torque_nm, dtype=float)
        t = np.abs(t) if self.symmetric else t
        return bilinear(speed_radps, t, self.speed_radps, self.torque_nm, self.table)

    def electrical_power(self, speed_radps: ArrayLike, torque_nm: ArrayLike) -> NDArray[np.float64]:
        """DC power in W: ``P_mech/eta`` motoring, ``P_mech*eta`` generating."""
        w, t = np.broadcast_arrays(np.asarray(speed_radps, float), np.asarray(torque_nm, float))
        p_mech = w * t
        eta = self.efficiency(w, t)
        return np.where(p_mech > 0, p_mech / eta, p_mech * eta)


class LossModel:
    """Analytic loss model ``P_loss = k_c T^2 + k_i |w| + k_w |w|^3 + c0``.

    Parameters
    ----------
    k_c : float
        Copper-loss coefficient, W/(N m)^2 (``I^2 R`` with ``I`` proportional to torque).
    k_i : float
        Iron (hysteresis) loss coefficient, W/(rad/s).
    k_w : float
        Windage and friction coefficient, W/(rad/s)^3.
    c0 : float
        Constant loss (inverter switching, auxiliaries), W. Applied whenever the machine is
        energised, i.e. at every point except ``speed == 0 and torque == 0``.

    Notes
    -----
    ``P_elec = P_mech + P_loss`` in both quadrants, so at light generating load the machine may
    draw power (``P_elec > 0``) while being driven; its efficiency is then 0.
    """

    def __init__(self, k_c: float, k_i: float, k_w: float, c0: float):
        where = "LossModel"
        self.k_c = as_float(where, "k_c", k_c, nonnegative=True)
        self.k_i = as_float(where, "k_i", k_i, nonnegative=True)
        self.k_w = as_float(where, "k_w", k_w, nonnegative=True)
        self.c0 = as_float(where, "c0", c0, nonnegative=True)

    def losses(self, speed_radps: ArrayLike, torque_nm: ArrayLike) -> NDArray[np.float64]:
        """Total losses in W (>= 0)."""
        w, t = np.broadcast_arrays(np.asarray(speed_radps, float), np.asarray(torque_nm, float))
        aw = np.abs(w)
        energised = (w != 0) | (t != 0)
        return (
            self.k_c * t**2 + self.k_i * aw + self.k_w * aw**3 + np.where(energised, self.c0, 0.0)
        )

    def electrical_power(self, speed_radps: ArrayLike, torque_nm: ArrayLike) -> NDArray[np.float64]:
        """DC power in W: ``P_mech + P_loss``."""
        w, t = np.broadcast_arrays(np.asarray(speed_radps, float), np.asarray(torque_nm, float))
        return w * t + self.losses(w, t)

    def efficiency(self, speed_radps: ArrayLike, torque_nm: ArrayLike) -> NDArray[np.float64]:
        """Efficiency in the direction of power flow (0 where no useful output)."""
        w, t = np.broadcast_arrays(np.asarray(speed_radps, float), np.asarray(torque_nm, float))
        return _efficiency_from_powers(w * t, self.electrical_power(w, t))


# ---------------------------------------------------------------------------------------------
# the machine
# ---------------------------------------------------------------------------------------------
class ElectricMachine:
    """Electric machine: torque envelope plus an efficiency model.

    Parameters
    ----------
    name : str
        Identifier used in messages.
    motor_limit : TorqueLimit
        Motoring torque limit magnitude over speed.
    efficiency_model : EfficiencyTable or LossModel or PowerFractionEfficiency
        Any object implementing :class:`EfficiencyModel`.
    generator_limit : TorqueLimit, optional
        Generating torque limit magnitude; defaults to ``motor_limit`` (symmetric).
    inertia_kgm2 : float, optional
        Rotor inertia, kg m^2 (informational, for driveline models).
    mass_kg : float, optional
        Mass, kg (informational).

    Examples
    --------
    >>> em = ElectricMachine.from_loss_model("m", 200.0, 50e3, 1000.0, 0.05, 1.0, 1e-6, 100.0)
    >>> p, ok = em.electrical_power([100.0, 100.0], [100.0, -100.0])
    >>> bool(p[0] > 1e4 > 0 > p[1] > -1e4), ok.tolist()
    (True, [True, True])
    """

    def __init__(
        self,
        name: str,
        motor_limit: TorqueLimit,
        efficiency_model: EfficiencyModel,
        generator_limit: TorqueLimit | None = None,
        inertia_kgm2: float = 0.0,
        mass_kg: float | None = None,
    ):
        if not isinstance(motor_limit, TorqueLimit):
            raise ParameterError(
                f"electric machine '{name}': motor_limit must be a TorqueLimit, "
                f"got {type(motor_limit).__name__}"
            )
        if generator_limit is not None and not isinstance(generator_limit, TorqueLimit):
            raise ParameterError(
                f"electric machine '{name}': generator_limit must be a "
                f"TorqueLimit, got {type(generator_limit).__name__}"
            )
        for attr in ("electrical_power", "efficiency"):
            if not callable(getattr(efficiency_model, attr, None)):
                raise ParameterError(
                    f"electric machine '{name}': efficiency_model has no "
                    f"{attr}() method, got {type(efficiency_model).__name__}"
                )
        self.name = str(name)
        self.motor_limit = motor_limit
        self.generator_limit = generator_limit if generator_limit is not None else motor_limit
        self.efficiency_model = efficiency_model
        self.inertia_kgm2 = as_float(
            f"electric machine '{name}'", "inertia_kgm2", inertia_kgm2, nonnegative=True
        )
        self.mass_kg = (
            None
            if mass_kg is None
            else as_float(f"electric machine '{name}'", "mass_kg", mass_kg, positive=True)
        )

    # --- envelope ----------------------------------------------------------------------------
    @property
    def max_speed_radps(self) -> float:
        """Highest admissible shaft speed, rad/s."""
        return min(self.motor_limit.max_speed_radps, self.generator_limit.max_speed_radps)

    def max_torque(self, speed_radps: ArrayLike) -> NDArray[np.float64]:
        """Motoring torque limit at ``speed_radps`` (rad/s), N m (>= 0)."""
        return self.motor_limit(speed_radps)

    def min_torque(self, speed_radps: ArrayLike) -> NDArray[np.float64]:
        """Generating torque limit at ``speed_radps`` (rad/s), N m (<= 0)."""
        return -self.generator_limit(speed_radps)

    def feasible(self, speed_radps: ArrayLike, torque_nm: ArrayLike) -> NDArray[np.bool_]:
        """Boolean mask: speed in ``[0, max_speed]`` and ``min_torque <= T <= max_torque``."""
        w, t = np.broadcast_arrays(np.asarray(speed_radps, float), np.asarray(torque_nm, float))
        tol = _TORQUE_TOL * (1.0 + np.abs(t))
        in_speed = (w >= 0) & (w <= self.max_speed_radps * (1 + _TORQUE_TOL))
        return (
            in_speed
            & (t <= self.max_torque(w) + tol)
            & (t >= self.min_torque(w) - tol)
            & np.isfinite(w)
            & np.isfinite(t)
        )

    # --- evaluation --------------------------------------------------------------------------
    def electrical_power(
        self,
        speed_radps: ArrayLike,
        torque_nm: ArrayLike,
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """DC electrical power and feasibility at the operating points.

        Parameters
        ----------
        speed_radps : array_like
            Shaft speed, rad/s.
        torque_nm : array_like
            Shaft torque, N m (positive motoring, negative generating).

        Returns
        -------
        p_elec_w : numpy.ndarray
            Electrical power drawn from the DC bus, W (negative = delivered), finite
            everywhere (points outside the envelope are evaluated with the model as-is).
        feasible : numpy.ndarray of bool
            ``True`` inside the torque/speed envelope.
        """
        w, t = np.broadcast_arrays(np.asarray(speed_radps, float), np.asarray(torque_nm, float))
        ok = self.feasible(w, t)
        ws = np.where(np.isfinite(w), w, 0.0)
        ts = np.where(np.isfinite(t), t, 0.0)
        p = np.asarray(self.efficiency_model.electrical_power(ws, ts), dtype=float)
        return p, ok

    def efficiency(self, speed_radps: ArrayLike, torque_nm: ArrayLike) -> NDArray[np.float64]:
        """Efficiency in the direction of power flow, in [0, 1]."""
        w, t = np.broadcast_arrays(np.asarray(speed_radps, float), np.asarray(torque_nm, float))
        return np.asarray(self.efficiency_model.efficiency(w, t), dtype=float)

    def losses(self, speed_radps: ArrayLike, torque_nm: ArrayLike) -> NDArray[np.float64]:
        """Power loss ``P_elec - P_mech`` in W (>= 0)."""
        w, t = np.broadcast_arrays(np.asarray(speed_radps, float), np.asarray(torque_nm, float))
        p, _ = self.electrical_power(w, t)
        return p - w * t

    def electrical_power_or_inf(
        self, speed_radps: ArrayLike, torque_nm: ArrayLike
    ) -> NDArray[np.float64]:
        """Electrical power with ``+inf`` at infeasible points (a DP cost convenience)."""
        p, ok = self.electrical_power(speed_radps, torque_nm)
        return np.where(ok, p, np.inf)

    def __repr__(self) -> str:
        return (
            f"ElectricMachine('{self.name}', max_torque={self.max_torque(0.0):.4g} N m, "
            f"max_speed={self.max_speed_radps * RADPS_TO_RPM:.0f} rpm, "
            f"model={type(self.efficiency_model).__name__})"
        )

    # --- constructors ------------------------------------------------------------------------
    @classmethod
    def from_loss_model(
        cls,
        name: str,
        max_torque_nm: float,
        max_power_w: float,
        max_speed_radps: float,
        k_c: float,
        k_i: float,
        k_w: float,
        c0: float,
        gen_max_torque_nm: float | None = None,
        gen_max_power_w: float | None = None,
        **kwargs: Any,
    ) -> ElectricMachine:
        """Machine with a constant-torque/constant-power envelope and a :class:`LossModel`.

        Parameters
        ----------
        name : str
            Identifier.
        max_torque_nm, max_power_w, max_speed_radps : float
            Motoring envelope: N m, W, rad/s.
        k_c, k_i, k_w, c0 : float
            Loss coefficients (W/(N m)^2, W/(rad/s), W/(rad/s)^3, W), see :class:`LossModel`.
        gen_max_torque_nm, gen_max_power_w : float, optional
            Generating envelope (defaults: the motoring values).
        **kwargs
            Passed to the constructor (``inertia_kgm2``, ``mass_kg``).

        Returns
        -------
        ElectricMachine
        """
        motor = TorqueLimit.constant_power(max_torque_nm, max_power_w, max_speed_radps)
        gen = None
        if gen_max_torque_nm is not None or gen_max_power_w is not None:
            gen = TorqueLimit.constant_power(
                max_torque_nm if gen_max_torque_nm is None else gen_max_torque_nm,
                max_power_w if gen_max_power_w is None else gen_max_power_w,
                max_speed_radps,
            )
        return cls(name, motor, LossModel(k_c, k_i, k_w, c0), gen, **kwargs)

    @classmethod
    def from_efficiency_table(
        cls,
        name: str,
        speed_radps: ArrayLike,
        torque_nm: ArrayLike,
        efficiency: ArrayLike,
        max_torque_nm: float,
        max_power_w: float,
        max_speed_radps: float,
        **kwargs: Any,
    ) -> ElectricMachine:
        """Machine with a constant-torque/constant-power envelope and an
        :class:`EfficiencyTable` (arguments as in those classes; SI units)."""
        motor = TorqueLimit.constant_power(max_torque_nm, max_power_w, max_speed_radps)
        return cls(name, motor, EfficiencyTable(speed_radps, torque_nm, efficiency), **kwargs)

    @classmethod
    def from_fastsim_row(
        cls,
        row: Mapping[str, Any] | None = None,
        *,
        max_torque_nm: float = 444.0,
        max_speed_rpm: float = 5000.0,
        lookup: str = "fastsim",
        peak_efficiency: float | None = None,
        name: str | None = None,
    ) -> ElectricMachine:
        """Traction motor from a FASTSim 2.1.5 vehicle record.

        FASTSim describes the motor only by its peak output power ``mc_max_kw`` and an
        efficiency curve over output-power fraction (see :func:`fastsim_motor_efficiency_curve`
        and :class:`PowerFractionEfficiency`); it has no torque or speed limit. Those come from
        the thesis (§2.5.3: 444 N m, 5000 rpm top speed, 105 kW). The envelope is constant
        torque up to ``mc_max_kw / max_torque_nm`` and constant power above; generating is
        symmetric.

        Parameters
        ----------
        row : mapping, optional
            A FASTSim vehicle row (CSV strings or parsed values). Keys ``mc_max_kw``,
            ``mc_pwr_out_perc`` and ``mc_eff_map`` are used (camelCase aliases ``maxMotorKw``,
            ``mcPwrOutPerc``, ``mcEffMap`` accepted). Default: the bundled
            "2016 CHEVROLET Spark EV" record.
        max_torque_nm : float, optional
            Peak torque, N m.
        max_speed_rpm : float, optional
            Maximum speed, rpm.
        lookup : {"fastsim", "linear"}, optional
            See :class:`PowerFractionEfficiency`.
        peak_efficiency : float, optional
            Proportional rescaling of the curve (FASTSim ``mc_peak_eff_override``); if omitted
            the row's ``mc_peak_eff_override`` is used when present.
        name : str, optional
            Machine name; defaults to the row's scenario name.

        Returns
        -------
        ElectricMachine
        """
        if row is None:
            row = load_vehicle_record("spark_ev_fastsim")
        get = _RowReader(row)
        mc_max_kw = as_float(
            "ElectricMachine.from_fastsim_row",
            "mc_max_kw",
            get("mc_max_kw", "maxMotorKw"),
            positive=True,
        )
        perc = get("mc_pwr_out_perc", "mcPwrOutPerc")
        perc = FASTSIM_MC_PWR_OUT_PERC if perc is None else np.asarray(perc, dtype=float)
        if perc.shape != FASTSIM_MC_PWR_OUT_PERC.shape:
            raise ParameterError(
                f"ElectricMachine.from_fastsim_row: mc_pwr_out_perc must have "
                f"{FASTSIM_MC_PWR_OUT_PERC.size} points like FASTSim's "
                f"large_baseline_eff, got {perc.size}"
            )
        eff_map = get("mc_eff_map", "mcEffMap")
        if peak_efficiency is None:
            peak_efficiency = get("mc_peak_eff_override", "mcPeakEffOverride")
        eff = fastsim_motor_efficiency_curve(mc_max_kw, eff_map, peak_efficiency)
        model = PowerFractionEfficiency(mc_max_kw * 1000.0, perc, eff, lookup=lookup)
        limit = TorqueLimit.constant_power(
            max_torque_nm,
            mc_max_kw * 1000.0,
            as_float(
                "ElectricMachine.from_fastsim_row", "max_speed_rpm", max_speed_rpm, positive=True
            )
            * RPM_TO_RADPS,
        )
        label = name or get("Scenario name", "scenario_name") or "fastsim motor"
        return cls(str(label), limit, model)


# ---------------------------------------------------------------------------------------------
# APU generator (thesis §5.2.1, Appendix C, Fig. 5.4)
# ---------------------------------------------------------------------------------------------
#: Loss coefficients of :func:`apu_generator` (see docs/validation.md, "Generator (APU)").
APU_GENERATOR_LOSSES = {"k_c": 0.0522195, "k_i": 3.99022, "k_w": 9.62287e-7, "c0": 367.713}


def apu_generator(max_speed_rpm: float = 11000.0) -> ElectricMachine:
    """The APU generator: Remy HVH-250-115-DOM class PMSM (thesis Appendix C, Table C.9).

    Continuous envelope 325 N m up to 2057 rpm, 70 kW above, symmetric for motoring (engine
    cranking) and generating. Losses ``P = k_c T^2 + k_i w + k_w w^3 + c0`` with
    ``k_c = 0.0522195 W/(N m)^2``, ``k_i = 3.99022 W/(rad/s)``,
    ``k_w = 9.62287e-7 W/(rad/s)^3``, ``c0 = 367.713 W``: a loss split in the proportion copper
    3 kW at 325 N m : iron 2.5 kW : windage 0.8 kW (both at 11 000 rpm) : constant 0.2 kW,
    scaled uniformly (x1.8386) so that the peak **generating** efficiency
    ``|P_elec| / |P_mech|`` inside the continuous envelope is 0.95 (Appendix C); the peak
    motoring efficiency ``P_mech / P_elec`` is then 1/1.05 = 0.952. The peak lies on the 70 kW line at about 4575 rpm / 146 N m.

    Parameters
    ----------
    max_speed_rpm : float, optional
        Maximum speed, rpm. Table C.9 prints 1100 rpm, which cannot deliver 70 kW at 325 N m
        (that needs >= 2057 rpm); 11 000 rpm is assumed (a dropped zero).

    Returns
    -------
    ElectricMachine
    """
    return ElectricMachine.from_loss_model(
        "apu_generator",
        325.0,
        70e3,
        as_float("apu_generator", "max_speed_rpm", max_speed_rpm, positive=True) * RPM_TO_RADPS,
        mass_kg=50.0,
        **APU_GENERATOR_LOSSES,
    )
