"""The APU start/stop rules, written once (thesis §5.2.2; see :mod:`drivelines.components.apu`).

Plain functions usable on numpy arrays (:class:`ApuTable`'s methods: the reference loop, the DP
stage model) and compiled from the same source in numba loops (:mod:`ems.strategies._fast_loop`; see
:mod:`drivelines.components._jit`). Indices are engine-speed grid indices, 0 = off.
"""

from __future__ import annotations

import numpy as np

from drivelines.components._jit import jitable, sel

__all__ = ["candidates", "follow", "next_index", "stage"]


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
def stage(index, nxt, fuel_g_per_s, power_w, crank_w):
    """Fuel rate [g/s], electrical power [W] and start flag of the step ``index -> nxt``:
    a start burns no fuel and draws the cranking power; otherwise the running point of ``nxt``."""
    start = (index == 0) & (nxt > 0)
    return sel(start, 0.0, fuel_g_per_s[nxt]), sel(start, -crank_w, power_w[nxt]), start


@jitable(inline="never")
def candidates(command, shifts, idle, n, out, stop_any=True):
    """Candidate commands around the previous ``command`` (a scalar) into ``out``
    (``shifts.size + 1`` entries).

    Running: ``command + shift`` (below idle = off) and, last, off when the engine may stop
    from any speed (``stop_any``), else the command itself again. From off: off, then a start
    towards idle + each non-negative shift (as many as fit), the rest off.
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
            c = min(max(command + shifts[j], 0), n - 1)
            out[j] = 0 if c < idle else c
        if not stop_any:
            out[ns] = min(max(command, 0), n - 1)
