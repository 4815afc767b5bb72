"""The APU start/stop rules, written once (thesis §5.2.2; see :mod:`drivelines.components.apu`).

Plain functions usable on numpy arrays (:class:`ApuTable`'s methods: the reference loop, the DP
stage model) and compiled from the same source in numba loops (:mod:`ems.strategies._fast_loop`; see
:mod:`drivelines.components._jit`). Indices are engine-speed grid indices, 0 = off.
"""

from __future__ import annotations

import numpy as np

from drivelines.components._jit import jitable, sel

#: Least time over which the strategies' prediction spreads a start's fuel and cranking
#: energy [s] (the thesis' 1 s step; see :func:`predict`).
START_HORIZON_S = 1.0

__all__ = [
    "START_HORIZON_S",
    "candidates",
    "follow",
    "next_index",
    "override_key",
    "predict",
    "stage",
]


@jitable
def follow(index, command, idle):
    """Grid index reached in one step towards ``command``: from rest a start goes to idle;
    running, a command below idle turns the engine off."""
    return sel(index == 0, sel(command > 0, idle, 0), sel(command < idle, 0, command))


@jitable
def next_index(index, shift, idle, n):
    """Index after commanding ``index + shift`` on an ``n``-point grid (the DP's control)."""
    return follow(index, np.minimum(np.maximum(index + shift, 0), n - 1), idle)


@jitable
def stage(index, nxt, dt, fuel_g_per_s, power_w, kinetic_j, start_fuel_g):
    """Fuel [g] for the step, electrical power [W] and start flag of the step ``index -> nxt``.

    * A start (rest -> idle): the start fuel ``start_fuel_g`` and the generator cranks the rotor
      to the new speed, drawing its kinetic energy ``kinetic_j[nxt]`` from the bus over the
      step (so the energy per start does not depend on ``dt``).
    * Running -> running: the running point of ``nxt`` (fuel rate times ``dt``), its output
      less the change of the rotor's kinetic energy over the step (an acceleration takes
      power from the generator, a deceleration returns it).
    * A stop: no fuel, no power; the rotor's energy is lost to friction as the engine coasts
      down. Off -> off: nothing.
    """
    start = (index == 0) & (nxt > 0)
    running = (index > 0) & (nxt > 0)
    d_kinetic = kinetic_j[nxt] - kinetic_j[index]  # kinetic_j[0] = 0 (at rest)
    fuel = sel(start, start_fuel_g, sel(running, fuel_g_per_s[nxt] * dt, 0.0))
    power = sel(start | running, sel(start, 0.0, power_w[nxt]) - d_kinetic / dt, 0.0)
    return fuel, power, start


@jitable
def predict(index, command, dt, fuel_g_per_s, power_w, kinetic_j, start_fuel_g, idle):
    """The strategies' one-step view of a candidate command: fuel [g] and electrical power [W].

    Running (``index > 0``): the actual step to ``command`` (:func:`stage`, with the kinetic
    energy of the speed change). From off, a start is judged by the running point it leads
    to: the steady step at ``command`` charged with the start's own cost (its fuel, and the
    cranking energy ``kinetic_j[idle]``), spread over the step or :data:`START_HORIZON_S`,
    whichever is longer (the rate of the cost, per second, does not depend on the step) —
    the physical start penalty every strategy sees.
    """
    moving_f, moving_p, _ = stage(
        index, command, dt, fuel_g_per_s, power_w, kinetic_j, start_fuel_g
    )
    steady_f, steady_p, _ = stage(
        command, command, dt, fuel_g_per_s, power_w, kinetic_j, start_fuel_g
    )
    starts = (index == 0) & (command > 0)
    # the start's cost spread over at least START_HORIZON_S: judged per second, a start
    # would otherwise look 1/dt times dearer as the step shrinks (at 1 s: the whole cost)
    spread = np.maximum(dt, START_HORIZON_S)
    fuel = sel(index > 0, moving_f, steady_f + sel(starts, start_fuel_g * (dt / spread), 0.0))
    power = sel(index > 0, moving_p, steady_p - sel(starts, kinetic_j[idle] / spread, 0.0))
    return fuel, power


@jitable
def override_key(feasible, shortfall_w, curtail_w, distance, engine_on):
    """Rank of a candidate for the plant's override of an infeasible choice (smallest first).

    Feasible as chosen first (nearest ``distance`` to the strategy's command first); then those
    that need neither a derate nor a curtailed APU once clipped into the battery's window
    (regeneration beyond the charge limits goes to the friction brakes), then a curtailed APU;
    last, those that need a derate: with the engine on after the step (``engine_on``: running
    or starting, the only way out of a derate) before off, then the least derate
    ``shortfall_w`` [W].
    """
    derate = 10.0 + sel(engine_on, 0.0, 1e12) + shortfall_w
    rank = sel(feasible, 0.0, sel(shortfall_w > 0, derate, sel(curtail_w > 0, 2.0, 1.0)))
    return rank + 1e-6 * distance


@jitable(inline="never")
def candidates(command, shifts, idle, n, out, stop_any=True, reach=-1):
    """Candidate commands around the previous ``command`` (a scalar) into ``out``
    (``shifts.size + 1`` entries).

    Running: ``command + shift`` (below idle = off), each shift limited to ``±reach`` grid
    steps when ``reach >= 0`` (the speed rate over the step, see
    :func:`ems.strategies.loop.simulate`), and, last, off when the engine may stop from any
    speed (``stop_any``), else the command itself again. From off: off, then a start towards
    idle + each non-negative shift (as many as fit; the running point a start leads to,
    unlimited by ``reach``), the rest off.
    """
    ns = shifts.size
    for j in range(ns + 1):
        out[j] = 0
    if command == 0:
        jj = 1
        for j in range(ns):
            if shifts[j] >= 0 and jj < ns:
                out[jj] = min(max(idle + shifts[j], 0), n - 1)
                jj += 1
    else:
        for j in range(ns):
            sh = shifts[j]
            if reach >= 0:
                sh = min(max(sh, -reach), reach)
            c = min(max(command + sh, 0), n - 1)
            out[j] = 0 if c < idle else c
        if not stop_any:
            out[ns] = min(max(command, 0), n - 1)
