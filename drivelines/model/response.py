"""Time response of a bare compiled driveline (no registered vehicle): ``x' = A x + B u + H l``.

Two methods:

* ``"zoh"`` (default): exact zero-order hold. Between samples ``t[k]`` and ``t[k+1]`` the mover
  torques ``u[k]`` [N·m] and the road force ``l[k]`` [N] are held, and the step is the matrix
  exponential of the augmented matrix ``[[A, B, H], [0, 0, 0]] * dt``: exact for piecewise
  constant inputs, whatever the step or the stiffness. One exponential per distinct step.
* ``"ode"``: :func:`scipy.integrate.solve_ivp` (LSODA, which switches to a stiff method when
  needed, with the exact Jacobian ``A``). Array
  inputs are held between samples too, integrating piece by piece between the samples where
  an input changes; a callable input is evaluated continuously.

Outputs ``y = C x + D u`` and the derivatives ``x'`` are evaluated at each sample with the
inputs held from that sample on.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from drivelines.errors import ParameterError, suggest
from drivelines.model.driveline_model import DrivelineModel
from drivelines.model.numeric_form import zoh_step

METHODS = ("zoh", "ode")


@dataclass(frozen=True)
class Response:
    """A simulated time response; arrays have one row per time sample.

    Attributes
    ----------
    t : ndarray, shape (n_t,)
        Time [s].
    x, xdot : ndarray, shape (n_t, n_states)
        States (speeds [rad/s], twists [rad]) and their derivatives.
    y : ndarray, shape (n_t, n_outputs)
        Outputs (``v_veh`` [m/s] first).
    u : ndarray, shape (n_t, n_inputs)
        Mover torques applied from each sample on [N·m].
    l : ndarray, shape (n_t,)
        Road force [N].
    states, inputs, outputs : tuple of str
        Column names, as in the model.
    """

    t: np.ndarray
    x: np.ndarray
    xdot: np.ndarray
    y: np.ndarray
    u: np.ndarray
    l: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    method: str
    parameters: dict[str, float] = field(repr=False)
    speed_map: dict[str, np.ndarray] = field(repr=False)

    @property
    def columns(self) -> dict[str, np.ndarray]:
        """Name -> column: ``t``, states, ``d/dt <state>``, outputs, inputs and ``F_road``."""
        out = {"t": self.t}
        out.update({s: self.x[:, k] for k, s in enumerate(self.states)})
        out.update({f"d/dt {s}": self.xdot[:, k] for k, s in enumerate(self.states)})
        for k, o in enumerate(self.outputs):
            out.setdefault(o, self.y[:, k])  # an output that is a state is the same column
        out.update({s: self.u[:, k] for k, s in enumerate(self.inputs)})
        out["F_road"] = self.l
        return out

    def __getitem__(self, name: str) -> np.ndarray:
        cols = self.columns
        if name not in cols:
            raise ParameterError(f"response: unknown column '{name}' ({suggest(name, cols)})")
        return cols[name]

    def speed(self, block: str) -> np.ndarray:
        """Speed of ``block`` [rad/s] through the model's speed map."""
        if block not in self.speed_map:
            raise ParameterError(
                f"response: unknown block '{block}' ({suggest(block, self.speed_map)})"
            )
        row = self.speed_map[block]
        return self.x[:, : row.size] @ row

    def acceleration(self, block: str) -> np.ndarray:
        """Angular acceleration of ``block`` [rad/s²] (exact, from ``x'``)."""
        if block not in self.speed_map:
            raise ParameterError(
                f"response: unknown block '{block}' ({suggest(block, self.speed_map)})"
            )
        row = self.speed_map[block]
        return self.xdot[:, : row.size] @ row

    def to_dict(self) -> dict:
        """JSON-ready: ``method``, ``names`` and every column as a list."""
        return {
            "method": self.method,
            "names": {
                "states": list(self.states),
                "inputs": list(self.inputs),
                "outputs": list(self.outputs),
            },
            "parameters": dict(self.parameters),
            "columns": {k: np.asarray(v, float).tolist() for k, v in self.columns.items()},
        }

    def to_json(self, path=None, indent: int | None = None) -> str:
        """The :meth:`to_dict` as JSON text; written atomically to ``path`` when given."""
        text = json.dumps(self.to_dict(), indent=indent)
        if path is not None:
            from drivelines.fileio import write_atomic

            write_atomic(path, lambda fh: fh.write(text))
        return text


# -- input validation ------------------------------------------------------------------------
def _time_vector(t) -> np.ndarray:
    try:
        t = np.asarray(t, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError("simulate: t must be a 1-D array of times in s") from None
    if t.ndim != 1 or t.size < 2:
        raise ParameterError(
            f"simulate: t must be a 1-D array of at least 2 times in s, got shape {t.shape}"
        )
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise ParameterError(f"simulate: t[{bad[0]}] is {t[bad[0]]}; times must be finite")
    step = np.flatnonzero(np.diff(t) <= 0)
    if step.size:
        k = int(step[0])
        raise ParameterError(
            f"simulate: t must be strictly increasing; t[{k + 1}] = "
            f"{t[k + 1]:g} s follows t[{k}] = {t[k]:g} s"
        )
    return t


def _finite(name: str, a: np.ndarray, t: np.ndarray, columns) -> None:
    bad = np.argwhere(~np.isfinite(a.reshape(a.shape[0], -1)))
    if bad.size:
        k, j = bad[0]
        col = f" ({columns[j]})" if columns else ""
        raise ParameterError(
            f"simulate: {name}[{k}]{col} is {a.reshape(a.shape[0], -1)[k, j]} "
            f"at t = {t[k]:g} s; values must be finite"
        )


def _signal(name: str, value, t: np.ndarray, columns: tuple[str, ...], what: str) -> np.ndarray:
    """``value`` (None, scalar, array or callable of t) as an (n_t, len(columns)) array."""
    n_t, m = t.size, len(columns)
    if value is None:
        return np.zeros((n_t, m))
    if callable(value):
        try:
            rows = [np.asarray(value(float(tk)), dtype=float) for tk in t]
        except (TypeError, ValueError) as exc:
            raise ParameterError(
                f"simulate: {name}(t) must return {m} number(s) ({what}): {exc}"
            ) from None
        bad = next((k for k, r in enumerate(rows) if r.size != m), None)
        if bad is not None:
            raise ParameterError(
                f"simulate: {name}(t) returned {rows[bad].size} value(s) at "
                f"t = {t[bad]:g} s; expected {m} ({what})"
            )
        arr = np.array([r.reshape(m) for r in rows]).reshape(n_t, m)
    else:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(
                f"simulate: {name} must be numbers ({what}), got {type(value).__name__}"
            ) from None
        if arr.ndim == 0:
            arr = np.full((n_t, m), float(arr))
        elif arr.ndim == 1 and m == 1 and arr.size == n_t:
            arr = arr.reshape(n_t, 1)
        elif arr.shape != (n_t, m):
            raise ParameterError(
                f"simulate: {name} has shape {arr.shape}; expected ({n_t}, {m}) = (len(t), {what})"
            )
    _finite(name, arr, t, columns)
    return arr


def _initial_state(model: DrivelineModel, x0) -> np.ndarray:
    n = len(model.states)
    if x0 is None:
        return np.zeros(n)
    if isinstance(x0, Mapping):
        out = np.zeros(n)
        for key, value in x0.items():
            if key not in model.states:
                raise ParameterError(
                    f"simulate: x0 names unknown state '{key}' ({suggest(key, model.states)})"
                )
            out[model.states.index(key)] = value
        x0 = out
    try:
        x0 = np.asarray(x0, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError("simulate: x0 must be numbers (one per state)") from None
    if x0.shape != (n,):
        raise ParameterError(
            f"simulate: x0 has shape {x0.shape}; expected ({n},) for states "
            f"{', '.join(model.states)}"
        )
    bad = np.flatnonzero(~np.isfinite(x0))
    if bad.size:
        raise ParameterError(
            f"simulate: x0 ({model.states[bad[0]]}) is {x0[bad[0]]}; values must be finite"
        )
    return x0


# -- integration ------------------------------------------------------------------------------
def _simulate_zoh(A, BH, t, w, x0) -> np.ndarray:
    dts = np.diff(t)
    # one exponential per distinct step; linspace/arange steps differ in the last bits only
    keys = np.array([float(f"{dt:.12g}") for dt in dts])
    unique, which = np.unique(keys, return_inverse=True)
    steps = [zoh_step(A, BH, float(dt)) for dt in unique]
    inc = np.empty((dts.size, x0.size))
    for j, (_, Bd) in enumerate(steps):
        mask = which == j
        inc[mask] = w[:-1][mask] @ Bd.T
    x = np.empty((t.size, x0.size))
    x[0] = x0
    if unique.size == 1:
        Ad = steps[0][0]
        for k in range(dts.size):
            x[k + 1] = Ad @ x[k] + inc[k]
    else:
        for k in range(dts.size):
            x[k + 1] = steps[which[k]][0] @ x[k] + inc[k]
    return x


def _simulate_ode(A, BH, t, w, x0, w_of_t, rtol, atol) -> np.ndarray:
    from scipy.integrate import solve_ivp

    x = np.empty((t.size, x0.size))
    x[0] = x0

    def run(t0, t1, t_eval, x_start, rhs):
        sol = solve_ivp(
            rhs,
            (t0, t1),
            x_start,
            method="LSODA",
            jac=lambda *_: A,
            t_eval=t_eval,
            rtol=rtol,
            atol=atol,
        )
        if not sol.success:  # pragma: no cover - a linear system with a Jacobian converges
            raise ParameterError(f"simulate: the ODE solver failed: {sol.message}")
        return sol.y.T

    if w_of_t is not None:
        x[1:] = run(t[0], t[-1], t[1:], x0, lambda tt, xx: A @ xx + BH @ w_of_t(tt))[:]
        return x
    # pieces over which the held inputs do not change
    change = np.flatnonzero(np.any(np.diff(w, axis=0) != 0, axis=1)) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [t.size - 1]])
    for s, e in zip(starts, ends, strict=True):
        if e <= s:
            continue
        wk = w[s]
        x[s + 1 : e + 1] = run(
            t[s], t[e], t[s + 1 : e + 1], x[s], lambda tt, xx, wk=wk: A @ xx + BH @ wk
        )
    return x


def simulate(
    model: DrivelineModel,
    t,
    u=None,
    l=None,
    x0=None,
    params: Mapping[str, object] | None = None,
    *,
    method: str = "zoh",
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> Response:
    """Simulate ``x' = A x + B u + H l`` of a compiled model.

    Parameters
    ----------
    model : DrivelineModel
    t : array_like, shape (n_t,)
        Strictly increasing sample times [s] (any spacing).
    u : array_like (n_t, n_inputs), scalar, callable or None
        Mover torques [N·m] in the order of ``model.inputs``; ``(n_t,)`` is accepted for one
        input, a scalar applies to every input, a callable ``u(t)`` returns the torques at
        ``t``; None is no torque.
    l : array_like (n_t,), scalar, callable or None
        Road force at the tyres [N] (resisting positive); None is 0.
    x0 : array_like (n_states,), mapping state -> value, or None
        Initial state (zeros by default).
    params : mapping, optional
        Parameter overrides in SI units.
    method : {"zoh", "ode"}
        Exact zero-order hold, or :func:`scipy.integrate.solve_ivp` (a callable input is then
        evaluated continuously).
    rtol, atol : float
        Tolerances of the ``"ode"`` method.

    Returns
    -------
    Response

    Raises
    ------
    ParameterError
        A bad time vector, input shape, non-finite value, unknown state or method.
    """
    if method not in METHODS:
        raise ParameterError(f"simulate: unknown method '{method}' ({suggest(method, METHODS)})")
    for name, tol in (("rtol", rtol), ("atol", atol)):
        if not (isinstance(tol, (int, float)) and math.isfinite(tol) and tol > 0):
            raise ParameterError(f"simulate: {name} must be > 0, got {tol!r}")
    nm = model.numeric(params)
    t = _time_vector(t)
    what_u = f"{len(model.inputs)} input(s) {', '.join(model.inputs)}"
    uu = _signal("u", u, t, model.inputs, what_u)
    ll = _signal("l", l, t, ("F_road",), "the road force F_road in N")[:, 0]
    x_init = _initial_state(model, x0)
    BH = np.hstack([nm.B, nm.H])
    w = np.hstack([uu, ll[:, None]])
    if method == "zoh":
        x = _simulate_zoh(nm.A, BH, t, w, x_init)
    else:
        w_of_t = None
        if callable(u) or callable(l):
            m = len(model.inputs)

            def w_of_t(tt: float) -> np.ndarray:
                k = _held_index(t, tt)
                uk = np.asarray(u(tt), float).reshape(m) if callable(u) else uu[k]
                lk = float(np.asarray(l(tt), float).reshape(1)[0]) if callable(l) else ll[k]
                return np.append(uk, lk)

        x = _simulate_ode(nm.A, BH, t, w, x_init, w_of_t, rtol, atol)
    xdot = x @ nm.A.T + w @ BH.T
    y = x @ nm.C.T + uu @ nm.D.T
    return Response(
        t,
        x,
        xdot,
        y,
        uu,
        ll,
        model.states,
        model.inputs,
        model.outputs,
        method,
        dict(nm.parameters),
        dict(nm.speed_map),
    )


def _held_index(t: np.ndarray, tt: float) -> int:
    """Index of the sample whose held value applies at time ``tt``."""
    return int(np.clip(np.searchsorted(t, tt, side="right") - 1, 0, t.size - 1))


__all__ = ["METHODS", "Response", "simulate"]
