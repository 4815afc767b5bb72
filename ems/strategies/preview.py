"""What the energy MPC knows of the next seconds of the cycle: its preview of the demand.

A preview gives, at decision step ``k``, the step lengths [s] and the electrical demand [W] of
the next ``n`` plant steps ``k .. k + n - 1`` (traction plus auxiliaries, as the plant's
:attr:`~drivelines.sim.plant.Plant.demand_w`). The plant itself always follows the true cycle;
only the controller's plan uses the preview.

* :class:`PerfectPreview` — the plant's own future demand (an upper bound of what a
  navigation-based prediction can give).
* :class:`NoisyPreview` — the same with a seeded prediction error that grows with the preview
  distance. The traction part of the demand at distance ``d`` seconds ahead is scaled by
  ``1 + e(d)``, where ``e`` is a random walk in the preview distance: ``e(0) = 0`` (the
  current step's demand is known, as the other strategies know it) and the increments over a
  step of ``dt`` seconds are normal with variance ``sigma**2 * dt / 10 s``, so the error's
  standard deviation is ``sigma`` at 10 s ahead and ``sigma * sqrt(d / 10 s)`` at ``d``
  (a drifting error, correlated along the preview, not white noise that averages out over
  the horizon). The auxiliary load is known. The predicted demand is kept within what the
  powertrain delivers (:attr:`~drivelines.sim.plant.Plant.deliverable_w`). The random numbers
  of decision ``k`` come from ``numpy.random.default_rng([seed, k])``: the same seed gives
  the same run, whatever the horizon's history.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from drivelines.errors import ParameterError, suggest

__all__ = ["PREVIEWS", "NOISE_REFERENCE_S", "PerfectPreview", "NoisyPreview", "make_preview"]

#: Names of the preview models.
PREVIEWS = ("perfect", "noisy")
#: Preview distance at which the noisy preview's relative error has the standard deviation
#: ``sigma`` [s].
NOISE_REFERENCE_S = 10.0


class PerfectPreview:
    """The plant's own demand of the next steps.

    Parameters
    ----------
    plant : Plant
        The plant the controller runs on.
    """

    name = "perfect"

    def __init__(self, plant) -> None:
        self.plant = plant
        self.dt_s = np.asarray(plant.dt_s, float)
        self.demand_w = np.asarray(plant.demand_w, float)

    def window(self, k: int, n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Step lengths [s] and demand [W] of steps ``k .. k + n - 1`` (clipped at the end)."""
        end = min(k + n, self.dt_s.size)
        return self.dt_s[k:end], self.demand_w[k:end]

    def end_speed(self, k: int, n: int) -> float:
        """Vehicle speed [m/s] at the end of step ``k + n - 1`` (the horizon's end)."""
        return float(self.plant.speed_mps[min(k + n, self.dt_s.size)])


class NoisyPreview(PerfectPreview):
    """The plant's demand with a seeded error growing with the preview distance (see module).

    Parameters
    ----------
    plant : Plant
    sigma : float
        Standard deviation of the relative traction-power error at
        :data:`NOISE_REFERENCE_S` ahead [-] (>= 0).
    seed : int
        Seed of the prediction errors.
    """

    name = "noisy"

    def __init__(self, plant, sigma: float, seed: int = 0) -> None:
        super().__init__(plant)
        if not (math.isfinite(sigma) and sigma >= 0):
            raise ParameterError(f"preview noise sigma must be a number >= 0, got {sigma!r}")
        self.sigma = float(sigma)
        self.seed = int(seed)
        self.aux_w = np.asarray(plant.aux_w, float)
        self.ceiling_w = float(plant.deliverable_w)

    def errors(self, k: int, n: int) -> NDArray[np.float64]:
        """Relative errors of the predictions made at step ``k`` of steps ``k .. k + n`` (the
        last: the horizon's end; ``errors[0] = 0``)."""
        end = min(k + n, self.dt_s.size)
        dt = self.dt_s[k:end]
        rng = np.random.default_rng([self.seed, int(k)])
        steps = rng.standard_normal(dt.size) * np.sqrt(dt / NOISE_REFERENCE_S)
        return np.concatenate(([0.0], self.sigma * np.cumsum(steps)))

    def window(self, k: int, n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        dt, demand = super().window(k, n)
        error = self.errors(k, n)[: dt.size]
        aux = self.aux_w[k : k + dt.size]
        predicted = aux + (demand - aux) * (1.0 + error)
        return dt, np.minimum(predicted, self.ceiling_w)

    def end_speed(self, k: int, n: int) -> float:
        """The speed at the horizon's end with the kinetic energy off by the same relative
        error as the traction power there."""
        error = float(self.errors(k, n)[-1])
        return super().end_speed(k, n) * math.sqrt(max(0.0, 1.0 + error))


def make_preview(plant, name: str, sigma: float = 0.1, seed: int = 0) -> PerfectPreview:
    """The preview ``name`` (:data:`PREVIEWS`) of ``plant``; unknown names get a hint."""
    if name == "perfect":
        return PerfectPreview(plant)
    if name == "noisy":
        return NoisyPreview(plant, sigma, seed)
    raise ParameterError(f"unknown preview '{name}' ({suggest(name, PREVIEWS)})")
