"""Auxiliary power unit (range extender): engine driving a generator at a constant ratio.

Operating rules (thesis §5.2.2 and the issue's engine start time), used by every energy
management strategy alike:

* The engine speed is the control; when running, the engine sits on its maximum-efficiency
  torque line (thesis Fig. 5.3) and the generator absorbs that torque.
* A start takes the engine from rest to idle in one control step: the generator cranks it,
  drawing the APU's kinetic energy at idle (``J_apu * w_idle**2 / 2``, ``J_apu`` read from the
  compiled driveline) from the bus, and the start burns ``start_fuel_g`` (``start_fuel_idle_s``
  seconds of idle fuel; 10 s from Gaines, Rask & Keller, Argonne National Laboratory, "Which
  is greener: idle, or stop and restart?", TRB 2013: a warm restart uses about the fuel of 10 s
  of idling). Both are per start, independent of the step length.
* A change of engine speed while running changes the rotor's kinetic energy
  (``ApuTable.kinetic_j``); the generator supplies or absorbs it within the step.
* The engine's viscous friction (``b_ice`` of the compiled driveline, reduced to the engine
  shaft: ``friction_nms``) is taken from the engine's torque before the generator: the
  electrical output at speed ``w`` is that of ``T_engine - b w``.
* At idle the engine burns its idle fuel and delivers no torque ("no torque at or below idle").
* Asking for a speed below idle while running turns the engine off (speed 0); the rotor coasts
  down and its kinetic energy is lost.

Powers are electrical, at the generator terminals (positive = into the DC bus).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from drivelines.components import apu_rules
from drivelines.components.electric_machine import ElectricMachine
from drivelines.components.engine import Engine
from drivelines.errors import ParameterError
from drivelines.units import RPM_TO_RADPS


@dataclass(frozen=True)
class ApuTable:
    """The APU tabulated on an engine-speed grid (engine on its optimal line).

    Attributes
    ----------
    speed_rpm : ndarray
        Grid of engine speeds, rpm (starts at 0).
    fuel_g_per_s : ndarray
        Fuel rate at each speed when running there (0 at 0 rpm and below idle).
    power_w : ndarray
        Generator electrical output at each speed, W (0 at and below idle).
    engine_torque_nm : ndarray
        Engine torque on its optimal line, N·m (0 at and below idle).
    kinetic_j : ndarray
        Kinetic energy of the APU's rotating parts at each speed, J (0 at rest).
    start_fuel_g : float
        Fuel of one start, g.
    idle_index : int
        Index of the idle speed in the grid.
    """

    speed_rpm: NDArray[np.float64]
    fuel_g_per_s: NDArray[np.float64]
    power_w: NDArray[np.float64]
    engine_torque_nm: NDArray[np.float64]
    kinetic_j: NDArray[np.float64]
    start_fuel_g: float
    idle_index: int

    @property
    def crank_energy_j(self) -> float:
        """Bus energy of one start (the rotor's kinetic energy at idle), J."""
        return float(self.kinetic_j[self.idle_index])

    # The rules themselves are drivelines.components.apu_rules (one implementation, shared
    # with the compiled strategy loop).
    def next_index(self, index: NDArray[np.intp], shift: NDArray[np.intp]) -> NDArray[np.intp]:
        """Grid index after commanding ``index + shift`` (start and shutdown rules applied)."""
        return apu_rules.next_index(
            np.asarray(index), np.asarray(shift), self.idle_index, self.speed_rpm.size
        )

    def command_candidates(
        self,
        command: NDArray[np.intp],
        shifts: NDArray[np.intp],
        stop_any: bool = True,
        reach: ArrayLike | None = None,
    ) -> NDArray[np.intp]:
        """Candidate speed commands around the previous command (thesis §5.3.2).

        While running, ``command + shifts`` (commands below idle mean "off") and "off" itself
        (fuel can always be cut; with ``stop_any=False`` the command itself instead, so the
        engine stops only below idle). From off, the reference is idle: off, or a start towards
        idle ... idle + window, so that a start can be judged by the running point it leads to.
        ``command`` broadcasts against ``shifts`` along the last axis (one command per row).
        ``reach`` (grid steps, one per row or a scalar; default unlimited) limits the running
        moves (the speed rate over the step). Returns one more column than ``shifts``.
        """
        sh = np.asarray(shifts).reshape(-1).astype(np.intp)
        cmd = np.asarray(command)
        shape = np.broadcast_shapes(cmd.shape, np.asarray(shifts).shape)[:-1]
        rows = np.broadcast_to(cmd, shape + (cmd.shape[-1] if cmd.ndim else 1,))[..., 0]
        rows = rows.reshape(-1)
        out = np.empty((rows.size, sh.size + 1), dtype=np.intp)
        lim = np.broadcast_to(np.asarray(-1 if reach is None else reach, np.intp), rows.shape)
        for k in range(rows.size):
            apu_rules.candidates(
                int(rows[k]),
                sh,
                self.idle_index,
                self.speed_rpm.size,
                out[k],
                stop_any,
                int(lim[k]),
            )
        return out.reshape(shape + (sh.size + 1,))

    def follow(self, index: NDArray[np.intp], command: NDArray[np.intp]) -> NDArray[np.intp]:
        """Grid index the engine reaches in one step towards a command (start: rest -> idle)."""
        return apu_rules.follow(np.asarray(index), np.asarray(command), self.idle_index)

    def stage(
        self, index: NDArray[np.intp], next_index: NDArray[np.intp], dt_s: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """Fuel [g], electrical power [W] and start flag of the step ``index -> next`` of
        length ``dt_s`` [s] (:func:`drivelines.components.apu_rules.stage`)."""
        return apu_rules.stage(
            np.asarray(index),
            np.asarray(next_index),
            np.asarray(dt_s, float),
            self.fuel_g_per_s,
            self.power_w,
            self.kinetic_j,
            float(self.start_fuel_g),
        )

    def predict(
        self, index: NDArray[np.intp], command: NDArray[np.intp], dt_s: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The strategies' view of commanding ``command`` from ``index`` for ``dt_s`` [s]:
        fuel [g] and electrical power [W] (:func:`drivelines.components.apu_rules.predict`)."""
        return apu_rules.predict(
            np.asarray(index),
            np.asarray(command),
            np.asarray(dt_s, float),
            self.fuel_g_per_s,
            self.power_w,
            self.kinetic_j,
            float(self.start_fuel_g),
            int(self.idle_index),
        )


@dataclass(frozen=True)
class Apu:
    """Engine + generator coupled at a constant speed ratio.

    Parameters
    ----------
    engine : Engine
    generator : ElectricMachine
    generator_ratio : float
        Generator speed per engine speed [-] (from the compiled driveline's speed map).
    inertia_kgm2 : float
        Inertia of the APU reduced to the engine shaft [kg·m²] (from the compiled driveline).
    friction_nms : float
        Viscous friction of the APU reduced to the engine shaft [N·m·s/rad] (from the
        compiled driveline's damping, ``b_ice``).
    start_fuel_idle_s : float
        Fuel of one start, in seconds of idle fuel [s] (10 s, Argonne; see module docstring).
    """

    engine: Engine
    generator: ElectricMachine
    generator_ratio: float
    inertia_kgm2: float
    friction_nms: float = 0.0
    start_fuel_idle_s: float = 10.0

    def __post_init__(self):
        for name in ("generator_ratio", "inertia_kgm2"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ParameterError(f"APU: {name} must be > 0, got {value!r}")
        for name in ("friction_nms", "start_fuel_idle_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ParameterError(f"APU: {name} must be >= 0, got {value!r}")

    @property
    def idle_rpm(self) -> float:
        return float(self.engine.idle_speed_radps / RPM_TO_RADPS)

    @property
    def max_rpm(self) -> float:
        return float(self.engine.max_speed_radps / RPM_TO_RADPS)

    def running_point(
        self, speed_rpm: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Engine torque [N·m], fuel rate [g/s] and generator output [W] when running at
        ``speed_rpm`` on the engine's maximum-efficiency line (idle: idle fuel, no torque).

        Speeds above idle the generator cannot absorb are clipped to its torque limit.
        """
        n = np.atleast_1d(np.asarray(speed_rpm, float))
        w = n * RPM_TO_RADPS
        above = n > self.idle_rpm * (1 + 1e-9)
        line = self.engine.optimal_operating_line(np.where(above, w, self.engine.idle_speed_radps))
        t_eng = np.where(above, line.torque_nm, 0.0)
        w_gen = w * self.generator_ratio
        t_gen_limit = -self.generator.min_torque(w_gen)  # >= 0, generating capability
        t_eng = np.minimum(t_eng, t_gen_limit * self.generator_ratio)
        fuel, _ = self.engine.fuel_rate(np.where(n > 0, w, 0.0), t_eng)
        fuel = np.where(n >= self.idle_rpm * (1 - 1e-9), fuel, 0.0)
        t_friction = np.where(above, self.friction_nms * w, 0.0)
        t_gen = -np.maximum(t_eng - t_friction, 0.0) / self.generator_ratio
        p_elec, ok = self.generator.electrical_power(w_gen, t_gen)
        power = np.where(above & ok, -p_elec, 0.0)
        return t_eng, fuel, power

    def table(self, speed_grid_rpm: ArrayLike) -> ApuTable:
        """Tabulate the APU on a grid of engine speeds starting at 0 and containing idle."""
        grid = np.asarray(speed_grid_rpm, float)
        if grid.ndim != 1 or grid.size < 2 or grid[0] != 0 or np.any(np.diff(grid) <= 0):
            raise ParameterError("APU speed grid: must start at 0 rpm and increase strictly")
        matches = np.flatnonzero(np.isclose(grid, self.idle_rpm))
        if matches.size != 1:
            raise ParameterError(
                f"APU speed grid: must contain the idle speed {self.idle_rpm:g} rpm"
            )
        if grid[-1] > self.max_rpm * (1 + 1e-9):
            raise ParameterError(
                f"APU speed grid: {grid[-1]:g} rpm exceeds the engine's "
                f"maximum {self.max_rpm:g} rpm"
            )
        torque, fuel, power = self.running_point(grid)
        kinetic = 0.5 * self.inertia_kgm2 * (grid * RPM_TO_RADPS) ** 2
        idle = int(matches[0])
        start_fuel = self.start_fuel_idle_s * float(fuel[idle])
        return ApuTable(grid, fuel, power, torque, kinetic, start_fuel, idle)
