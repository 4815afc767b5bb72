"""Steady-state discrete Kalman filter on the MPC's own discretised driveline.

State ``[x; l]``: the driveline states plus the road force ``l`` as a random walk (the
disturbance the linear model takes as an input). Measurements: block speeds (motor and wheel
speed, outputs ``w_<block>`` of :class:`ems.mpc.model.DiscreteModel`) with white noise of the
stated standard deviations. The gain is the stationary one (``solve_discrete_are`` on the dual
system); the shaft twist is estimated from the two speeds through the model.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from drivelines.errors import ParameterError
from ems.mpc.model import DiscreteModel

__all__ = ["SteadyKalman", "TimeVaryingKalman"]


class SteadyKalman:
    """Stationary Kalman filter (current-estimate form) with a road-force random walk.

    Parameters
    ----------
    model : DiscreteModel
    measured : sequence of str
        Measured outputs (``("w_mot", "w_wh")``).
    noise_std : sequence of float
        Measurement noise standard deviation per measured output [rad/s], > 0.
    process_std : float
        Process noise on each state per step, relative [state units] (model error).
    road_std_n : float
        Random-walk standard deviation of the road force per step [N].
    """

    def __init__(
        self,
        model: DiscreteModel,
        measured: Sequence[str] = ("w_mot", "w_wh"),
        noise_std: Sequence[float] = (0.05, 0.05),
        process_std: float = 1e-3,
        road_std_n: float = 2.0,
    ):
        from scipy.linalg import solve_discrete_are

        r = np.asarray(noise_std, dtype=float)
        if r.shape != (len(measured),) or not np.all(np.isfinite(r)) or np.any(r <= 0):
            raise ParameterError(
                f"noise_std: one finite value > 0 per measurement, got {noise_std!r}"
            )
        for name, val in (("process_std", process_std), ("road_std_n", road_std_n)):
            if not (np.isfinite(val) and val > 0):
                raise ParameterError(f"{name}: must be finite and > 0, got {val!r}")
        nx, nu = model.nx, model.nu
        self.model, self.measured = model, tuple(measured)
        C, D, F = model.output_matrix(self.measured)
        if np.any(D) or np.any(F):
            raise ParameterError("measured: only outputs of the state alone can be measured")
        self.Aa = np.block([[model.Ad, model.Ed[:, None]], [np.zeros((1, nx)), np.ones((1, 1))]])
        self.Ba = np.vstack([model.Bd, np.zeros((1, nu))])
        self.Ca = np.hstack([C, np.zeros((len(measured), 1))])
        Qn = np.diag(np.concatenate([np.full(nx, process_std**2), [road_std_n**2]]))
        Rn = np.diag(r**2)
        self.Qn, self.Rn = Qn, Rn
        P = solve_discrete_are(self.Aa.T, self.Ca.T, Qn, Rn)  # a-priori covariance
        S = self.Ca @ P @ self.Ca.T + Rn
        self.K = P @ self.Ca.T @ np.linalg.inv(S)
        self.K_steady = self.K.copy()
        self.P_prior = P
        self.P_post = (np.eye(nx + 1) - self.K @ self.Ca) @ P
        self.reset(np.zeros(nx), 0.0)

    def reset(self, x0, l0: float = 0.0) -> None:
        """Start from the a-priori estimate ``x0`` [states] and road force ``l0`` [N]."""
        self._prior = np.concatenate([np.asarray(x0, float), [float(l0)]])

    def update(self, y) -> tuple[np.ndarray, float]:
        """Correct with the measurement ``y``: the estimate ``(x_hat, l_hat)`` at this sample."""
        innovation = np.asarray(y, float) - self.Ca @ self._prior
        post = self._prior + self.K @ innovation
        self._post = post
        return post[:-1].copy(), float(post[-1])

    def predict(self, u) -> None:
        """Propagate the last corrected estimate over one step with input ``u`` [N·m]."""
        self._prior = self.Aa @ self._post + self.Ba @ np.atleast_1d(u)

    def std(self) -> np.ndarray:
        """Stationary a-posteriori standard deviation of ``[x; l]``."""
        return np.sqrt(np.diag(self.P_post))


class TimeVaryingKalman(SteadyKalman):
    """The same filter with the gain from the propagated covariance (Riccati recursion): from
    a wide initial covariance it trusts the first measurements more, then tends to the
    stationary gain of :class:`SteadyKalman`.

    Parameters
    ----------
    initial_std : sequence of float, optional
        Standard deviation of the initial estimate per state and of the road force [state
        units, N]; default 1 rad/s on speeds, 0.05 rad on twists, 300 N on the road force.
    **kwargs
        As :class:`SteadyKalman`.
    """

    def __init__(
        self, model: DiscreteModel, *args, initial_std: Sequence[float] | None = None, **kwargs
    ):
        super().__init__(model, *args, **kwargs)
        if initial_std is None:
            initial_std = [0.05 if s.startswith("dtheta_") else 1.0 for s in model.states] + [300.0]
        sd = np.asarray(initial_std, dtype=float)
        if sd.shape != (model.nx + 1,) or not np.all(np.isfinite(sd)) or np.any(sd <= 0):
            raise ParameterError(
                f"initial_std: {model.nx + 1} finite values > 0, got {initial_std!r}"
            )
        self.P0 = np.diag(sd**2)
        self._P = self.P0.copy()

    def reset(self, x0, l0: float = 0.0) -> None:
        """Start from ``x0``, ``l0`` with the initial covariance."""
        super().reset(x0, l0)
        if hasattr(self, "P0"):
            self._P = self.P0.copy()

    def update(self, y) -> tuple[np.ndarray, float]:
        """Correct with ``y`` using the gain of the current covariance."""
        C = self.Ca
        S = C @ self._P @ C.T + self.Rn
        self.K = self._P @ C.T @ np.linalg.inv(S)
        self._P = (np.eye(len(self._P)) - self.K @ C) @ self._P
        return super().update(y)

    def predict(self, u) -> None:
        """Propagate the estimate and its covariance over one step."""
        super().predict(u)
        self._P = self.Aa @ self._P @ self.Aa.T + self.Qn
