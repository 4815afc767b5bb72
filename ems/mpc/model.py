"""Exact discretisation of a compiled driveline for MPC: prediction model and named outputs.

``x[k+1] = Ad x[k] + Bd u[k] + Ed l[k]`` is the exact zero-order hold of
``x' = A x + B u + H l`` (:meth:`drivelines.model.numeric_form.NumericModel.discretize`): the
mover torques ``u`` and the road force ``l`` are held over the step. Outputs are affine in
``(x, u, l)``: ``y = Cy x + Dy u + Fy l`` (instantaneous, continuous-time values at the sample):

- ``w_<block>`` the speed of any block (measured outputs: motor and wheel speed) [rad/s];
- every state by its name (``dtheta_<shaft>`` a shaft twist [rad]);
- ``T_<shaft>`` the torque of a flexible shaft, ``k twist + c d(twist)/dt`` [N·m];
- ``a_veh`` the vehicle acceleration ``r_wh w_wh'`` [m/s²] (its jerk is the rate of this output,
  penalised by :class:`ems.mpc.linear.LinearMPC` through ``rate_weights``);
- ``U_<mover>`` the input itself [N·m].
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from drivelines.errors import ParameterError, suggest

__all__ = ["DiscreteModel", "discretize", "flexible_shafts"]


@dataclass(frozen=True)
class DiscreteModel:
    """A driveline discretised at ``dt_s`` with named affine outputs (SI units).

    Attributes
    ----------
    Ad, Bd, Ed : ndarray
        ``(nx, nx)``, ``(nx, nu)``, ``(nx,)``: state, input and road-force maps over one step.
    A, B, H : ndarray
        The continuous matrices the discrete ones come from.
    dt_s : float
        Sampling time [s].
    states, inputs : tuple of str
    outputs : dict
        Output name -> ``(Cy (nx,), Dy (nu,), Fy float)``.
    """

    Ad: np.ndarray
    Bd: np.ndarray
    Ed: np.ndarray
    A: np.ndarray
    B: np.ndarray
    H: np.ndarray
    dt_s: float
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: dict = field(default_factory=dict)

    @property
    def nx(self) -> int:
        """Number of states."""
        return self.Ad.shape[0]

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return self.Bd.shape[1]

    def output(self, name: str) -> tuple[np.ndarray, np.ndarray, float]:
        """``(Cy, Dy, Fy)`` of one output; unknown names raise ParameterError with a hint."""
        if name not in self.outputs:
            raise ParameterError(f"unknown output '{name}' ({suggest(name, self.outputs)})")
        return self.outputs[name]

    def output_matrix(self, names) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stacked ``(C, D, F)`` of several outputs (rows in the order of ``names``)."""
        rows = [self.output(n) for n in names]
        if not rows:
            return np.zeros((0, self.nx)), np.zeros((0, self.nu)), np.zeros(0)
        return (
            np.array([r[0] for r in rows]),
            np.array([r[1] for r in rows]),
            np.array([r[2] for r in rows], dtype=float),
        )

    def evaluate(self, name: str, x, u, road_n) -> float:
        """One output at ``x`` [states], ``u`` [N·m], road force ``l`` [N]."""
        c, d, f = self.output(name)
        return float(c @ np.asarray(x, float) + d @ np.atleast_1d(u) + f * float(road_n))

    def step(self, x, u, road_n) -> np.ndarray:
        """One exact step ``Ad x + Bd u + Ed l``."""
        return self.Ad @ np.asarray(x, float) + self.Bd @ np.atleast_1d(u) + self.Ed * float(road_n)


def flexible_shafts(states) -> list[str]:
    """The flexible shafts of a model: the names behind its ``dtheta_<shaft>`` states."""
    return [s[len("dtheta_") :] for s in states if s.startswith("dtheta_")]


def discretize(numeric, dt_s: float, wheel: str = "wh") -> DiscreteModel:
    """Exact ZOH discretisation of a compiled driveline at ``dt_s`` [s] with named outputs.

    Parameters
    ----------
    numeric : drivelines.model.numeric_form.NumericModel
        ``model.numeric(params)`` (or ``Vehicle.numeric``).
    dt_s : float
        Sampling time [s], > 0 and finite.
    wheel : str
        The wheel block (its radius ``r_<wheel>`` gives the vehicle acceleration).

    Returns
    -------
    DiscreteModel
    """
    if not (isinstance(dt_s, (int, float)) and np.isfinite(dt_s) and dt_s > 0):
        raise ParameterError(f"dt_s: must be a finite number > 0 s, got {dt_s!r}")
    A, B = np.asarray(numeric.A, float), np.asarray(numeric.B, float)
    H = np.asarray(numeric.H, float)[:, 0]
    Ad, Bd, Hd = numeric.discretize(float(dt_s))
    states = tuple(numeric.states)
    nx, nu = A.shape[0], B.shape[1]
    outputs: dict[str, tuple[np.ndarray, np.ndarray, float]] = {}
    zu = np.zeros(nu)
    for i, s in enumerate(states):
        outputs[s] = (np.eye(nx)[i], zu, 0.0)
    n_speed = numeric.mass_matrix.shape[0]
    for block, row in numeric.speed_map.items():
        c = np.zeros(nx)
        c[:n_speed] = row
        outputs.setdefault(f"w_{block}", (c, zu, 0.0))
    params = numeric.parameters
    for shaft in flexible_shafts(states):
        i = states.index(f"dtheta_{shaft}")
        k, c = params[f"k_{shaft}"], params.get(f"c_{shaft}", 0.0)
        # the twist rate is row i of A (kinematic: no input, no road force)
        outputs[f"T_{shaft}"] = (k * np.eye(nx)[i] + c * A[i], zu, 0.0)
    w = f"w_{wheel}"
    if w in states and f"r_{wheel}" in params:
        j, r = states.index(w), params[f"r_{wheel}"]
        outputs["a_veh"] = (r * A[j], r * B[j], float(r * H[j]))
    for m, name in enumerate(numeric.inputs):
        outputs[name] = (np.zeros(nx), np.eye(nu)[m], 0.0)
    return DiscreteModel(
        Ad=Ad, Bd=Bd, Ed=Hd[:, 0], A=A, B=B, H=H, dt_s=float(dt_s), states=states,
        inputs=tuple(numeric.inputs), outputs=outputs,
    )  # fmt: skip
