"""do-mpc on exactly the QP of an :class:`ems.mpc.linear.LinearMPC` (for
``benchmarks/bench_mpc.py``; the mapping is described there and in docs/mpc_performance.md).

Built generically from the ``LinearMPC`` object (model, tracked outputs, rate weights, du
weight, bounds, soft bounds with their shared slacks, Riccati terminal cost), so a change of the
anti-jerk MPC in :mod:`ems.mpc` moves both sides of the comparison.
"""

from __future__ import annotations

import os
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np


def _terminal(mpc):
    fn = getattr(mpc, "terminal_cost", None) or mpc._terminal
    return fn()


def _dompc_model(mpc):
    """do-mpc discrete model in velocity form and the symbols the costs are written in."""
    import casadi as ca
    import do_mpc

    m, nx, nu, ns = mpc.model, mpc.nx, mpc.nu, max(mpc.n_s, 1)
    model = do_mpc.model.Model("discrete", "SX")
    for name, size in (("x", nx), ("u_prev", nu), ("s_prev", ns)):
        model.set_variable("_x", name, (size, 1))
    model.set_variable("_u", "du", (nu, 1))
    model.set_variable("_u", "s", (ns, 1))
    model.set_variable("_tvp", "l")
    model.set_variable("_tvp", "ref", (max(mpc.n_ref, 1), 1))
    model.set_variable("_tvp", "xs", (nx + nu, 1))
    model.set_variable("_tvp", "later")
    x, up, du, s = model.x["x"], model.x["u_prev"], model.u["du"], model.u["s"]
    u = up + du
    x1 = ca.DM(m.Ad) @ x + ca.DM(m.Bd) @ u + ca.DM(m.Ed) * model.tvp["l"]
    model.set_rhs("x", x1)
    model.set_rhs("u_prev", u)
    model.set_rhs("s_prev", s)
    model.setup()
    sym = {k: model.x[k] for k in ("x", "u_prev", "s_prev")}
    sym.update({k: model.u[k] for k in ("du", "s")})
    sym.update({k: model.tvp[k] for k in ("l", "ref", "xs", "later")})
    sym["u"] = sym["u_prev"] + sym["du"]
    sym["x1"] = ca.DM(m.Ad) @ sym["x"] + ca.DM(m.Bd) @ sym["u"] + ca.DM(m.Ed) * sym["l"]
    return model, sym


def _dompc_costs(mpc, sym):
    """``(lterm, mterm, Ms)``: LinearMPC's stage and terminal costs in do-mpc's symbols."""
    import casadi as ca

    m = mpc.model
    x, up, du, s, x1, u = (sym[k] for k in ("x", "u_prev", "du", "s", "x1", "u"))

    def y(name, xx, uu):
        c, d, f = m.output(name)
        return ca.DM(c).T @ xx + ca.DM(d).T @ uu + f * sym["l"]

    lterm = du.T @ ca.DM(mpc.R) @ du
    for i, (name, w) in enumerate(mpc.track.items()):
        lterm += w * (y(name, x1, u) - sym["ref"][i]) ** 2
    for name, w in mpc.rate_weights.items():
        lterm += w * ((y(name, x1, u) - y(name, x, up)) / m.dt_s) ** 2
    if mpc.n_s:  # the shared slack is paid once: 1/N of it at each of the N stages
        lterm += (mpc.rho[0] * ca.sum1(s) + mpc.rho[1] * ca.sumsqr(s)) / mpc.N
    Ms = np.zeros((mpc.nx + mpc.nu, mpc.np))
    mterm = ca.DM(0.0)
    if mpc.terminal:
        L, Ms, proj = _terminal(mpc)
        mterm = ca.sumsqr(ca.DM(L @ proj) @ (ca.vertcat(x, up) - sym["xs"]))
    return lterm, mterm, Ms, y


def _soft_expressions(mpc, sym, y, name: str, rate: bool):
    """What a soft bound of ``LinearMPC`` applies to, at stage k in do-mpc's symbols: the
    output at k+1; its rate over the step; or (``rate_substeps`` > 1) its rates between the
    ``rate_substeps + 1`` points of the step, exact ZOH from ``x_k`` with ``u_k`` held."""
    import casadi as ca

    x, up, u, x1 = sym["x"], sym["u_prev"], sym["u"], sym["x1"]
    m, n = mpc.model, int(getattr(mpc, "rate_substeps", 1))
    if not rate:
        return y(name, x1, u)
    if n == 1:
        return (y(name, x1, u) - y(name, x, up)) / m.dt_s
    from drivelines.model.numeric_form import zoh_step

    h, nu = m.dt_s / n, mpc.nu
    pts = []
    for j in range(n + 1):
        As, BHs = zoh_step(m.A, np.column_stack([m.B, m.H]), j * h)
        xj = ca.DM(As) @ x + ca.DM(BHs[:, :nu]) @ u + ca.DM(BHs[:, nu]) * sym["l"]
        pts.append(y(name, xj, u))
    return ca.vertcat(*[(b - a) / h for a, b in zip(pts, pts[1:], strict=False)])


#: ipopt tuned for this QP: constant Hessian and constraint Jacobians (evaluated once) and the
#: adaptive barrier update (17 -> 8 iterations per step; docs/mpc_performance.md)
IPOPT_QP = {
    "ipopt.hessian_constant": "yes",
    "ipopt.jac_c_constant": "yes",
    "ipopt.jac_d_constant": "yes",
    "ipopt.mu_strategy": "adaptive",
}


def dompc_controller(mpc, tol: float, extra: dict | None = None):
    """A do-mpc MPC solving the same QP as ``mpc`` (see the module docstring)."""
    import casadi as ca
    import do_mpc

    model, sym = _dompc_model(mpc)
    lterm, mterm, Ms, y = _dompc_costs(mpc, sym)
    c = do_mpc.controller.MPC(model)
    c.settings.n_horizon = mpc.N
    c.settings.t_step = mpc.model.dt_s
    c.settings.store_full_solution = False
    c.settings.nlpsol_opts = {
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "print_time": 0,
        "ipopt.tol": tol,
    } | (IPOPT_QP if extra is None else extra)
    c.set_objective(lterm=lterm, mterm=mterm)
    c.set_rterm(du=0.0)  # the du weight is in lterm (LinearMPC's R)
    c.bounds["lower", "_u", "du"] = -mpc.du_max
    c.bounds["upper", "_u", "du"] = mpc.du_max
    c.bounds["lower", "_x", "u_prev"] = mpc.u_lo
    c.bounds["upper", "_x", "u_prev"] = mpc.u_hi
    c.bounds["lower", "_u", "s"] = 0.0
    if not mpc.n_s:
        c.bounds["upper", "_u", "s"] = 0.0
    s, sp, later, x1, u = (sym[k] for k in ("s", "s_prev", "later", "x1", "u"))
    for i, (name, lo, hi, *rate) in enumerate(mpc.soft):
        v = _soft_expressions(mpc, sym, y, name, bool(rate and rate[0]))
        if np.isfinite(lo):
            c.set_nl_cons(f"soft_lo_{i}", lo - s[i] - v, ub=0.0)
        if np.isfinite(hi):
            c.set_nl_cons(f"soft_hi_{i}", v - s[i] - hi, ub=0.0)
        c.set_nl_cons(f"shared_up_{i}", later * (s[i] - sp[i]), ub=0.0)
        c.set_nl_cons(f"shared_dn_{i}", later * (sp[i] - s[i]), ub=0.0)
    tvp = c.get_tvp_template()
    c.set_tvp_fun(lambda t_now: tvp)
    c.setup()
    objective = ca.Function("J", [c._opt_x, c._opt_p], [c._nlp_obj])
    return DoMPC(mpc, c, tvp, Ms, objective)


class _TimedSolver:
    """do-mpc's nlpsol with its calls timed (``perf_counter_ns``); everything else forwarded."""

    def __init__(self, solver):
        self.solver, self.ns = solver, []

    def __call__(self, *args, **kwargs):
        t0 = time.perf_counter_ns()
        out = self.solver(*args, **kwargs)
        self.ns.append(time.perf_counter_ns() - t0)
        return out

    def __getattr__(self, name):
        return getattr(self.solver, name)


def compile_nlp(ctrl: DoMPC) -> float:
    """Code generation for do-mpc: its NLP (objective, constraints and their derivatives) as C,
    gcc ``-O3``, ipopt on the library; the time it took [s].

    The steps of do-mpc's ``MPC.compile_nlp``, done here because that method fails in do-mpc
    5.1.2 (``NameError: nlpsol``); in a temporary folder (CasADi wants a bare file name).
    """
    import casadi as ca

    t0 = time.perf_counter()
    solver = ctrl.timed.solver
    with tempfile.TemporaryDirectory(prefix="dompc-nlp-") as tmp:
        cwd = os.getcwd()
        os.chdir(tmp)
        try:
            solver.generate_dependencies("dompc_nlp.c")
            cmd = ["gcc", "-O3", "-fPIC", "-shared", "dompc_nlp.c", "-o", "dompc_nlp.so"]
            subprocess.run(cmd, check=True, capture_output=True)
            compiled = ca.nlpsol("dompc_compiled", "ipopt", str(Path(tmp) / "dompc_nlp.so"),
                                 ctrl.c.settings.nlpsol_opts)  # fmt: skip
        finally:
            os.chdir(cwd)
    ctrl.timed.solver = compiled
    return time.perf_counter() - t0


class DoMPC:
    """do-mpc's ``make_step`` as a ``p -> u`` call; its plan as ``LinearMPC``'s decision."""

    def __init__(self, mpc, c, tvp, Ms, objective):
        self.mpc, self.c, self.tvp, self.Ms, self.objective = mpc, c, tvp, Ms, objective
        self.timed = c.S = _TimedSolver(c.S)
        self.iterations: list[int] = []
        self.reset()

    def reset(self) -> None:
        self.c.x0 = np.zeros(self.c.model.n_x)
        self.c.set_initial_guess()
        self.timed.ns.clear()
        self.iterations.clear()

    def __call__(self, p: np.ndarray) -> float:
        mpc, tvp = self.mpc, self.tvp
        nx, nu = mpc.nx, mpc.nu
        xs = self.Ms @ p
        for k in range(mpc.N + 1):
            tvp["_tvp", k, "l"] = p[nx + nu]
            tvp["_tvp", k, "ref"] = p[nx + nu + 1 :]
            tvp["_tvp", k, "xs"] = xs
            tvp["_tvp", k, "later"] = 1.0 if k > 0 else 0.0
        x0 = np.concatenate([p[: nx + nu], np.zeros(max(mpc.n_s, 1))])
        du = float(np.ravel(self.c.make_step(x0))[0])
        self.iterations.append(int(self.c.solver_stats.get("iter_count", -1)))
        return float(np.clip(p[nx] + du, mpc.u_lo[0], mpc.u_hi[0]))

    def plan(self) -> np.ndarray:
        """The last solution as ``z = [du_0 .. du_{N-1}, s]``."""
        c, mpc = self.c, self.mpc
        du = [float(np.ravel(c.opt_x_num["_u", k, 0])[0]) for k in range(mpc.N)]
        s = np.ravel(c.opt_x_num["_u", 0, 0])[mpc.nu : mpc.nu + mpc.n_s]
        return np.concatenate([du, s])

    def full_objective(self) -> float:
        """do-mpc's objective at its last solution (= QP cost + a constant of p)."""
        return float(self.objective(self.c.opt_x_num, self.c.opt_p_num))
