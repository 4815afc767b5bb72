"""Linear MPC as one condensed dense QP, solved each step by a CasADi conic solver.

Decision ``z = [dU; s]``: the input moves ``du_0 .. du_{N-1}`` (``u_k = u_prev + sum du``,
thesis Eq. 3.9) and one slack per soft-bounded output, shared over the horizon. With the
parameter vector ``p = [x0; u_prev; l; ref]`` every predicted quantity is affine in ``(z, p)``,
so the QP (thesis Eq. 3.7-3.8 with the typo fixed: ``min 1/2 z'Hz + f'z``, ``A z <= b``)

    min 1/2 z' H z + (G p)' z   s.t.  La p + la <= Ac z <= Ua p + ua,   lbz <= z <= ubz

has constant ``H``, ``Ac`` built once; per step only the vectors ``G p`` and the row bounds
change. Stage cost over ``k = 1..N``: output tracking ``|y_k - ref|_Q``, output rates
``|(y_k - y_{k-1}) / dt|_S`` (jerk = rate of the acceleration), ``|du_k|_R``; terminal cost
``|xa_N - xa_s|_P`` with ``P`` from the discrete Riccati equation of the same stage cost on the
augmented state ``xa = [x; u]`` and ``xa_s`` the quasi-steady target of ``(l, ref)`` (the rigid
drift direction projected out). Soft bounds ``lo - s <= y_k <= hi + s`` cost
``rho_1 s + rho_2 s^2``, so the QP is feasible whenever the hard input and rate bounds are.
See docs/mpc.md.
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import math
import os
import sys
import time
from collections.abc import Mapping, Sequence

import numpy as np

from drivelines.errors import ParameterError, suggest
from ems.mpc.checks import check_bounds, check_horizon, check_weight
from ems.mpc.model import DiscreteModel

__all__ = ["SOLVERS", "LinearMPC"]

#: conic plugins accepted, with the options that make them quiet and error-free on failure
SOLVERS: dict[str, dict] = {
    "qpoases": {"printLevel": "none", "sparse": False, "error_on_fail": False},
    "daqp": {"error_on_fail": False},
    "hpipm": {"error_on_fail": False, "hpipm": {"iter_max": 100, "warm_start": 1}},
    "osqp": {
        "error_on_fail": False,
        "warm_start_primal": True,
        "osqp": {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 20000},
    },
}
DEFAULT_SOLVER = "daqp"


def _affine_predictions(m: DiscreteModel, N: int, n_ref: int):
    """``X_k = Xz[k] z + Xp[k] p`` and ``U_k`` likewise, for k = 0..N (dU part of z only)."""
    nx, nu = m.nx, m.nu
    n_du, n_p = N * nu, nx + nu + 1 + n_ref
    Xz = [np.zeros((nx, n_du))]
    Xp = [np.hstack([np.eye(nx), np.zeros((nx, n_p - nx))])]
    Uz, Up = [], []
    up = np.zeros((nu, n_p))
    up[:, nx : nx + nu] = np.eye(nu)
    lp = np.zeros((nx, n_p))
    lp[:, nx + nu] = m.Ed
    for k in range(N):
        uz = np.zeros((nu, n_du))
        for j in range(k + 1):
            uz[:, j * nu : (j + 1) * nu] = np.eye(nu)
        Uz.append(uz)
        Up.append(up)
        Xz.append(m.Ad @ Xz[k] + m.Bd @ uz)
        Xp.append(m.Ad @ Xp[k] + m.Bd @ up + lp)
    return Xz, Xp, Uz, Up


@contextlib.contextmanager
def _quiet_c_stdout(active: bool):
    """Silence standard output while ``active``: Python's and the process' file descriptor 1
    (a solver's banner must not end up in a ``--json`` on standard output)."""
    if not active:
        yield
        return
    sys.stdout.flush()
    saved, null = os.dup(1), os.open(os.devnull, os.O_WRONLY)
    libc = ctypes.CDLL(None)
    libc.fflush(None)  # what C stdio holds goes out first
    try:
        os.dup2(null, 1)
        # CasADi routes C++ output through Python's sys.stdout: swallow that too
        with contextlib.redirect_stdout(io.StringIO()):
            yield
    finally:
        libc.fflush(None)  # what is still in C stdio's buffer goes to the null device
        os.dup2(saved, 1)
        os.close(saved)
        os.close(null)


def _sqrt_psd(name: str, W: np.ndarray) -> np.ndarray:
    """``L`` with ``L' L = W`` for a symmetric PSD weight (eigen-decomposition)."""
    w, V = np.linalg.eigh(W)
    return (V * np.sqrt(np.clip(w, 0.0, None))).T


class LinearMPC:
    """Linear MPC on a :class:`~ems.mpc.model.DiscreteModel` (condensed dense QP, CasADi conic).

    Parameters
    ----------
    model : DiscreteModel
    horizon : int
        Prediction horizon N [steps], 1 <= N <= ``max_horizon``.
    track : mapping
        Output name -> weight (a scalar >= 0) on ``(y - ref)^2``; the refs are given per step,
        in this order.
    rate_weights : mapping, optional
        Output name -> weight on ``((y_k - y_{k-1}) / dt)^2`` [per (unit/s)^2].
    du_weight : float or (nu, nu) array
        Weight on ``du^2`` [1/(N·m)^2]; a matrix must be symmetric PSD.
    u_bounds : (lo, hi)
        Hard input bounds [N·m], arrays of ``nu`` or scalars.
    du_max : float or array
        Hard rate bound per step [N·m/step] (``torque_rate_nm_s * dt``); ``inf`` for none.
    soft : sequence of (output, lo, hi)
        Soft output bounds (``-inf``/``inf`` allowed on one side).
    soft_rate : sequence of (output, lo, hi)
        Soft bounds on output rates ``(y_k - y_{k-1}) / dt`` [unit/s] (a jerk limit on
        ``a_veh``).
    rate_substeps : int
        Points per sample at which the soft rate bounds hold (1: the samples only).
    soft_penalty : (linear, quadratic)
        Slack cost ``rho_1 s + rho_2 s^2`` (>= 0, and not both 0).
    terminal : bool
        Riccati terminal cost (``solve_discrete_are``) if True.
    solver : str
        Conic plugin, one of :data:`SOLVERS`.
    max_horizon : int
        Largest horizon accepted (dense QP budget).
    """

    def __init__(
        self,
        model: DiscreteModel,
        horizon: int,
        track: Mapping[str, float],
        *,
        rate_weights: Mapping[str, float] | None = None,
        du_weight=1e-6,
        u_bounds=(-np.inf, np.inf),
        du_max=np.inf,
        soft: Sequence[tuple[str, float, float]] = (),
        soft_rate: Sequence[tuple[str, float, float]] = (),
        rate_substeps: int = 1,
        soft_penalty: tuple[float, float] = (1e3, 1e5),
        terminal: bool = True,
        solver: str = DEFAULT_SOLVER,
        max_horizon: int = 200,
    ):
        nu = model.nu
        self.model, self.N = model, check_horizon(horizon, max_horizon)
        if solver not in SOLVERS:
            raise ParameterError(
                f"solver: unknown conic solver '{solver}' ({suggest(solver, SOLVERS)})"
            )
        self.solver = solver
        self.track = {n: check_weight(f"track[{n}]", w) for n, w in dict(track).items()}
        self.rate_weights = {
            n: check_weight(f"rate_weights[{n}]", w) for n, w in dict(rate_weights or {}).items()
        }
        for n in (*self.track, *self.rate_weights):
            model.output(n)
        R = check_weight("du_weight", du_weight)
        self.R = R * np.eye(nu) if np.ndim(R) == 0 else R
        if self.R.shape != (nu, nu):
            raise ParameterError(f"du_weight: a scalar or a {nu}x{nu} matrix, got {self.R.shape}")
        self.u_lo, self.u_hi = check_bounds("u_bounds", u_bounds[0], u_bounds[1], size=nu)
        _, self.du_max = check_bounds("du_max", -np.asarray(du_max, float), du_max, size=nu)
        if np.any(self.du_max <= 0):
            raise ParameterError(f"du_max: must be > 0 N·m per step, got {self.du_max}")
        self._du1, self._lo1, self._hi1 = (
            float(self.du_max[0]),
            float(self.u_lo[0]),
            float(self.u_hi[0]),
        )
        self.soft: list[tuple[str, float, float, bool]] = []
        for kind, items in (("soft", soft), ("soft_rate", soft_rate)):
            for name, lo, hi in items:
                model.output(name)
                lo_, hi_ = check_bounds(f"{kind}[{name}]", lo, hi, size=1)
                self.soft.append((name, float(lo_[0]), float(hi_[0]), kind == "soft_rate"))
        self.rate_substeps = check_horizon(rate_substeps, 50, "rate_substeps")
        self.rho = tuple(check_weight(f"soft_penalty[{i}]", v) for i, v in enumerate(soft_penalty))
        if self.rho[0] + self.rho[1] <= 0:
            raise ParameterError("soft_penalty: at least one of (linear, quadratic) must be > 0")
        self.terminal = bool(terminal)
        self.n_ref = len(self.track)
        self.nx, self.nu = model.nx, nu
        self.np = self.nx + nu + 1 + self.n_ref
        self.n_du, self.n_s = self.N * nu, len(self.soft)
        self.nz = self.n_du + self.n_s
        with _quiet_c_stdout(solver == "qpoases"):  # qpOASES prints its banner on C stdout
            self._build()
            self._eval()  # the first call allocates the solver's memory: not timed
        self.fallbacks = 0
        self.codegen = None  # the CompileResult of :meth:`compile_qp`, when called
        self.solve_times_s: list[float] = []
        self.record = False  # keep every (p, z0) solved, for :meth:`retime`
        self.recorded: list[tuple[np.ndarray, np.ndarray]] = []
        self.reset()

    # -- construction ----------------------------------------------------------------------
    def _residuals(self):
        """Stacked cost residuals ``r = Wz z + Wp p`` (cost ``|r|^2``) and the output maps."""
        m, N, nu = self.model, self.N, self.nu
        Xz, Xp, Uz, Up = _affine_predictions(m, N, self.n_ref)
        n_p = self.np
        self._pred = (Xz, Xp, Uz, Up)
        Wz, Wp = [], []

        def y_of(name, k):  # y_k = Cy x_k + Dy u_{k-1} + Fy l (u_prev for k = 0)
            c, d, f = m.output(name)
            lp = np.zeros(n_p)
            lp[self.nx + nu] = f
            uz = Uz[k - 1] if k > 0 else np.zeros((nu, self.n_du))
            upp = Up[k - 1] if k > 0 else Up[0]
            return c @ Xz[k] + d @ uz, c @ Xp[k] + d @ upp + lp

        for i, (name, w) in enumerate(self.track.items()):
            ref = np.zeros(n_p)
            ref[self.nx + nu + 1 + i] = 1.0
            for k in range(1, N + 1):
                yz, yp = y_of(name, k)
                Wz.append(np.sqrt(w) * yz), Wp.append(np.sqrt(w) * (yp - ref))
        for name, w in self.rate_weights.items():
            prev = y_of(name, 0)
            for k in range(1, N + 1):
                cur = y_of(name, k)
                s = np.sqrt(w) / m.dt_s
                Wz.append(s * (cur[0] - prev[0])), Wp.append(s * (cur[1] - prev[1]))
                prev = cur
        Lr = _sqrt_psd("du_weight", self.R)
        for k in range(N):
            e = np.zeros((nu, self.n_du))
            e[:, k * nu : (k + 1) * nu] = Lr
            Wz.extend(e), Wp.extend(np.zeros((nu, n_p)))
        if self.terminal:
            L, Ms, proj = self._terminal()
            xz = np.vstack([Xz[N], Uz[N - 1]])
            xp = np.vstack([Xp[N], Up[N - 1]]) - Ms
            Wz.extend(L @ proj @ xz), Wp.extend(L @ proj @ xp)
        Wz = np.array(Wz).reshape(-1, self.n_du)
        Wp = np.array(Wp).reshape(-1, n_p)
        return Wz, Wp, y_of

    def _terminal(self):
        """``(L, Ms, proj)``: ``P = L'L`` (DARE), target ``xa_s = Ms p``, drift projector."""
        from scipy.linalg import solve_discrete_are

        m, nx, nu = self.model, self.nx, self.nu
        Aa = np.block([[m.Ad, m.Bd], [np.zeros((nu, nx)), np.eye(nu)]])
        Ba = np.vstack([m.Bd, np.eye(nu)])
        Mx, Mu = [], []  # stage residual rows in (xa, du)
        for name, w in self.track.items():
            c, d, _ = m.output(name)
            Mx.append(np.sqrt(w) * np.concatenate([c @ m.Ad, c @ m.Bd + d]))
            Mu.append(np.sqrt(w) * (c @ m.Bd + d))
        for name, w in self.rate_weights.items():
            c, d, _ = m.output(name)
            s = np.sqrt(w) / m.dt_s
            Mx.append(s * np.concatenate([c @ (m.Ad - np.eye(nx)), c @ m.Bd]))
            Mu.append(s * (c @ m.Bd + d))
        Mx, Mu = np.array(Mx).reshape(-1, nx + nu), np.array(Mu).reshape(-1, nu)
        Q = Mx.T @ Mx + 1e-9 * np.eye(nx + nu)
        P = solve_discrete_are(Aa, Ba, Q, Mu.T @ Mu + self.R + 1e-12 * np.eye(nu), s=Mx.T @ Mu)
        L = _sqrt_psd("P", 0.5 * (P + P.T))
        # quasi-steady target: (Ad - I) x + Bd u + Ed l = alpha v, tracked outputs at their refs
        ev, V = np.linalg.eig(m.Ad)
        v = np.real(V[:, np.argmin(np.abs(ev - 1.0))])
        C, D, F = m.output_matrix(list(self.track))
        sq = np.sqrt(np.array(list(self.track.values()), float))
        lhs = np.block(
            [
                [1e3 * (m.Ad - np.eye(nx)), 1e3 * m.Bd, -1e3 * v[:, None]],
                [sq[:, None] * C, sq[:, None] * D, np.zeros((len(sq), 1))],
            ]
        )
        rhs = np.zeros((lhs.shape[0], self.np))
        rhs[:nx, nx + nu] = -1e3 * m.Ed
        rhs[nx:, nx + nu] = -sq * F
        rhs[nx:, nx + nu + 1 :] = np.diag(sq)
        Ms = (np.linalg.pinv(lhs) @ rhs)[: nx + nu]
        va = np.concatenate([v, np.zeros(nu)])
        proj = np.eye(nx + nu) - np.outer(va, va) / (va @ va)
        return L, Ms, proj

    def _soft_values(self, name: str, rate: bool, y_of):
        """The affine maps ``(yz, yp)`` a soft bound applies to: the output at k = 1..N, or its
        rate between samples, or between ``rate_substeps`` points inside each sample (exact
        ZOH from x_k with u_k held: the jerk between the samples is bounded too)."""
        m, N, dt = self.model, self.N, self.model.dt_s
        if not rate:
            return [y_of(name, k) for k in range(1, N + 1)]
        if self.rate_substeps == 1:
            out = []
            for k in range(1, N + 1):
                (yz, yp), (pz, pp) = y_of(name, k), y_of(name, k - 1)
                out.append(((yz - pz) / dt, (yp - pp) / dt))
            return out
        from drivelines.model.numeric_form import zoh_step

        Xz, Xp, Uz, Up = self._pred
        c, d, f = m.output(name)
        lp = np.zeros(self.np)
        lp[self.nx + self.nu] = 1.0
        n, h = self.rate_substeps, dt / self.rate_substeps
        sub = [zoh_step(m.A, np.column_stack([m.B, m.H]), j * h) for j in range(n + 1)]
        out = []
        for k in range(N):
            pts = []
            for As, BHs in sub:  # y at t_k + j h: C (As x_k + Bs u_k + Hs l) + D u_k + F l
                bs, hs = BHs[:, : self.nu], BHs[:, self.nu]
                yz = c @ (As @ Xz[k] + bs @ Uz[k]) + d @ Uz[k]
                yp = c @ (As @ Xp[k] + bs @ Up[k]) + (c @ hs) * lp + d @ Up[k] + f * lp
                pts.append((yz, yp))
            out.extend(((b[0] - a[0]) / h, (b[1] - a[1]) / h) for a, b in zip(pts, pts[1:]))
        return out

    def _build(self) -> None:
        """The constant ``H``, ``Ac``, the affine vector maps and the CasADi solver Function."""
        import casadi as ca

        N, nu, n_du, n_s, n_p = self.N, self.nu, self.n_du, self.n_s, self.np
        Wz, Wp, y_of = self._residuals()
        H = np.zeros((self.nz, self.nz))
        H[:n_du, :n_du] = 2.0 * Wz.T @ Wz
        H[n_du:, n_du:] = 2.0 * self.rho[1] * np.eye(n_s)
        self.H = 0.5 * (H + H.T)
        self.G = np.zeros((self.nz, n_p))
        self.G[:n_du] = 2.0 * Wz.T @ Wp
        self.g0 = np.concatenate([np.zeros(n_du), self.rho[0] * np.ones(n_s)])
        # rows r z with  La p + la <= r z <= Ua p + ua
        rows: list[tuple[np.ndarray, np.ndarray, float, np.ndarray, float]] = []
        _, _, Uz, Up = self._pred
        zero_p = np.zeros(n_p)
        for k in range(N):  # hard input bounds on u_k = u_prev + sum du
            for j in range(nu):
                r = np.concatenate([Uz[k][j], np.zeros(n_s)])
                rows.append((r, -Up[k][j], float(self.u_lo[j]), -Up[k][j], float(self.u_hi[j])))
        for i, (name, lo, hi, rate) in enumerate(self.soft):
            e = np.zeros(n_s)
            e[i] = 1.0
            for yz, yp in self._soft_values(name, rate, y_of):  # y + s >= lo,  y - s <= hi
                rows.append((np.concatenate([yz, e]), -yp, lo, zero_p, np.inf))
                rows.append((np.concatenate([yz, -e]), zero_p, -np.inf, -yp, hi))
        self.Ac = np.array([r[0] for r in rows])
        self.La, self.la = np.array([r[1] for r in rows]), np.array([r[2] for r in rows])
        self.Ua, self.ua = np.array([r[3] for r in rows]), np.array([r[4] for r in rows])
        self.lbz = np.concatenate([np.tile(-self.du_max, N), np.zeros(n_s)])
        self.ubz = np.concatenate([np.tile(self.du_max, N), np.full(n_s, np.inf)])
        opts = dict(SOLVERS[self.solver])
        if self.solver == "hpipm":  # a dense QP as a one-stage OCP (all decisions are "inputs")
            na = self.Ac.shape[0]
            opts.update(N=1, nx=[0, 0], nu=[self.nz, 0], ng=[na, 0])
        qp = {"h": ca.DM(self.H).sparsity(), "a": ca.DM(self.Ac).sparsity()}
        self.conic = ca.conic("mpc_conic", self.solver, qp, opts)
        p, z0 = ca.MX.sym("p", n_p), ca.MX.sym("z0", self.nz)
        big = (
            1e20  # plugins take +-inf as "no bound" differently; a large finite value works for all
        )
        lba = ca.fmax(
            ca.mtimes(ca.DM(self.La), p) + ca.DM(np.nan_to_num(self.la, neginf=-big)), -big
        )
        uba = ca.fmin(ca.mtimes(ca.DM(self.Ua), p) + ca.DM(np.nan_to_num(self.ua, posinf=big)), big)
        sol = self.conic(
            h=ca.DM(self.H), g=ca.mtimes(ca.DM(self.G), p) + ca.DM(self.g0), a=ca.DM(self.Ac),
            lba=lba, uba=uba, lbx=ca.DM(self.lbz), ubx=ca.DM(np.minimum(self.ubz, big)), x0=z0,
        )  # fmt: skip
        self.qp_function = ca.Function(
            "mpc_qp", [p, z0], [sol["x"], sol["cost"]], ["p", "z0"], ["z", "cost"]
        )
        lba_fin, uba_fin = np.nan_to_num(self.la, neginf=-big), np.nan_to_num(self.ua, posinf=big)
        # feasibility check of a returned z in one product: [Ac; I] z against affine bounds in p
        self._M = np.vstack([self.Ac, np.eye(self.nz)])
        self._Lo = np.vstack([self.La, np.zeros((self.nz, n_p))])
        self._Hi = np.vstack([self.Ua, np.zeros((self.nz, n_p))])
        self._lo0 = np.concatenate([lba_fin, self.lbz])
        self._hi0 = np.concatenate([uba_fin, np.minimum(self.ubz, big)])
        # low-overhead calls: the Function evaluated on pre-allocated numpy memory
        self._p_buf, self._z0_buf = np.zeros(n_p), np.zeros(self.nz)
        self._z_out, self._cost_out = np.zeros(self.nz), np.zeros(1)
        self._bind(self.qp_function)

    def _bind(self, fn) -> None:
        self._buffer, self._eval = fn.buffer()
        # (the stubs want a size too; the wrapper takes it from the buffer)
        self._buffer.set_arg(0, memoryview(self._p_buf))  # type: ignore[arg-type]
        self._buffer.set_arg(1, memoryview(self._z0_buf))  # type: ignore[arg-type]
        self._buffer.set_res(0, memoryview(self._z_out))  # type: ignore[arg-type]
        self._buffer.set_res(1, memoryview(self._cost_out))  # type: ignore[arg-type]

    def use_qp_function(self, fn) -> None:
        """Solve with another Function of :attr:`qp_function`'s signature (``(p, z0) -> (z,
        cost)``, e.g. its generated and compiled code, :mod:`ems.mpc.codegen`)."""
        n_io = (fn.n_in(), fn.n_out())
        shapes = (
            [(fn.numel_in(0), fn.numel_in(1)), (fn.numel_out(0), fn.numel_out(1))]
            if n_io == (2, 2)
            else None
        )
        if shapes != [(self.np, self.nz), (self.nz, 1)]:
            raise ParameterError(
                f"use_qp_function: expected (p[{self.np}], z0[{self.nz}]) -> (z[{self.nz}], "
                f"cost[1]), got {n_io[0]} inputs, {n_io[1]} outputs, sizes {shapes}"
            )
        self.qp_function = fn
        self._bind(fn)

    def compile_qp(self):
        """Generate, compile (cached) and use C code of :attr:`qp_function`
        (:func:`ems.mpc.codegen.compile_function`, checked at a sample parameter); when the
        solver's code cannot be generated or compiled, keep the Function, with one note.

        Returns
        -------
        ems.mpc.codegen.CompileResult
            Also kept as :attr:`codegen`.
        """
        from ems.mpc.codegen import compile_function

        p = np.zeros(self.np)
        p[self.nx : self.nx + self.nu] = 0.5 * (
            np.clip(self.u_lo, -1e3, 0) + np.clip(self.u_hi, 0, 1e3)
        )
        res = compile_function(self.qp_function, "mpc_qp", check=[p, np.zeros(self.nz)])
        if res.compiled:
            self.use_qp_function(res.function)
        self.codegen = res
        return res

    # -- per step --------------------------------------------------------------------------
    def qp_matrices(self) -> dict[str, np.ndarray]:
        """The constant QP data ``H, A, lbz, ubz`` (numpy) for an external solver."""
        return {"H": self.H, "A": self.Ac, "lbz": self.lbz, "ubz": self.ubz}

    def qp_vectors(self, p) -> dict[str, np.ndarray]:
        """The per-step QP vectors ``g, lba, uba`` at parameter ``p`` (numpy)."""
        p = np.asarray(p, float)
        return {
            "g": self.G @ p + self.g0,
            "lba": self.La @ p + self.la,
            "uba": self.Ua @ p + self.ua,
        }

    def parameter(self, x0, u_prev, road_n, ref) -> np.ndarray:
        """``p = [x0; u_prev; l; ref]`` checked for shape and finiteness."""
        p = np.concatenate(
            [np.ravel(x0), np.ravel(u_prev), np.atleast_1d(road_n).ravel(), np.ravel(ref)]
        ).astype(float)
        if p.shape != (self.np,):
            raise ParameterError(
                f"parameter: expected {self.nx} states, {self.nu} inputs, 1 road force and "
                f"{self.n_ref} refs ({self.np} values), got {p.size}"
            )
        if not np.all(np.isfinite(p)):
            raise ParameterError(f"parameter: non-finite value in [x0, u_prev, l, ref] = {p}")
        return p

    def reset(self) -> None:
        """Forget the previous plan (warm start from zero)."""
        self._z = np.zeros(self.nz)
        self._have_plan = False

    def _feasible(self, z: np.ndarray, p: np.ndarray, tol: float = 1e-5) -> bool:
        """``z`` finite and within every row and simple bound at ``p`` (relative ``tol``)."""
        if not np.all(np.isfinite(z)):
            return False
        mz = self._M @ z
        slack = tol * (1.0 + np.abs(mz))
        return bool(
            np.all(mz >= self._Lo @ p + self._lo0 - slack)
            and np.all(mz <= self._Hi @ p + self._hi0 + slack)
        )

    def solve(self, p: np.ndarray) -> tuple[np.ndarray, bool]:
        """One QP at ``p`` warm-started from the shifted plan: ``(z, ok)``; the call of the
        solver Function (on pre-allocated memory) is timed into :attr:`solve_times_s`."""
        self._p_buf[:] = p
        self._z0_buf[:] = self._z
        if self.record:
            self.recorded.append((self._p_buf.copy(), self._z0_buf.copy()))
        t0 = time.perf_counter()
        self._eval()
        self.solve_times_s.append(time.perf_counter() - t0)
        z = self._z_out.copy()
        return z, self._feasible(z, p)

    def retime(self, repeats: int = 5) -> np.ndarray:
        """Solve the recorded QPs again, in their order, ``repeats`` times: each one's fastest
        time [s].

        On a shared machine a step's wall-clock time includes the time the process was not
        running; the minimum over repeated passes is the cost without preemption. Passes keep
        the order of the run, so a solver that hot-starts from its previous QP (qpOASES) sees
        the same sequence as in the loop.
        """
        out = np.full(len(self.recorded), np.inf)
        for _ in range(repeats):
            for i, (p, z0) in enumerate(self.recorded):
                self._p_buf[:], self._z0_buf[:] = p, z0
                t0 = time.perf_counter()
                self._eval()
                out[i] = min(out[i], time.perf_counter() - t0)
        return out

    def step(self, x0, u_prev, road_n, ref) -> np.ndarray:
        """The first control of the optimal plan at state ``x0``, previous input ``u_prev``
        [N·m], road force ``l`` [N] and refs ``ref``; never NaN.

        A failed or infeasible solve falls back to the shifted previous plan (or holds
        ``u_prev`` when there is none), clipped to the input and rate bounds, and counts one
        :attr:`fallbacks`.
        """
        p = self.parameter(x0, u_prev, road_n, ref)
        z, ok = self.solve(p)
        nu, n_du, plan = self.nu, self.n_du, self._z
        if ok:
            du = z[:nu]
            self._have_plan = True
        else:
            self.fallbacks += 1
            du = plan[:nu].copy() if self._have_plan else np.zeros(nu)
            z = plan.copy()
        # the shifted plan (last move 0, slacks kept), in place: the next warm start
        plan[: n_du - nu] = z[nu:n_du]
        plan[n_du - nu : n_du] = 0.0
        plan[n_du:] = z[n_du:]
        u0 = p[self.nx : self.nx + nu]
        if nu == 1:  # plain floats: a few microseconds less per step than 1-element arrays
            d = float(du[0]) if math.isfinite(du[0]) else 0.0
            d = min(max(d, -self._du1), self._du1)
            return np.array([min(max(float(u0[0]) + d, self._lo1), self._hi1)])
        du = np.clip(np.nan_to_num(du), -self.du_max, self.du_max)
        return np.clip(u0 + du, self.u_lo, self.u_hi)
