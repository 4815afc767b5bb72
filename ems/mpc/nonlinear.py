"""Nonlinear MPC with ipopt (CasADi ``nlpsol``): the linear MPC's problem with a nonlinear road load.

The prediction is the same exact ZOH of the linear driveline, but the road force over step k
is ``l + F_road(v_k)``: the coast-down law ``a + b v + c v^2`` of the predicted vehicle speed
``v_k`` (held over the step) plus the parameter ``l`` (a residual force, e.g. grade or the
Kalman filter's estimate of what the law misses). Without a road law the problem is exactly
the QP of :class:`~ems.mpc.linear.LinearMPC` (same weights, soft bounds, terminal cost and
target), solved by ipopt instead: the test that both give the same first control is the check
that the two transcriptions agree. Decision ``z = [dU; s]`` by single shooting (the states are
eliminated symbolically, SX).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from drivelines.errors import ParameterError
from ems.mpc.linear import LinearMPC
from ems.mpc.model import DiscreteModel

__all__ = ["NonlinearMPC"]


class NonlinearMPC:
    """Same interface as :class:`~ems.mpc.linear.LinearMPC` (``step``, ``fallbacks``,
    ``solve_times_s``), solved by ipopt.

    Parameters
    ----------
    model : DiscreteModel
    horizon, track, **options
        As :class:`~ems.mpc.linear.LinearMPC` (checked the same way, before any solve).
    road : (a [N], b [N·s/m], c [N·s²/m²]) or None
        Coast-down coefficients of the road force in the prediction; None: the linear model.
    wheel_radius_m : float
        Wheel radius [m]: the vehicle speed ``r w_wh`` the road law is evaluated at.
    ipopt : dict
        Extra ipopt options (``tol``, ``max_iter``, ...).
    """

    def __init__(self, model: DiscreteModel, horizon: int, track, *, road=None, wheel_radius_m=None,
                 ipopt: dict | None = None, **options):  # fmt: skip
        options.setdefault("solver", "qpoases")
        if options.get("rate_substeps", 1) != 1:
            raise ParameterError(
                "rate_substeps: the nonlinear MPC bounds rates at the samples only (1)"
            )
        self.lin = LinearMPC(model, horizon, track, **options)  # checks, weights, terminal
        self.model, self.N, self.road = model, self.lin.N, road
        self.r_wh = wheel_radius_m
        self.nz, self.np = self.lin.nz, self.lin.np
        self.fallbacks = 0
        self.solve_times_s: list[float] = []
        self.record = False  # the interface of LinearMPC (nothing recorded here)
        self._build(ipopt or {})
        self._z = np.zeros(self.nz)
        self._have_plan = False

    def _road(self, x):
        if self.road is None:
            return 0.0
        a, b, c = self.road
        v = self.r_wh * x[self.model.states.index("w_wh")]
        return a + b * v + c * v * v

    def _build(self, ipopt: dict) -> None:
        import casadi as ca

        lin, m = self.lin, self.model
        nx, nu, N = m.nx, m.nu, self.N
        z, p = ca.SX.sym("z", self.nz), ca.SX.sym("p", self.np)
        x, u, l0 = p[:nx], p[nx : nx + nu], p[nx + nu]
        ref = p[nx + nu + 1 :]
        Ad, Bd, Ed = ca.DM(m.Ad), ca.DM(m.Bd), ca.DM(m.Ed)

        def y(name, x, u, road):
            c, d, f = m.output(name)
            return ca.dot(ca.DM(c), x) + ca.dot(ca.DM(d), u) + f * road

        cost, rows = ca.SX(0), []
        lk = l0 + self._road(x)
        prev = {n: y(n, x, u, lk) for n in lin.rate_weights}
        soft_prev = {i: y(n, x, u, lk) for i, (n, _, _, r) in enumerate(lin.soft) if r}
        Lr = (
            np.linalg.cholesky(lin.R + 1e-300 * np.eye(nu)) if np.any(lin.R) else np.zeros((nu, nu))
        )
        for k in range(N):
            du = z[k * nu : (k + 1) * nu]
            u = u + du
            rows.append(u)
            x = ca.mtimes(Ad, x) + ca.mtimes(Bd, u) + Ed * lk
            lk = l0 + self._road(x)
            cost += ca.sumsqr(ca.mtimes(ca.DM(Lr.T), du))
            for i, (name, w) in enumerate(lin.track.items()):
                cost += w * (y(name, x, u, lk) - ref[i]) ** 2
            for name, w in lin.rate_weights.items():
                cur = y(name, x, u, lk)
                cost += w * ((cur - prev[name]) / m.dt_s) ** 2
                prev[name] = cur
            for i, (name, _, _, rate) in enumerate(lin.soft):
                val = y(name, x, u, lk)
                if rate:
                    val, soft_prev[i] = (val - soft_prev[i]) / m.dt_s, val
                s = z[lin.n_du + i]
                rows.extend([val + s, val - s])
        s = z[lin.n_du :]
        cost += lin.rho[0] * ca.sum1(s) + lin.rho[1] * ca.sumsqr(s)
        if lin.terminal:
            L, Ms, proj = lin._terminal()
            e = ca.vertcat(x, u) - ca.mtimes(ca.DM(Ms), p)
            cost += ca.sumsqr(ca.mtimes(ca.DM(L @ proj), e))
        self._rows = ca.Function("rows", [z, p], [ca.vertcat(*rows)])
        opts: dict[str, Any] = {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-10,
                                               "acceptable_tol": 1e-8, **ipopt}}  # fmt: skip
        self.nlp = ca.nlpsol(
            "mpc_nlp", "ipopt", {"x": z, "p": p, "f": cost, "g": ca.vertcat(*rows)}, opts
        )
        lo: list[float] = []
        hi: list[float] = []
        for _ in range(N):  # row order above: per step, the inputs then that step's soft rows
            lo.extend(lin.u_lo)
            hi.extend(lin.u_hi)
            for _name, slo, shi, _r in lin.soft:
                lo.extend([slo, -np.inf])
                hi.extend([np.inf, shi])
        self._lbg, self._ubg = np.array(lo), np.array(hi)

    def step(self, x0, u_prev, road_n, ref) -> np.ndarray:
        """The first control of the ipopt solution (fallback as the linear MPC's, counted)."""
        lin = self.lin
        p = lin.parameter(x0, u_prev, road_n, ref)
        u_prev = p[lin.nx : lin.nx + lin.nu]
        t0 = time.perf_counter()
        sol = self.nlp(x0=self._z, p=p, lbx=lin.lbz, ubx=lin.ubz, lbg=self._lbg, ubg=self._ubg)
        self.solve_times_s.append(time.perf_counter() - t0)
        z = np.asarray(sol["x"]).ravel()
        ok = bool(self.nlp.stats()["success"]) and bool(np.all(np.isfinite(z)))
        nu, n_du = lin.nu, lin.n_du
        if ok:
            du = z[:nu]
            self._z = np.concatenate([z[nu:n_du], np.zeros(nu), z[n_du:]])
            self._have_plan = True
        else:
            self.fallbacks += 1
            du = self._z[:nu] if self._have_plan else np.zeros(nu)
            self._z = np.concatenate([self._z[nu:n_du], np.zeros(nu), self._z[n_du:]])
        du = np.clip(np.nan_to_num(du), -lin.du_max, lin.du_max)
        return np.clip(u_prev + du, lin.u_lo, lin.u_hi)
