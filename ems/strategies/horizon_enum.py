"""The alternative to the DP inside the horizon: enumeration of a few engine switching patterns.

Measured against :class:`~ems.strategies.horizon_dp.HorizonDP` in ``docs/mpc_energy.md``
(``python benchmarks/mpc_energy_compare.py --discrete``); not the MPC's default.

A pattern is "engine on from ``t_on`` to ``t_off`` at the node ``target``" (or always off):
``t_on`` in :data:`STARTS` steps (0 = now, or the engine keeps running if it runs), a dwell of
:data:`DWELLS` steps (or to the horizon's end), ``target`` every running node of the grid. The
engine follows it with the plant's rules: from off a start goes to idle, then moves towards the
target by at most the options' move per step; a stop is immediate. Each pattern is rolled out
exactly (:meth:`ApuTable.stage` and the battery step at the previewed demand; the first step is
:meth:`Plant.step`), costed as fuel plus the terminal cost, and the first move of the cheapest
feasible one is applied. One vectorised roll-out over all patterns.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ems.strategies.horizon_dp import HorizonPlan, Terminal

__all__ = ["STARTS", "DWELLS", "patterns", "evaluate", "EnumerationSolver"]

#: Start times (steps from now) and dwell lengths (steps; 0 = to the horizon's end).
STARTS = (0, 2, 5, 10, 20)
DWELLS = (0, 5, 10, 20)


def patterns(plant, index: int, n: int) -> NDArray[np.intp]:
    """Node sequences (P, n) of the patterns from engine node ``index`` over ``n`` steps."""
    apu = plant.apu
    idle = int(apu.idle_index)
    top = int(apu.speed_rpm.size) - 1
    move = int(np.max(plant.options.shifts()))
    wanted = [np.zeros(n, np.intp)]  # always off
    for target in range(idle, top + 1):
        for t_on in STARTS:
            if t_on >= n:
                continue
            for dwell in DWELLS:
                on = np.zeros(n, bool)
                on[t_on : n if dwell == 0 else min(n, t_on + dwell)] = True
                wanted.append(np.where(on, target, 0))
    want = np.unique(np.array(wanted), axis=0)  # (P, n) wished node per step
    nodes = np.empty(want.shape, np.intp)
    e = np.full(want.shape[0], index, np.intp)
    for j in range(n):
        w = want[:, j]
        ramp = np.clip(w, e - move, e + move)
        e = np.where(w == 0, 0, np.where(e == 0, idle, np.maximum(ramp, idle)))
        nodes[:, j] = e
    return np.unique(nodes, axis=0)


def evaluate(plant, k, soc, index, nodes, dt, demand, terminal: Terminal) -> NDArray[np.float64]:
    """Exact cost [g] of each node sequence (P, n): fuel plus the terminal cost; inf when a
    step is infeasible. Step 0 is the plant's own step ``k``; the others use the preview."""
    p, n = nodes.shape
    out = plant.step(k, np.full(p, float(soc)), np.full(p, index), nodes[:, 0])
    cost = np.asarray(out.fuel_g, float).copy()
    ok = np.asarray(out.feasible, bool).copy()
    s = np.asarray(out.soc_next, float)
    bat = plant.vehicle.battery
    for j in range(1, n):
        fuel, power, _ = plant.apu.stage(nodes[:, j - 1], nodes[:, j], float(dt[j]))
        s, _, good, _ = bat.advance(
            s,
            power,
            float(demand[j]),
            float(dt[j]),
            plant.soc_min,
            plant.soc_max,
            plant.soc_ceiling,
        )
        cost += fuel
        ok &= good
    end = terminal.cost(s, plant.apu.speed_rpm.size)[np.arange(p), nodes[:, -1]]
    return np.where(ok, cost + end, np.inf)


class EnumerationSolver:
    """A horizon solver with the interface of :meth:`HorizonDP.solve` (for
    :attr:`EnergyMPC.solver_hook`) that enumerates :func:`patterns`."""

    def __init__(self, plant) -> None:
        self.plant = plant

    def __call__(self, k, soc, index, cand, ok, dt, demand, terminal) -> HorizonPlan:
        pl = self.plant
        nodes = patterns(pl, int(index), int(dt.size))
        reach = pl.apu.follow(np.full(cand.shape, index), cand)
        allowed = {int(r) for r, a in zip(reach, ok, strict=True) if a}
        keep = np.array([int(x) in allowed for x in nodes[:, 0]])
        cost = np.full(cand.shape, np.inf)
        if not keep.any():
            return HorizonPlan(cost, -1)
        nodes = nodes[keep]
        total = evaluate(pl, k, soc, index, nodes, dt, demand, terminal)
        best = int(np.argmin(total))
        if not np.isfinite(total[best]):
            return HorizonPlan(cost, -1)
        for c, r in enumerate(reach):
            if ok[c]:
                first = nodes[:, 0] == r
                cost[c] = float(np.min(total[first])) if first.any() else np.inf
        # the first move of the best pattern, by the candidate nearest its command
        match = ok & (reach == nodes[best, 0])
        col = int(np.argmin(np.where(match, np.abs(cand - nodes[best, 0]), np.inf)))
        return HorizonPlan(cost, col, nodes[best].astype(np.intp), np.zeros(dt.size))
