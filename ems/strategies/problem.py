"""The energy-management problem of a range-extended BEV, stated once for every strategy.

:class:`EnergyProblem` holds what all strategies share (DP, ECMS, R-ECMS, rule-based): the
vehicle, the cycle, the traction-side electrical demand of every step (from the backward
simulation of the compiled driveline, never re-derived), the APU operating table, the SOC target
and hard window, and the one-step battery/APU energy model ``step(...)`` that every strategy and
the simulation loop call with the same arguments (vectorised over candidates and batches).

Conventions: SOC values are fractions (0.065 = 6.5 %); powers in W, positive = out of the
battery; fuel in g; the control is the engine-speed grid index of the APU table.

Regeneration spill: in charge-sustaining operation the battery management keeps the SOC at or
below ``soc_max`` (the CS level, or the initial SOC if higher); braking energy that would push it
higher goes to the friction brakes (counted in ``spilled_wh``). The engine may not charge above
``soc_max`` (BEVx requirement #2: no engine operation above the CS level).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from drivelines.components.apu import ApuTable
from drivelines.cycles.cycles import Cycle, load_cycle
from drivelines.errors import InfeasibleError, ParameterError
from drivelines.units import LITRES_PER_GALLON, M_PER_MI

#: Engine-speed grid of the thesis configuration (Table 5.5): 10 points over 0-4500 rpm.
THESIS_SPEED_GRID_RPM = np.linspace(0.0, 4500.0, 10)
METRES_PER_MILE = M_PER_MI  # the name this module has always exported


@dataclass(frozen=True)
class StepResult:
    """Outcome of one step for arrays of candidates (all arrays broadcast together)."""

    soc_next: np.ndarray
    fuel_g: np.ndarray
    apu_power_w: np.ndarray
    battery_power_w: np.ndarray
    start: np.ndarray
    feasible: np.ndarray
    spilled_j: np.ndarray


@dataclass
class EnergyProblem:
    """Charge-sustaining (or depleting, hold, charge) operation of a BEVx over one cycle.

    Parameters
    ----------
    vehicle : Vehicle
        A vehicle with an APU (``get_vehicle("bevx")``).
    cycle : Cycle or str
        The drive cycle (a bundled name, a CSV path or a :class:`Cycle`).
    soc_initial : float, optional
        Initial SOC (default: the vehicle's CS level ``soc_cs``).
    soc_target : float, optional
        Target SOC (default: the CS level).
    soc_min, soc_max : float, optional
        Hard SOC window (defaults: ``soc_cs_min`` and ``max(soc_cs, soc_initial, target)``).
    speed_grid_rpm : array_like, optional
        Engine-speed grid (default: the thesis' 10 points over 0-4500 rpm).
    aux_w : float or array, optional
        Auxiliary electrical load [W], constant or one value per step (the 5-cycle sequence
        switches the A/C load per cycle); default: the vehicle's ``aux_w``.
    """

    vehicle: object
    cycle: Cycle | str
    soc_initial: float | None = None
    soc_target: float | None = None
    soc_min: float | None = None
    soc_max: float | None = None
    speed_grid_rpm: np.ndarray | None = None
    aux_w: float | np.ndarray | None = None
    apu: ApuTable = field(init=False)

    def __post_init__(self):
        v = self.vehicle
        if getattr(v, "apu", None) is None:
            raise ParameterError(f"vehicle '{getattr(v, 'name', v)}' has no APU; energy "
                                 "management needs a range extender such as 'bevx'")
        if isinstance(self.cycle, str):
            self.cycle = load_cycle(self.cycle)
        p = v.parameters
        cs = float(p["soc_cs"])
        self.soc_initial = cs if self.soc_initial is None else _fraction("soc_initial",
                                                                         self.soc_initial)
        self.soc_target = cs if self.soc_target is None else _fraction("soc_target",
                                                                       self.soc_target)
        self.soc_min = float(p["soc_cs_min"]) if self.soc_min is None else _fraction(
            "soc_min", self.soc_min)
        if self.soc_max is None:
            self.soc_max = max(cs, self.soc_initial, self.soc_target)
        self.soc_max = _fraction("soc_max", self.soc_max)
        bat = v.battery
        if not bat.soc_min <= self.soc_min < self.soc_max <= bat.soc_max:
            raise ParameterError(f"SOC window [{self.soc_min:g}, {self.soc_max:g}] must lie in "
                                 f"the battery window [{bat.soc_min:g}, {bat.soc_max:g}]")
        for name in ("soc_initial", "soc_target"):
            value = getattr(self, name)
            if not self.soc_min <= value <= self.soc_max:
                raise ParameterError(f"{name} = {value:g} is outside the SOC window "
                                     f"[{self.soc_min:g}, {self.soc_max:g}]")
        grid = THESIS_SPEED_GRID_RPM if self.speed_grid_rpm is None else self.speed_grid_rpm
        self.speed_grid_rpm = np.asarray(grid, float)
        self.apu = v.apu.table(self.speed_grid_rpm)
        aux = float(p["aux_w"]) if self.aux_w is None else self.aux_w
        self._traction()
        aux = np.asarray(aux, float)
        if aux.ndim == 0:
            aux = np.full(self.n_steps, float(aux))
        if aux.shape != (self.n_steps,):
            raise ParameterError(f"aux_w must be a number or one value per step "
                                 f"({self.n_steps}), got shape {aux.shape}")
        if not np.all(np.isfinite(aux) & (aux >= 0)):
            raise ParameterError("aux_w must be finite and >= 0 W")
        self.aux_w = aux
        self.demand_w = self.traction_w + self.aux_w

    # -- the exogenous demand --------------------------------------------------------------
    def _traction(self) -> None:
        """Traction-side electrical demand per step from the compiled driveline.

        The backward simulation gives it when the vehicle can follow the schedule exactly. When
        it cannot (motor torque or traction short for a few seconds, as the BEVx on US06), the
        forward simulation's driver follows it as closely as the powertrain allows; the run is
        accepted when the driven trace keeps the EPA tolerance (±2 mph within 1 s) and the
        shortfall is reported in :attr:`trace_note`; otherwise :class:`InfeasibleError` says
        where and by how much.
        """
        from drivelines.cycles.cycles import check_trace
        from drivelines.sim.simulate import backward, forward

        vehicle = self.vehicle.with_params(aux_w=0.0)
        res = backward(vehicle, self.cycle, soc_initial=self.soc_initial, strict=False)
        battery_side = ("soc_window", "battery_power", "battery_charge")
        serious = [i for i in res.issues if i.kind not in battery_side]
        t = np.asarray(self.cycle.time_s, float)
        self.trace_note = ""
        if not serious:
            self.traction_w = np.asarray(res["motor_elec_power_w"], float)[1:]
            self.speed_mps = np.asarray(res["speed_mps"], float)
        else:
            fwd = forward(vehicle, self.cycle, soc_initial=self.soc_initial)
            trace = check_trace(self.cycle, fwd["time_s"], fwd["speed_mps"])
            shortfall = "; ".join(i.describe() for i in serious)
            if not trace.ok:
                raise InfeasibleError(f"cycle '{self.cycle.name}' is beyond the powertrain: "
                                      f"{shortfall}; the driven trace leaves the EPA tolerance "
                                      f"({trace.summary()})")
            tf = np.asarray(fwd["time_s"], float)
            energy = np.concatenate(([0.0], np.cumsum(
                0.5 * (fwd["motor_elec_power_w"][1:] + fwd["motor_elec_power_w"][:-1])
                * np.diff(tf))))
            self.traction_w = np.diff(np.interp(t, tf, energy)) / np.diff(t)
            self.speed_mps = np.interp(t, tf, np.asarray(fwd["speed_mps"], float))
            self.trace_note = (f"schedule not followable exactly ({shortfall}); driven within "
                               f"the EPA tolerance, max error {trace.max_error_mph:.2f} mph")
        self.dt_s = np.diff(t)
        if np.any(self.dt_s <= 0):
            raise ParameterError("cycle time must increase strictly")
        self.accel_mps2 = np.diff(self.speed_mps) / self.dt_s
        self.n_steps = self.dt_s.size
        self.distance_m = float(np.sum(0.5 * (self.speed_mps[1:] + self.speed_mps[:-1])
                                       * self.dt_s))

    # -- the one-step energy model ---------------------------------------------------------
    def step(self, k: int, soc: np.ndarray, index: np.ndarray, next_index: np.ndarray
             ) -> StepResult:
        """Advance the SOC by step ``k`` for the APU transition ``index -> next_index``.

        All arguments broadcast (candidates x batch). Feasible when the battery can deliver
        the power, the engine does not charge above ``soc_max`` and the SOC stays at or above
        ``soc_min``; regeneration above ``soc_max`` is spilled to the friction brakes.
        """
        fuel_rate, p_apu, start = self.apu.stage(index, next_index)
        soc_next, p_batt, feasible, spilled = self.advance(k, soc, p_apu)
        return StepResult(soc_next, fuel_rate * float(self.dt_s[k]), p_apu, p_batt, start,
                          feasible, spilled)

    def advance(self, k: int, soc: np.ndarray, p_apu: np.ndarray):
        """Battery side of step ``k`` for an APU electrical output ``p_apu`` [W].

        Returns
        -------
        soc_next, battery_power_w, feasible, spilled_j
        """
        # drivelines.components.battery_step.advance: the engine may not charge above the
        # ceiling; braking energy is spilled instead
        soc_next, p_batt, feasible, spilled = self.vehicle.battery.advance(
            soc, p_apu, self.demand_w[k], self.dt_s[k], self.soc_min, self.soc_max)
        return soc_next, p_batt, feasible, spilled * self.battery_energy_per_soc_j

    # -- reporting helpers -----------------------------------------------------------------
    @property
    def fuel_density_g_per_l(self) -> float:
        return 1000.0 * float(self.vehicle.parameters["fuel_density_kg_per_l"])

    def mpg(self, fuel_g: float) -> float:
        """Miles per US gallon for a fuel mass over this cycle (inf when no fuel)."""
        gallons = fuel_g / self.fuel_density_g_per_l / LITRES_PER_GALLON
        miles = self.distance_m / METRES_PER_MILE
        return float("inf") if gallons <= 0 else miles / gallons

    @property
    def q_lhv_j_per_g(self) -> float:
        return float(self.vehicle.parameters["q_lhv_j_per_kg"]) / 1000.0

    @property
    def battery_energy_per_soc_j(self) -> float:
        """Battery energy per unit SOC at the target [J] (capacity times OCV)."""
        bat = self.vehicle.battery
        return float(bat.capacity_ah * 3600.0 * bat.ocv(self.soc_target))


def _fraction(name: str, value) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number (a fraction, 0.065 = 6.5 %), "
                             f"got {value!r}") from None
    if not (math.isfinite(x) and 0 <= x <= 1):
        raise ParameterError(f"{name} must be a fraction in [0, 1] (0.065 = 6.5 %), got {x:g}")
    return x


__all__ = [
    "THESIS_SPEED_GRID_RPM",
    "LITRES_PER_GALLON",
    "METRES_PER_MILE",
    "StepResult",
    "EnergyProblem",
]
