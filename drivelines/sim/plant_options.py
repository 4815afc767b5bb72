"""What a controller may choose from, and when: the engine-speed grid, moves and decision period.

:class:`PlantOptions` is shared by the causal strategies' loop and the DP
(:mod:`drivelines.sim.plant` re-exports it). Every rate is per second, so that a run converges
as the time step shrinks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from drivelines.errors import ParameterError

__all__ = ["THESIS_SPEED_GRID_RPM", "PlantOptions", "speed_shifts"]

#: Engine-speed grid of the thesis configuration (Table 5.5): 10 points over 0-4500 rpm.
THESIS_SPEED_GRID_RPM = np.linspace(0.0, 4500.0, 10)


def speed_shifts(
    grid_rpm: NDArray[np.float64], move_rpm: float, resolution_rpm: float
) -> NDArray[np.int64]:
    """Grid-index shifts for an engine-speed move and resolution (1000/500 rpm -> -2..2).

    Parameters
    ----------
    grid_rpm : ndarray
        Engine-speed grid, rpm (uniform step).
    move_rpm, resolution_rpm : float
        Largest speed move per step and its resolution, rpm.

    Returns
    -------
    ndarray of int64
    """
    step = float(np.min(np.diff(grid_rpm)))
    if (
        resolution_rpm < step - 1e-9
        or abs(resolution_rpm / step - round(resolution_rpm / step)) > 1e-9
    ):
        raise ParameterError(
            f"resolution_rpm must be a multiple of the speed-grid step "
            f"{step:g} rpm, got {resolution_rpm:g}"
        )
    n = int(round(move_rpm / resolution_rpm))
    r = int(round(resolution_rpm / step))
    return np.arange(-n, n + 1, dtype=np.int64) * r


@dataclass(frozen=True)
class PlantOptions:
    """What a controller may choose from at each step (engine-speed moves, on/off rules).

    Every rate is per second, so that a run converges as the time step shrinks (at 1 s steps
    the moves are those of the thesis). Two configurations are in use:

    * ``PlantOptions()`` — the causal strategies and the replay loop
      (:func:`ems.strategies.loop.simulate`): the engine speed changes by up to 1000 rpm/s at
      500 rpm resolution (±1000 rpm per 1 s step; at 0.5 s steps ±500 rpm; below, one
      500 rpm move once 0.5 s have passed since the last change), and the engine may stop from
      any speed ("off" is always a candidate);
    * ``PlantOptions.thesis_dp()`` — the DP (:mod:`ems.dp.strategy`, thesis Table 5.5):
      500 rpm/s (±500 rpm per 1 s step) and no direct stop: the engine stops only when a move
      takes it below idle, so it must pass through idle. The DP moves by whole grid steps:
      at steps shorter than ``resolution / rate`` it still moves one grid step per step.

    Parameters
    ----------
    speed_grid_rpm : tuple of float
        Engine-speed grid, rpm: starts at 0, uniform, contains idle (default: the thesis' 10
        points over 0-4500 rpm).
    speed_rate_rpm_s : float
        Largest engine-speed rate, rpm/s (> 0).
    speed_resolution_rpm : float
        Resolution of the moves, rpm (a multiple of the grid step).
    stop_from_any_speed : bool
        Whether "off" is a choice at every running speed (else only below idle).
    control_period_s : float
        How often a causal strategy decides, s (> 0; default 1 s, the thesis' step). At
        steps shorter than this the engine holds its state and speed between decisions (the
        plant's safety layer still acts at every step), so that a run at 0.1 s steps makes
        the same kind of decisions as one at 1 s; at steps of 1 s or longer every step is a
        decision. The DP decides at every step.
    """

    speed_grid_rpm: tuple[float, ...] = tuple(float(x) for x in THESIS_SPEED_GRID_RPM)
    speed_rate_rpm_s: float = 1000.0
    speed_resolution_rpm: float = 500.0
    stop_from_any_speed: bool = True
    control_period_s: float = 1.0

    def __post_init__(self) -> None:
        grid = np.asarray(self.speed_grid_rpm, float)
        if grid.ndim != 1 or grid.size < 2 or not np.all(np.isfinite(grid)):
            raise ParameterError(
                "plant options: speed_grid_rpm must be a list of at least two finite speeds, rpm"
            )
        object.__setattr__(self, "speed_grid_rpm", tuple(float(x) for x in grid))
        for name, unit in (
            ("speed_rate_rpm_s", "rpm/s"),
            ("speed_resolution_rpm", "rpm"),
            ("control_period_s", "s"),
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ParameterError(
                    f"plant options: {name} must be a number > 0 {unit}, got {value!r}"
                )

    @classmethod
    def thesis_dp(cls, speed_grid_rpm=None) -> PlantOptions:
        """The DP's configuration: one grid step per second (±500 rpm per 1 s step on the
        thesis grid), stop only through idle."""
        grid = np.asarray(
            THESIS_SPEED_GRID_RPM if speed_grid_rpm is None else speed_grid_rpm, float
        )
        step = float(np.min(np.diff(grid))) if grid.size > 1 else 1.0
        return cls(tuple(float(x) for x in grid), step, step, False)

    @property
    def speed_move_rpm(self) -> float:
        """The largest move of a 1 s step, rpm (the thesis' per-step figure)."""
        return float(self.speed_rate_rpm_s)

    @property
    def grid(self) -> NDArray[np.float64]:
        """The engine-speed grid as an array, rpm."""
        return np.asarray(self.speed_grid_rpm, float)

    def shifts(self, dt_s: float = 1.0) -> NDArray[np.int64]:
        """Grid-index shifts of the moves allowed over a step of ``dt_s`` [s] (``-2..2`` for
        1000 rpm/s at 500 rpm over 1 s; at least one resolution step)."""
        move = max(self.speed_rate_rpm_s * dt_s, self.speed_resolution_rpm)
        return speed_shifts(self.grid, move, self.speed_resolution_rpm)

    def reach(self, dt_s: ArrayLike) -> NDArray[np.int64]:
        """Whole resolution steps the rate allows over each step ``dt_s`` [s] (0 where the
        step is shorter than ``resolution / rate``)."""
        moves = self.speed_rate_rpm_s * np.asarray(dt_s, float) / self.speed_resolution_rpm
        return np.floor(moves + 1e-9).astype(np.int64)

    def decisions(self, dt_s: ArrayLike) -> NDArray[np.bool_]:
        """Which steps of lengths ``dt_s`` [s] are decisions: the first, then each step that
        starts at least :attr:`control_period_s` after the last decision (every step when the
        steps are at least that long)."""
        dt = np.atleast_1d(np.asarray(dt_s, float))
        start = np.concatenate(([0.0], np.cumsum(dt)[:-1]))
        decide = np.zeros(dt.size, dtype=np.bool_)
        due = 0.0
        period = float(self.control_period_s)
        for k, t in enumerate(start):
            if t >= due - 1e-9 * period:
                decide[k] = True
                due = t + period
        return decide

    @property
    def move_time_s(self) -> float:
        """Time one resolution step takes at the rate, s."""
        return float(self.speed_resolution_rpm / self.speed_rate_rpm_s)
