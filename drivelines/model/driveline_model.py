"""The compiled driveline model: symbolic matrices, numeric evaluation, CasADi and python-control.

``x' = A x + B u + H l``, ``y = C x + D u`` with ``x`` the states (speeds [rad/s], twists
[rad]), ``u`` the mover torques [N·m] in declaration order, ``l = F_road`` [N] and ``y`` the
outputs (vehicle speed ``v_veh`` [m/s] first, then requested speeds [rad/s]).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import sympy as sp

from drivelines.errors import ParameterError, finite_number, suggest
from drivelines.model.symbols import parameter_symbol

#: Parameters that must be strictly positive (by name prefix); all others must be >= 0.
_POSITIVE_PREFIXES = ("i_", "r_", "gamma_", "k_", "beta", "m_")


def _check_value(name: str, value: object) -> float:
    x = finite_number(name, value)
    positive = name == "m" or name.startswith(_POSITIVE_PREFIXES)
    if positive and x <= 0:
        raise ParameterError(f"parameter '{name}': must be > 0, got {x:g}")
    if x < 0:
        raise ParameterError(f"parameter '{name}': must be >= 0, got {x:g}")
    return x


@dataclass(frozen=True)
class NumericModel:
    """The model evaluated at one parameter set (numpy arrays, SI units).

    Attributes
    ----------
    A, B, H, C, D : ndarray
        State-space matrices.
    parameters : dict
        Parameter name -> value used.
    speed_map : dict
        Block name -> row ``K`` with the block's speed ``w = K @ x[:n_speed]`` [rad/s].
    mass_matrix, damping_matrix, input_matrix, road_vector : ndarray
        Reduced inertia [kg·m²], damping [N·m·s/rad], input map and road map on the rigid
        degrees of freedom (before inverting the inertia).
    """

    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    A: np.ndarray
    B: np.ndarray
    H: np.ndarray
    C: np.ndarray
    D: np.ndarray
    parameters: dict[str, float]
    speed_map: dict[str, np.ndarray]
    mass_matrix: np.ndarray
    damping_matrix: np.ndarray
    input_matrix: np.ndarray
    road_vector: np.ndarray

    def speed_ratio(self, block: str, wheel_state: int = 0) -> float:
        """Speed of ``block`` per unit wheel speed in a one-degree-of-freedom model [-]."""
        if block not in self.speed_map:
            raise ParameterError(f"unknown block '{block}' ({suggest(block, self.speed_map)})")
        return float(self.speed_map[block][wheel_state])

    def discretize(self, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact zero-order hold at step ``dt_s`` [s]: ``(Ad, Bd, Hd)`` with
        ``x[k+1] = Ad x[k] + Bd u[k] + Hd l[k]`` (numpy; :meth:`DrivelineModel.discretize`
        gives the same as a ``control.StateSpace``)."""
        from drivelines.model.response import _zoh_step

        nu = self.B.shape[1]
        Ad, BHd = _zoh_step(self.A, np.hstack([self.B, self.H]), float(dt_s))
        return Ad, BHd[:, :nu], BHd[:, nu:]

    def derivative(self, x, u, road_force_n: float) -> np.ndarray:
        """``x' = A x + B u + H l`` for one state vector (units as the states)."""
        return self.A @ np.asarray(x, float) + self.B @ np.asarray(u, float) + self.H[:, 0] * float(
            road_force_n)


@dataclass(frozen=True)
class DrivelineModel:
    """A compiled driveline: immutable, symbolic, with numeric views.

    Build one with :meth:`drivelines.model.topology.Topology.compile`.
    """

    name: str
    mode: dict
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    disturbances: tuple[str, ...]
    outputs: tuple[str, ...]
    parameters: dict[str, float]
    A: sp.Matrix
    B: sp.Matrix
    H: sp.Matrix
    C: sp.Matrix
    D: sp.Matrix
    mass_matrix: sp.Matrix
    damping_matrix: sp.Matrix
    input_matrix: sp.Matrix
    road_vector: sp.Matrix
    speed_rows: dict[str, sp.Matrix]
    port_rows: dict[str, sp.Matrix] = field(repr=False)
    groups: dict[str, tuple[str, ...]]
    wheel: str
    #: Every wheel block in declaration order (``wheel`` is the first); set by the compiler.
    wheels: tuple[str, ...] = ()
    reduction: str | None = None
    #: Kinematic loops whose ratios agree at the defaults: (lhs, rhs, speed variable).
    loop_constraints: tuple = ()
    #: Spring columns ``K`` (d x n_twist) [N·m/rad] and twist map ``E`` (``theta' = E q``).
    stiffness_matrix: sp.Matrix | None = field(default=None, repr=False)
    twist_matrix: sp.Matrix | None = field(default=None, repr=False)
    #: The blocks' loads (:class:`drivelines.model.blocks.Load`) the matrices were assembled from.
    loads: tuple = field(default=(), repr=False)
    #: A reduced model's full form: ``speed_states``, ``rows`` (port rows), ``inputs`` before the
    #: reduction and the maps ``P``, ``V`` (``q_full = V q``, ``M = P M_full V``, ...).
    reduction_maps: dict | None = field(default=None, repr=False)

    def __post_init__(self):
        if not self.wheels:   # built by hand with only ``wheel``: the one wheel
            object.__setattr__(self, "wheels", (self.wheel,))

    # -- parameters --------------------------------------------------------------------------
    @cached_property
    def symbols(self) -> dict[str, sp.Symbol]:
        """Parameter name -> SymPy symbol (positive real)."""
        return {k: parameter_symbol(k) for k in self.parameters}

    def resolve_parameters(self, params: Mapping[str, object] | None = None) -> dict[str, float]:
        """Defaults overridden by ``params``; unknown names and bad values raise ParameterError."""
        out = dict(self.parameters)
        for name, value in (params or {}).items():
            if name not in out:
                raise ParameterError(f"unknown parameter '{name}' for model '{self.name}' "
                                     f"({suggest(name, out)})")
            out[name] = _check_value(name, value)
        if params and self.loop_constraints:
            subs = {self.symbols[k]: v for k, v in out.items()}
            for lhs, rhs, var in self.loop_constraints:
                a, b = float(lhs.subs(subs)), float(rhs.subs(subs))
                if not math.isclose(a, b, rel_tol=1e-9):
                    raise ParameterError(
                        f"parameters break a kinematic loop: the speed ratio of '{var}' would "
                        f"be {sp.sstr(lhs)} = {a:g} along one path and {sp.sstr(rhs)} = {b:g} "
                        "along the other; change both ratios together")
        return out

    # -- numeric -----------------------------------------------------------------------------
    @cached_property
    def _lambdified(self):
        syms = list(self.symbols.values())
        n_speed = self.mass_matrix.shape[0]
        speed = sp.Matrix.vstack(*[self.speed_rows[b] for b in self.speed_rows]) \
            if self.speed_rows else sp.zeros(0, n_speed)
        mats = [self.A, self.B, self.H, self.C, self.D, self.mass_matrix, self.damping_matrix,
                self.input_matrix, self.road_vector, speed]
        return sp.lambdify(syms, mats, modules="numpy", cse=True)

    def numeric(self, params: Mapping[str, object] | None = None) -> NumericModel:
        """Evaluate the model at a parameter set (defaults for anything not given).

        Parameters
        ----------
        params : mapping, optional
            Parameter name -> value in SI units.

        Returns
        -------
        NumericModel
        """
        values = self.resolve_parameters(params)
        try:
            with np.errstate(divide="raise", invalid="raise"):
                arrays = self._lambdified(*values.values())
        except (ZeroDivisionError, FloatingPointError):
            raise ParameterError(f"model '{self.name}': these parameters leave a degree of "
                                 "freedom without inertia (the reduced inertia matrix is "
                                 "singular); give its blocks an inertia J > 0") from None
        if not all(np.all(np.isfinite(np.asarray(a, dtype=float))) for a in arrays):
            raise ParameterError(f"model '{self.name}': these parameters give non-finite "
                                 "matrices (a degree of freedom without inertia?)")
        shapes = [m.shape for m in (self.A, self.B, self.H, self.C, self.D, self.mass_matrix,
                                    self.damping_matrix, self.input_matrix, self.road_vector)]
        mats = [np.array(a, dtype=float).reshape(s)
                for a, s in zip(arrays[:9], shapes, strict=True)]
        n_speed = self.mass_matrix.shape[0]
        speed = np.array(arrays[9], dtype=float).reshape(len(self.speed_rows), n_speed)
        speed_map = {b: speed[k] for k, b in enumerate(self.speed_rows)}
        A, B, H, C, D = mats[:5]
        return NumericModel(self.states, self.inputs, self.outputs, A, B, H, C, D,
                            parameters=values, speed_map=speed_map, mass_matrix=mats[5],
                            damping_matrix=mats[6], input_matrix=mats[7], road_vector=mats[8])

    # -- CasADi ------------------------------------------------------------------------------
    def casadi_functions(self):
        """CasADi Functions of the model.

        Returns
        -------
        dict
            ``"matrices"``: ``(p) -> (A, B, H, C, D)`` with ``p`` the parameter vector in the
            order of :attr:`parameters`; ``"dynamics"``: ``(x, u, l, p) -> (xdot, y)``.
        """
        import casadi as ca

        names = list(self.parameters)
        p = ca.SX.sym("p", len(names))
        env = {self.symbols[n]: p[k] for k, n in enumerate(names)}

        def to_sx(M: sp.Matrix):
            out = ca.SX.zeros(*M.shape)
            for i in range(M.shape[0]):
                for j in range(M.shape[1]):
                    if M[i, j] != 0:
                        f = sp.lambdify(list(env), M[i, j], modules="math")
                        out[i, j] = f(*env.values())
            return out

        A, B, H, C, D = (to_sx(M) for M in (self.A, self.B, self.H, self.C, self.D))
        x = ca.SX.sym("x", len(self.states))
        u = ca.SX.sym("u", len(self.inputs))
        l_ = ca.SX.sym("l", 1)
        xdot = ca.mtimes(A, x) + ca.mtimes(B, u) + ca.mtimes(H, l_)
        y = ca.mtimes(C, x) + ca.mtimes(D, u)
        return {
            "matrices": ca.Function("matrices", [p], [A, B, H, C, D], ["p"],
                                    ["A", "B", "H", "C", "D"]),
            "dynamics": ca.Function("dynamics", [x, u, l_, p], [xdot, y],
                                    ["x", "u", "l", "p"], ["xdot", "y"]),
        }

    def to_fmu(self, path, params: Mapping[str, object] | None = None, **options):
        """Write the model as an FMI 3.0 Model Exchange FMU (see :mod:`drivelines.model.fmu`).

        Parameters
        ----------
        path : str or path-like
            Target ``*.fmu`` (written atomically).
        params : mapping, optional
            Start values of the tunable FMU parameters [SI]; defaults: :attr:`parameters`.
        **options
            ``compiler`` (C compiler, default ``$CC`` or ``cc``), ``fmi_include`` (directory
            with ``fmi3Functions.h``, default FMPy's copy).

        Returns
        -------
        drivelines.model.fmu.FmuExport
            Path, size [B], export time [s] and the FMU's variable names.
        """
        from drivelines.model.fmu import export_fmu

        return export_fmu(self, path, params, **options)

    # -- python-control ----------------------------------------------------------------------
    def to_control(self, params: Mapping[str, object] | None = None):
        """A ``control.StateSpace`` with inputs ``u`` then the road load ``F_road`` [N].

        Signals are named after :attr:`states`, :attr:`inputs` (+ ``F_road``) and
        :attr:`outputs`.
        """
        import control

        nm = self.numeric(params)
        B = np.hstack([nm.B, nm.H])
        D = np.hstack([nm.D, np.zeros((nm.C.shape[0], 1))])
        return control.ss(nm.A, B, nm.C, D, states=list(self.states),
                          inputs=list(self.inputs) + ["F_road"], outputs=list(self.outputs),
                          name=self.name)

    def discretize(self, dt_s: float, params: Mapping[str, object] | None = None):
        """Zero-order-hold discretisation at step ``dt_s`` [s] (discrete ``control.StateSpace``)."""
        if not (isinstance(dt_s, (int, float)) and dt_s > 0 and math.isfinite(dt_s)):
            raise ParameterError(f"discretize: dt_s must be > 0, got {dt_s!r}")
        return self.to_control(params).sample(float(dt_s), method="zoh")

    # -- modes and time response -------------------------------------------------------------
    def modal(self, params: Mapping[str, object] | None = None):
        """Natural frequencies, damping ratios and mode shapes at a parameter set.

        See :func:`~drivelines.model.modal.modal_analysis`; iterating the result gives the
        oscillatory modes (lowest first), ``.real_modes`` the rigid-body / overdamped /
        integrator modes.
        """
        from drivelines.model.modal import modal_analysis

        return modal_analysis(self, params)

    def simulate(self, t, u=None, l=None, x0=None, params: Mapping[str, object] | None = None,
                 *, method: str = "zoh", rtol: float = 1e-10, atol: float = 1e-12):
        """Time response to mover torques ``u`` [N·m] and road force ``l`` [N] over ``t`` [s].

        See :func:`drivelines.model.response.simulate` (exact zero-order hold by default, or
        ``method="ode"``); returns a :class:`drivelines.model.response.Response`.
        """
        from drivelines.model.response import simulate

        return simulate(self, t, u, l, x0, params, method=method, rtol=rtol, atol=atol)

    # -- reports -----------------------------------------------------------------------------
    def symbolic_strings(self) -> dict[str, list[list[str]]]:
        """A, B, H, C as nested lists of SymPy-parsable strings in the parameter names."""
        return {k: [[sp.sstr(e) for e in M.row(i)] for i in range(M.shape[0])]
                for k, M in (("A", self.A), ("B", self.B), ("H", self.H), ("C", self.C))}

    def equations(self, expanded: bool = False) -> list[str]:
        """Readable equations, one per line.

        Parameters
        ----------
        expanded : bool
            False (default): the structured form ``M q' = -D q - K theta + G u + h l``,
            ``theta' = E q``, ``y = C x`` in named speed ratios and reflected inertias
            (:mod:`drivelines.model.equations`). True: ``d/dt x_i = ...`` with A, B, H
            multiplied out.
        """
        if not expanded:
            return self.structured_equations().lines()
        lines = []
        x = [sp.Symbol(s) for s in self.states]
        u = [sp.Symbol(s) for s in self.inputs]
        rhs = self.A * sp.Matrix(x) + self.B * sp.Matrix(u) + self.H * sp.Matrix(
            [sp.Symbol("F_road")]) if x else sp.zeros(0, 1)
        for k, s in enumerate(self.states):
            lines.append(f"d/dt {s} = {sp.sstr(sp.collect(sp.expand(rhs[k]), x + u))}")
        y = self.C * sp.Matrix(x) if x else sp.zeros(0, 1)
        for k, o in enumerate(self.outputs):
            lines.append(f"{o} = {sp.sstr(y[k])}")
        return lines

    def structured_equations(self):
        """The structured form (:class:`drivelines.model.equations.StructuredEquations`), cached."""
        return self._structured

    @cached_property
    def _structured(self):
        from drivelines.model.equations import structured_equations

        return structured_equations(self)

    def latex(self) -> str:
        """The structured equations as a LaTeX fragment (``align`` environments, amsmath)."""
        return self.structured_equations().latex()

    def speed_of(self, block: str) -> sp.Expr:
        """Speed of a block's output shaft as a linear expression in the speed states [rad/s]."""
        if block not in self.speed_rows:
            raise ParameterError(f"unknown block '{block}' ({suggest(block, self.speed_rows)})")
        row = self.speed_rows[block]
        return sum((row[k] * sp.Symbol(self.states[k]) for k in range(row.shape[1])),
                   sp.Integer(0))


__all__ = [
    "NumericModel",
    "DrivelineModel",
]
