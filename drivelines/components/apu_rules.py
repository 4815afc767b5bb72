"""The APU start/stop rules, written once (thesis §5.2.2; see :mod:`drivelines.components.apu`).

Scalar numba functions (``inline="always"``) used by the compiled strategy loop
(:mod:`ems._fast_loop`) and, through the array loops below, by :class:`ApuTable`'s numpy methods
(the reference loop, the DP stage model). Indices are engine-speed grid indices, 0 = off.
"""

from __future__ import annotations

import numpy as np

from drivelines.components._jit import njit

__all__ = ["candidates", "follow", "follow_many", "next_index", "next_index_many", "stage",
           "stage_many", "candidates_many"]


@njit(cache=True, inline="always")
def follow(index, command, idle):
    """Grid index reached in one step towards ``command``: from rest a start goes to idle;
    running, a command below idle turns the engine off."""
    if index == 0:
        return idle if command > 0 else 0
    return 0 if command < idle else command


@njit(cache=True, inline="always")
def next_index(index, shift, idle, n):
    """Index after commanding ``index + shift`` on an ``n``-point grid (the DP's control)."""
    return follow(index, min(max(index + shift, 0), n - 1), idle)


@njit(cache=True, inline="always")
def stage(index, nxt, fuel_g_per_s, power_w, crank_w):
    """Fuel rate [g/s], electrical power [W] and start flag of the step ``index -> nxt``:
    a start burns no fuel and draws the cranking power; otherwise the running point of ``nxt``."""
    start = index == 0 and nxt > 0
    if start:
        return 0.0, -crank_w, True
    return fuel_g_per_s[nxt], power_w[nxt], False


@njit(cache=True, inline="always")
def candidates(command, shifts, idle, n, out):
    """Candidate commands around the previous ``command`` into ``out`` (``shifts.size + 1``).

    Running: ``command + shift`` (below idle = off) and, last, off. From off: off, then a start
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


# --- array loops for the numpy side (1-D int64 inputs of equal length) ------------------------
@njit(cache=True)
def follow_many(index, command, idle):
    out = np.empty(index.size, dtype=np.int64)
    for k in range(index.size):
        out[k] = follow(index[k], command[k], idle)
    return out


@njit(cache=True)
def next_index_many(index, shift, idle, n):
    out = np.empty(index.size, dtype=np.int64)
    for k in range(index.size):
        out[k] = next_index(index[k], shift[k], idle, n)
    return out


@njit(cache=True)
def stage_many(index, nxt, fuel_g_per_s, power_w, crank_w):
    m = index.size
    fuel = np.empty(m)
    power = np.empty(m)
    start = np.empty(m, dtype=np.bool_)
    for k in range(m):
        fuel[k], power[k], start[k] = stage(index[k], nxt[k], fuel_g_per_s, power_w, crank_w)
    return fuel, power, start


@njit(cache=True)
def candidates_many(command, shifts, idle, n):
    out = np.empty((command.size, shifts.size + 1), dtype=np.int64)
    for k in range(command.size):
        candidates(command[k], shifts, idle, n, out[k])
    return out


def flat_int(*arrays):
    """Broadcast index arrays together; their shape and contiguous 1-D int64 copies."""
    arrs = np.broadcast_arrays(*[np.asarray(a) for a in arrays])
    return arrs[0].shape, [np.ascontiguousarray(a, dtype=np.int64).reshape(-1) for a in arrs]
