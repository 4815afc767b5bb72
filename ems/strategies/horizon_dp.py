"""Dynamic programming inside the energy MPC's horizon: the discrete engine decisions, explicitly.

At each decision the MPC (:mod:`ems.strategies.mpc`) solves, over the next ``n`` plant steps,

    min  sum_j fuel_j + T(SOC_n, e_n)

over the engine's transitions, with the states SOC and the engine node ``e`` (0 = off, else a
speed on the plant's grid) and the plant's own transitions: the loop's candidates in the first
stage (with its feasibility and dwell mask), then in every later stage the moves of the plant's
options (:meth:`PlantOptions.shifts` over the step, plus a stop when the engine may stop from any
speed — the DP's controls, :func:`ems.dp.strategy.dp_shifts`) through the APU's start/stop
rules (:meth:`ApuTable.next_index`), with the start fuel, cranking energy, rotor kinetic
energy and friction of :meth:`ApuTable.stage` and the battery step of the vehicle's battery on
the plant's SOC levels (:meth:`Battery.advance`), at the previewed demand. The first stage is
:meth:`Plant.step` itself at the current SOC.

The SOC is discretised on a *local funnel grid*: stage ``j`` has ``soc_points`` nodes spread
over the SOC range reachable ``j`` steps ahead (from the first stage's exact next SOCs, widened
each step by the previewed demand on the battery alone — 10 % extra for losses — and by the
APU's largest output), clipped to ``[soc_min, soc_ceiling]``: fine near the present, coarser far
ahead. The cost-to-go is interpolated linearly in SOC (clamped at the grid's edges) and indexed
in the engine node. An infeasible step (battery limits, floor, engine charging above
``soc_max``) costs :data:`INFEASIBLE_G`, which keeps the interpolation finite.

The terminal cost ``T`` is :class:`Terminal`. The solve is vectorised numpy over (SOC nodes x
controls x engine nodes) per stage; the battery step runs in the compiled kernel of the DP's
stage model (:func:`ems.strategies._fast_loop.advance_grid`) when numba is available, else in
numpy (the same function, :mod:`drivelines.components.battery_step`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = ["INFEASIBLE_G", "Terminal", "HorizonPlan", "HorizonDP", "best_efficiency"]

#: Cost of an infeasible state or step inside the horizon [g] (finite, so that interpolating
#: next to an infeasible node stays a number).
INFEASIBLE_G = 1.0e6
#: Extra width of the funnel grid for the battery's losses on discharge, and the share of
#: braking energy assumed recovered at least (both err on the wide side).
_LOSS_MARGIN, _REGEN_FLOOR = 1.10, 0.80


def best_efficiency(plant) -> float:
    """The APU's best electrical efficiency on the plant's speed grid [-] (output per fuel
    energy, engine on its best line: 0.315 at 2500 rpm for the BEVx)."""
    apu = plant.apu
    fuel_w = np.asarray(apu.fuel_g_per_s, float) * plant.q_lhv_j_per_g
    eff = np.where(fuel_w > 0, np.asarray(apu.power_w, float) / np.maximum(fuel_w, 1e-12), 0.0)
    return float(np.max(eff))


@dataclass(frozen=True)
class Terminal:
    """The cost of the state at the horizon's end [g].

    While the cycle goes on past the horizon (``end=False``): the fuel value of the SOC,
    ``lam_g * (target - SOC) + quad_g * (target - SOC)**2`` — ``lam_g`` [g per unit SOC] the
    fuel that replaces the battery energy at the APU's best efficiency (times a weight), the
    quadratic term [g per unit SOC²] pulls the SOC back to the target. When the cycle ends
    inside the horizon (``end=True``): the DP's own final condition as a soft constraint,
    ``end_g`` [g per unit SOC] times the distance of the SOC outside ``target ± tol``, plus
    ``engine_on_g`` [g] when the engine runs at the end of a cycle that ends at standstill.
    """

    target: float
    lam_g: float
    quad_g: float = 0.0
    end: bool = False
    tol: float = 1.0e-4
    end_g: float = 0.0
    engine_on_g: float = 0.0

    def cost(self, soc: NDArray[np.float64], n_nodes: int) -> NDArray[np.float64]:
        """Terminal cost at SOC nodes ``soc`` (M,) for every engine node: (M, n_nodes) [g]."""
        dev = self.target - np.asarray(soc, float)
        if self.end:
            base = self.end_g * np.maximum(np.abs(dev) - self.tol, 0.0)
            on = np.where(np.arange(n_nodes) > 0, self.engine_on_g, 0.0)
            return base[:, None] + on[None, :]
        base = self.lam_g * dev + self.quad_g * dev * dev
        return np.repeat(base[:, None], n_nodes, axis=1)


@dataclass
class HorizonPlan:
    """The solution of one horizon.

    Attributes
    ----------
    cost : ndarray (C0,)
        Cost [g] of each first-stage candidate (inf: not allowed or infeasible).
    column : int
        The chosen candidate (smallest cost; -1 when none is feasible).
    nodes : ndarray of int
        Planned engine node after each stage (``nodes[0]``: the first step's).
    soc : ndarray
        Planned SOC after each stage (on the previewed demand).
    """

    cost: NDArray[np.float64]
    column: int
    nodes: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, np.intp))
    soc: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))

    @property
    def feasible(self) -> bool:
        """Whether a plan exists that keeps every step feasible."""
        return self.column >= 0 and bool(self.cost[self.column] < 0.5 * INFEASIBLE_G)


class HorizonDP:
    """The DP of one horizon on a plant (see module docstring).

    Parameters
    ----------
    plant : Plant
        The plant; its vehicle needs an APU.
    soc_points : int
        SOC nodes per stage of the local grid.
    backend : str
        ``"auto"`` (the compiled battery step when numba is available), ``"numpy"``.
    """

    def __init__(self, plant, soc_points: int = 61, backend: str = "auto") -> None:
        plant.require_apu("the energy MPC")
        self.plant = plant
        apu = plant.apu
        self.n_nodes = int(apu.speed_rpm.size)
        self.m = int(soc_points)
        self.e_soc = float(plant.battery_energy_per_soc_j)
        self.p_max = float(np.max(apu.power_w))
        self._by_dt: dict[float, tuple] = {}
        self._fast = None
        if backend != "numpy":
            from ems.strategies import _fast_loop

            if _fast_loop.AVAILABLE:
                self._fast = _fast_loop
                _, _, _, _, lim, eta_c, cap = _fast_loop.battery_arrays(plant.vehicle.battery)
                self._limits = (lim, eta_c, cap)
                # load (or compile) the kernel now, not inside the first timed solve
                self.soc_next(np.array([plant.soc_initial]), np.zeros(1), 0.0, 1.0)

    def next_node(self, dt: float) -> NDArray[np.intp]:
        """Next engine node of control ``c`` from node ``e`` over a step of ``dt`` s, (C, E):
        the moves the options' rate allows over the step (:meth:`PlantOptions.shifts`), and a
        stop when the engine may stop from any speed, through the start/stop rules."""
        return self._transitions(dt)[3]

    def _transitions(self, dt: float) -> tuple:
        """Fuel [g] and APU power [W] of every (control, node), the distinct powers, the map
        onto them and the next nodes, for a step of ``dt`` s (cached)."""
        if dt not in self._by_dt:
            opts, apu = self.plant.options, self.plant.apu
            shifts = opts.shifts(dt)
            if opts.stop_from_any_speed:
                shifts = np.concatenate(([-(self.n_nodes - 1)], shifts))
            nodes = np.arange(self.n_nodes)[None, :]
            nxt = apu.next_index(nodes, shifts.astype(np.intp)[:, None])
            fuel, power, _ = apu.stage(nodes, nxt, dt)
            fuel = np.broadcast_to(fuel, nxt.shape).astype(float)
            powers, which = np.unique(power, return_inverse=True)
            self._by_dt[dt] = (fuel, powers, which.reshape(nxt.shape), nxt)
        return self._by_dt[dt]

    def soc_next(self, soc, powers, demand_w: float, dt_s: float) -> NDArray[np.float64]:
        """Next SOC of every SOC node x APU power (M, U), NaN where the step is infeasible."""
        pl = self.plant
        bat = pl.vehicle.battery
        soc = np.asarray(soc, float)
        if self._fast is not None:
            nxt, ok = self._fast.advance_grid(
                soc,
                bat.ocv(soc),
                bat.r_discharge(soc),
                bat.r_charge(soc),
                np.asarray(powers, float),
                float(demand_w),
                float(dt_s),
                *self._limits,
                float(pl.soc_min),
                float(pl.soc_max),
                float(pl.soc_ceiling),
            )
        else:
            nxt, _, ok, _ = pl.battery_step(
                soc[:, None], np.asarray(powers, float)[None, :], demand_w, dt_s
            )
        return np.where(ok, nxt, np.nan)

    def _funnel(self, first: NDArray[np.float64], dt, demand) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper SOC of the grid of each stage 1 .. n (index 0 unused)."""
        n = dt.size
        pl = self.plant
        lo, hi = np.empty(n + 1), np.empty(n + 1)
        lo[1], hi[1] = float(np.min(first)), float(np.max(first))
        energy = demand * dt
        down = (_LOSS_MARGIN * np.maximum(energy, 0) - _REGEN_FLOOR * np.maximum(-energy, 0)) / (
            self.e_soc
        )
        up = np.maximum(self.p_max * dt - energy, 0.0) / self.e_soc
        for j in range(1, n):
            lo[j + 1] = max(float(pl.soc_min), lo[j] - down[j] - 1e-7)
            hi[j + 1] = min(float(pl.soc_ceiling), hi[j] + up[j] + 1e-7)
        hi = np.maximum(hi, lo + 1e-8)
        return lo, hi

    def _interp(self, J, lo, hi, s, node):
        """Cost-to-go ``J`` (M, E) of the grid over ``[lo, hi]`` at SOC ``s`` and engine node
        ``node`` (broadcast), linear in SOC and clamped at the edges; NaN ``s``: infeasible."""
        m = self.m
        bad = np.isnan(s)
        x = (np.where(bad, lo, s) - lo) * ((m - 1) / (hi - lo))
        x = np.clip(x, 0.0, m - 1.0)
        i0 = np.minimum(x.astype(np.intp), m - 2)
        w = x - i0
        flat = J.reshape(-1)
        e = self.n_nodes
        a = flat[i0 * e + node]
        b = flat[(i0 + 1) * e + node]
        return np.where(bad, INFEASIBLE_G, a + w * (b - a))

    # long: one backward pass over the stages and the plan's forward roll-out, in one piece
    def solve(
        self,
        k: int,
        soc: float,
        index: int,
        candidates: NDArray[np.intp],
        allowed: NDArray[np.bool_],
        dt: NDArray[np.float64],
        demand: NDArray[np.float64],
        terminal: Terminal,
        hold: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    ) -> HorizonPlan:
        """Solve the horizon of the ``dt.size`` steps from step ``k``.

        Parameters
        ----------
        k : int
            The plant step of the decision.
        soc : float
            SOC now (a fraction).
        index : int
            Engine node now.
        candidates : ndarray of int (C0,)
            The loop's candidate commands; ``allowed`` (C0,) its feasibility and dwell mask.
        dt, demand : ndarray (n,)
            Previewed step lengths [s] and demand [W] of steps ``k .. k + n - 1`` (the first
            stage uses the plant's own step ``k``).
        terminal : Terminal
        hold : (ndarray, ndarray), optional
            Lengths [s] and demands [W] of the steps after step ``k`` that the loop holds
            before its next decision (the first stage then ends after them; at a control
            period equal to the step there are none).

        Returns
        -------
        HorizonPlan
        """
        pl = self.plant
        n = int(dt.size)
        cand = np.asarray(candidates, np.intp)
        nxt0 = pl.apu.follow(np.full(cand.shape, index), cand)
        out0 = pl.step(k, np.full(cand.shape, float(soc)), np.full(cand.shape, index), nxt0)
        feasible0 = np.asarray(out0.feasible, bool) & np.asarray(allowed, bool)
        s1 = np.asarray(out0.soc_next, float)
        fuel0 = np.asarray(out0.fuel_g, float)
        for dt_h, dem_h in zip(*(hold or ((), ())), strict=True):  # the engine held at nxt0
            fuel_h, p_h, _ = pl.apu.stage(nxt0, nxt0, float(dt_h))
            s1, _, ok_h, _ = pl.battery_step(s1, p_h, float(dem_h), float(dt_h))
            fuel0 = fuel0 + fuel_h
            feasible0 &= np.asarray(ok_h, bool)
        if not feasible0.any():
            return HorizonPlan(np.full(cand.shape, np.inf), -1)
        lo, hi = self._funnel(s1[feasible0], dt, demand)
        grids = [np.zeros(0)] + [np.linspace(lo[j], hi[j], self.m) for j in range(1, n + 1)]
        J = terminal.cost(grids[n], self.n_nodes)
        policy: list = [None] * (n + 1)
        socs: list = [None] * (n + 1)
        moves: list = [None] * (n + 1)
        for j in range(n - 1, 0, -1):
            fuel, powers, which, nxt = self._transitions(float(dt[j]))
            sn = self.soc_next(grids[j], powers, float(demand[j]), float(dt[j]))[:, which]
            cost = fuel[None] + self._interp(J, lo[j + 1], hi[j + 1], sn, nxt[None])
            moves[j] = nxt
            best = np.argmin(cost, axis=1)  # (M, E)
            J = np.minimum(np.take_along_axis(cost, best[:, None, :], axis=1)[:, 0], INFEASIBLE_G)
            policy[j], socs[j] = best, sn
        total = fuel0 + self._interp(J, lo[1], hi[1], np.where(feasible0, s1, np.nan), nxt0)
        total = np.where(feasible0 & np.isfinite(total), total, np.inf)
        col = int(np.argmin(total))
        plan_nodes = np.empty(n, np.intp)
        plan_soc = np.empty(n)
        e, s = int(nxt0[col]), float(s1[col])
        plan_nodes[0], plan_soc[0] = e, s
        for j in range(1, n):  # roll the plan out at the nearest node's policy
            g = grids[j]
            i = int(np.clip(np.rint((s - lo[j]) / (hi[j] - lo[j]) * (self.m - 1)), 0, self.m - 1))
            c = int(policy[j][i, e])
            row = socs[j][:, c, e]
            s_next = float(np.interp(s, g, row)) if np.all(np.isfinite(row)) else float(row[i])
            e = int(moves[j][c, e])
            s = s_next
            plan_nodes[j], plan_soc[j] = e, s
        return HorizonPlan(total, col, plan_nodes, plan_soc)
