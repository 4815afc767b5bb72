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

__all__ = ["SteadyKalman"]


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
        P = solve_discrete_are(self.Aa.T, self.Ca.T, Qn, Rn)  # a-priori covariance
        S = self.Ca @ P @ self.Ca.T + Rn
        self.K = P @ self.Ca.T @ np.linalg.inv(S)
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
