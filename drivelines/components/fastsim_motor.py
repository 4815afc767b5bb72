"""The FASTSim 2.1.5 motor: its efficiency curve over output-power fraction, and its records.

FASTSim describes a traction motor only by its peak output power ``mc_max_kw`` and an
efficiency curve over the fraction of that power (``mc_pwr_out_perc`` / ``mc_eff_map``),
independent of speed. :class:`PowerFractionEfficiency` is that map type (with FASTSim's exact
step lookup), :func:`fastsim_motor_efficiency_curve` its default curve, and
:func:`load_vehicle_record` reads the bundled FASTSim vehicle rows
(``drivelines/data/vehicles/*.json``). :meth:`ElectricMachine.from_fastsim_row
<drivelines.components.electric_machine.ElectricMachine.from_fastsim_row>` builds a machine from
them; every name here is importable from :mod:`drivelines.components.electric_machine` too.
"""

from __future__ import annotations

import ast
import json
from collections.abc import Mapping
from importlib import resources
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from drivelines.components._common import as_axis, as_float, as_table, interp1
from drivelines.errors import ParameterError, suggest

__all__ = [
    "FASTSIM_LARGE_BASELINE_EFF",
    "FASTSIM_MC_PWR_OUT_PERC",
    "FASTSIM_MODERN_MAX",
    "FASTSIM_SMALL_BASELINE_EFF",
    "PowerFractionEfficiency",
    "fastsim_motor_efficiency_curve",
    "load_vehicle_record",
]

# --- FASTSim 2.1.5 constants (fastsim/parameters.py, lines 148-156 of the 2.1.5 wheel) -------
#: Default breakpoints of motor output power fraction.
FASTSIM_MC_PWR_OUT_PERC = np.array(
    [0.00, 0.02, 0.04, 0.06, 0.08, 0.10, 0.20, 0.40, 0.60, 0.80, 1.00]
)
#: Efficiency curve of a "large" (>= 75 kW) baseline motor.
FASTSIM_LARGE_BASELINE_EFF = np.array(
    [0.83, 0.85, 0.87, 0.89, 0.90, 0.91, 0.93, 0.94, 0.94, 0.93, 0.92]
)
#: Efficiency curve of a "small" (<= 7.5 kW) baseline motor.
FASTSIM_SMALL_BASELINE_EFF = np.array(
    [0.12, 0.16, 0.21, 0.29, 0.35, 0.42, 0.75, 0.92, 0.93, 0.93, 0.92]
)
#: Peak efficiency the large baseline curve is shifted to ("modern_max").
FASTSIM_MODERN_MAX = 0.95
_FASTSIM_SMALL_MOTOR_KW = 7.5
_FASTSIM_LARGE_MOTOR_KW = 75.0
_FASTSIM_N_PERC_OUT = 101  # mc_perc_out_array = np.linspace(0, 1, 101)


# ---------------------------------------------------------------------------------------------
# data records
# ---------------------------------------------------------------------------------------------
def load_vehicle_record(name: str = "spark_ev_fastsim") -> dict[str, Any]:
    """Load a bundled vehicle record from ``drivelines/data/vehicles/<name>.json``.

    Parameters
    ----------
    name : str, optional
        Record name without extension (default ``"spark_ev_fastsim"``, the FASTSim 2.1.5
        "2016 CHEVROLET Spark EV" row).

    Returns
    -------
    dict
        The parsed JSON (includes a ``"_source"`` key).

    Raises
    ------
    ParameterError
        If no such record is bundled.
    """
    folder = resources.files("drivelines").joinpath("data", "vehicles")
    available = sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".json"))
    if name not in available:
        raise ParameterError(
            f"load_vehicle_record: no vehicle record '{name}' ({suggest(name, available)})"
        )
    return json.loads(folder.joinpath(f"{name}.json").read_text(encoding="utf-8"))


def fastsim_motor_efficiency_curve(
    mc_max_kw: float, mc_eff_map: ArrayLike | None = None, peak_efficiency: float | None = None
) -> NDArray[np.float64]:
    """FASTSim 2.1.5 motor efficiency at the ``mc_pwr_out_perc`` breakpoints.

    Reproduces ``Vehicle.set_derived`` (fastsim/vehicle.py, 2.1.5): without an explicit
    ``mc_eff_map`` the curve is a blend of the large baseline curve shifted so that its peak is
    ``modern_max`` (0.95) and the small baseline curve, weighted by
    ``clip((mc_max_kw - 7.5) / (75 - 7.5), 0, 1)``. A ``peak_efficiency`` (FASTSim's
    ``mc_peak_eff_override`` / ``mc_peak_eff`` setter) rescales the curve proportionally:
    ``eff *= peak / max(eff)``.

    Parameters
    ----------
    mc_max_kw : float
        Peak motor output power, kW.
    mc_eff_map : array_like, optional
        Explicit efficiency at the 11 default breakpoints (FASTSim ``mc_eff_map``).
    peak_efficiency : float, optional
        New peak efficiency in (0, 1).

    Returns
    -------
    numpy.ndarray
        Efficiency (11,) at :data:`FASTSIM_MC_PWR_OUT_PERC`.
    """
    where = "fastsim_motor_efficiency_curve"
    kw = as_float(where, "mc_max_kw", mc_max_kw, positive=True)
    if mc_eff_map is None:
        large_adj = FASTSIM_LARGE_BASELINE_EFF + (
            FASTSIM_MODERN_MAX - FASTSIM_LARGE_BASELINE_EFF.max()
        )
        frac = max(
            0.0,
            min(
                (kw - _FASTSIM_SMALL_MOTOR_KW)
                / (_FASTSIM_LARGE_MOTOR_KW - _FASTSIM_SMALL_MOTOR_KW),
                1.0,
            ),
        )
        eff = frac * large_adj + (1.0 - frac) * FASTSIM_SMALL_BASELINE_EFF
    else:
        eff = as_table(where, "mc_eff_map", mc_eff_map, FASTSIM_MC_PWR_OUT_PERC.shape).copy()
    if peak_efficiency is not None:
        peak = as_float(where, "peak_efficiency", peak_efficiency, positive=True)
        if peak >= 1.0:
            raise ParameterError(f"{where}: peak_efficiency must be < 1, got {peak:g}")
        eff = eff * (peak / eff.max())
    return eff


class PowerFractionEfficiency:
    """Speed-independent efficiency over fraction of rated output power (FASTSim map type).

    Parameters
    ----------
    rated_power_w : float
        Peak output power the fractions refer to (FASTSim ``mc_max_kw``), W.
    power_fraction : array_like
        Breakpoints of ``|P_mech| / rated_power_w`` (FASTSim ``mc_pwr_out_perc``), strictly
        increasing from 0 to 1.
    efficiency : array_like
        Efficiency at the breakpoints (FASTSim ``mc_eff_array``), each in (0, 1].
    lookup : {"fastsim", "linear"}, optional
        ``"fastsim"`` (default) reproduces FASTSim 2.1.5 ``SimDrive`` exactly: the curve is
        resampled to ``mc_full_eff_array`` on 101 equally spaced power fractions and looked up
        by step (the breakpoint at or below the power); motoring indexes by output power,
        generating by comparing ``|P_mech|`` with the *input*-power array
        ``mc_kw_in_array`` (a FASTSim quirk kept on purpose). ``"linear"`` interpolates the
        curve linearly in ``|P_mech| / rated_power_w`` for both directions.

    Notes
    -----
    ``P_elec = P_mech / eta`` motoring and ``P_mech * eta`` generating; zero mechanical power
    draws zero electrical power (FASTSim sets ``mc_elec_kw_in_ach = 0`` there). Powers above
    the rating use the last breakpoint (the envelope check is the machine's job).
    """

    def __init__(
        self,
        rated_power_w: float,
        power_fraction: ArrayLike,
        efficiency: ArrayLike,
        lookup: str = "fastsim",
    ):
        where = "PowerFractionEfficiency"
        self.rated_power_w = as_float(where, "rated_power_w", rated_power_w, positive=True)
        self.power_fraction = as_axis(where, "power_fraction", power_fraction)
        self.eff = as_table(where, "efficiency", efficiency, self.power_fraction.shape)
        if self.power_fraction[0] != 0.0 or self.power_fraction[-1] != 1.0:
            raise ParameterError(
                f"{where}: power_fraction must run from 0 to 1, got "
                f"{self.power_fraction[0]:g}..{self.power_fraction[-1]:g}"
            )
        if np.any(self.eff <= 0) or np.any(self.eff > 1):
            raise ParameterError(
                f"{where}: efficiency values must be in (0, 1], got "
                f"{self.eff.min():g}..{self.eff.max():g}"
            )
        if lookup not in ("fastsim", "linear"):
            raise ParameterError(
                f"{where}: unknown lookup '{lookup}' ({suggest(lookup, ['fastsim', 'linear'])})"
            )
        self.lookup = lookup
        # FASTSim vehicle.py set_derived(): 101-point arrays, in kW as FASTSim computes them
        self.max_kw = self.rated_power_w / 1000.0
        perc_out = np.linspace(0.0, 1.0, _FASTSIM_N_PERC_OUT)
        self.kw_out_array = perc_out * self.max_kw
        full = np.interp(perc_out, self.power_fraction, self.eff)
        full[0] = 0.0
        full[-1] = self.eff[-1]
        self.full_eff_array = full
        self.kw_in_array = np.concatenate(([0.0], self.kw_out_array[1:] / full[1:]))
        self._kw_in_monotonic = bool(np.all(np.diff(self.kw_in_array) > 0))

    @property
    def peak_efficiency(self) -> float:
        """Highest efficiency of the curve (FASTSim ``mc_peak_eff``)."""
        return float(self.eff.max())

    @staticmethod
    def _first_greater(
        array: NDArray[np.float64], x: NDArray[np.float64], monotonic: bool
    ) -> NDArray[np.intp]:
        """Vectorised ``np.argmax(array > x)`` (0 when no element is greater)."""
        if monotonic:
            idx = np.searchsorted(array, x, side="right")
            return np.where(idx >= array.size, 0, idx)
        greater = array[None, :] > x.ravel()[:, None]
        return np.argmax(greater, axis=1).reshape(x.shape)

    def _fastsim_eff(self, p_kw: NDArray[np.float64]) -> NDArray[np.float64]:
        """Efficiency index lookup exactly as fastsim/simdrive.py 2.1.5 lines 1434-1457."""
        eff = np.empty_like(p_kw)
        mot = p_kw >= 0
        # motoring: index by output power
        x = np.minimum(self.max_kw - 0.01, p_kw[mot])
        idx = np.maximum(1, self._first_greater(self.kw_out_array, x, True) - 1)
        e_mot = self.full_eff_array[idx]
        e_mot = np.where(p_kw[mot] == self.max_kw, self.full_eff_array[-1], e_mot)
        eff[mot] = e_mot
        # generating: FASTSim compares |P_mech| with the electrical-input array
        kw_in_max = self.kw_in_array.max()
        x = np.minimum(kw_in_max - 0.01, -p_kw[~mot])
        idx = np.maximum(1, self._first_greater(self.kw_in_array, x, self._kw_in_monotonic) - 1)
        e_gen = self.full_eff_array[idx]
        e_gen = np.where(-p_kw[~mot] == kw_in_max, self.full_eff_array[-1], e_gen)
        eff[~mot] = e_gen
        return eff

    def _eta(self, p_mech_w: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.lookup == "linear":
            return interp1(np.abs(p_mech_w) / self.rated_power_w, self.power_fraction, self.eff)
        return self._fastsim_eff(p_mech_w / 1000.0)

    def electrical_power(self, speed_radps: ArrayLike, torque_nm: ArrayLike) -> NDArray[np.float64]:
        """DC power in W from ``P_mech = T w`` and the power-fraction efficiency."""
        w, t = np.broadcast_arrays(np.asarray(speed_radps, float), np.asarray(torque_nm, float))
        p_mech = w * t
        eta = self._eta(p_mech)
        return np.where(p_mech > 0, p_mech / eta, np.where(p_mech < 0, p_mech * eta, 0.0))

    def efficiency(self, speed_radps: ArrayLike, torque_nm: ArrayLike) -> NDArray[np.float64]:
        """Efficiency at the operating points (the curve value; 0 at zero power in
        ``"fastsim"`` mode, matching ``mc_full_eff_array[0] = 0``)."""
        w, t = np.broadcast_arrays(np.asarray(speed_radps, float), np.asarray(torque_nm, float))
        p_mech = w * t
        eta = self._eta(p_mech)
        if self.lookup == "fastsim":
            eta = np.where(p_mech == 0, 0.0, eta)
        return eta


class _RowReader:
    """Read values from a FASTSim row given as CSV strings or parsed JSON values."""

    def __init__(self, row: Mapping[str, Any]):
        if not isinstance(row, Mapping):
            raise ParameterError(
                f"FASTSim row must be a mapping of column name to value, got {type(row).__name__}"
            )
        self.row = row

    def __call__(self, *keys: str) -> Any:
        for key in keys:
            if key in self.row:
                value = self.row[key]
                if isinstance(value, str):
                    text = value.strip()
                    if text == "":
                        return None
                    try:
                        return ast.literal_eval(text)
                    except (ValueError, SyntaxError):
                        return text
                return value
        return None
