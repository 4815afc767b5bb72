"""Numba kernels of :mod:`ems.dp.grid` (``backend="numba"``).

Each kernel reproduces, operation for operation, the numpy reference path of :mod:`ems.dp.grid`
(``fastmath=False``, the same order of floating-point operations), so both backends give the
same cost-to-go, level sets and controls.

Conventions shared by the kernels (see ``ems.dp.grid._KernelGrid`` and ``ems.dp.grid._strided``):

* the model outputs are read in place: for control ``j`` at the grid point with multi-index
  ``i_0 .. i_{n-1}``, an output's value sits at ``j * s[0] + sum_a i_a * s[a + 1]`` of its
  flat buffer, with element strides ``s`` that are 0 along broadcast axes (broadcast outputs
  are never materialised); the buffers are passed by address, so that one compiled signature
  serves any number of states;
* per state axis ``a``: ``gsize[a]`` nodes, ``uniform[a]`` (then ``g0[a]`` and ``inv_h[a]``
  locate directly), otherwise ``gpts[goff[a]:goff[a] + gsize[a]]`` is searched;
  ``discrete[a]`` axes are rounded to a node, the others interpolated;
* the cost-to-go and level-set tables are flat, in the *kernel layout*: the grid with the
  sweep axis moved last (contiguous); ``tstride[a]`` is the flat stride of axis ``a`` there.
"""

from __future__ import annotations

import os

# Idle OpenMP workers sleep instead of spinning, unless the user chose otherwise (before numba
# first loads libgomp). The backward pass alternates the user's numpy model (main thread) with
# parallel kernels; spinning workers (libgomp's default for 300 000 spins) compete with the
# model for the cores, which on a loaded 2-core machine made the pass several times slower.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402
from numba import njit, prange  # noqa: E402

from ems.dp._kernel_common import (  # noqa: E402
    _FEASIBLE,
    _TOL,
    _U,
    _UNREACHABLE,
    _buffer,
    _clip,
    _extend_line,
    _flags,
    _search,
)
from ems.dp._kernels_forward import extend_axis, forward_candidates  # noqa: E402


@njit(cache=True, fastmath=False, nogil=True)
def _locate_const(
    ptrs, spans, roff, strides, j, gsize, uniform, discrete, g0, inv_h, gpts, goff, tstride
):
    """Flat table offset of the (line-constant) discrete next states of control ``j``, or -1 if
    one of them is outside its grid (or NaN)."""
    base = 0
    for a in range(gsize.shape[0]):
        if not discrete[a]:
            continue
        v = _buffer(ptrs, spans, a)[roff[a] + j * strides[a, 0]]
        if uniform[a]:
            pos = (v - g0[a]) * inv_h[a]
        else:
            pos = _search(gpts, goff[a], gsize[a], v)
        if not (pos >= -_TOL and pos <= gsize[a] - 1 + _TOL):
            return -1
        base += np.int64(_clip(np.rint(pos), gsize[a] - 1.0)) * tstride[a]
    return base


@njit(cache=True, fastmath=False, nogil=True)
def _line_uniform(x, o, s, base_c, cj, T, na, x0, ih, L_next, J_next, L_min, J_min, first):
    """Fused sweep of one control along a line: the thesis case.

    One interpolated axis with a uniform grid (``na`` nodes from ``x0``, ``1 / step = ih``), the
    sweep axis, contiguous in the tables (stride 1, the kernel layout); its next value at point
    ``t`` is ``x[o + t * s]``; the other (discrete) next states and the stage cost ``cj`` are
    constant along the line (``base_c``: their flat table offset). Updates the running minima
    ``L_min`` (level) and ``J_min`` (cost over the level-feasible controls), or sets them for
    the ``first`` control. Unsigned indices (no wrap-around test), no branch on the data.
    """
    hi = na - 1.0
    hi_tol = na - 1 + _TOL
    for t in range(T):
        pos = (x[_U(o + t * s)] - x0) * ih
        ok = (pos >= -_TOL) & (pos <= hi_tol)
        pos = _clip(pos, hi)
        i = min(np.int64(pos), na - 2)
        w = pos - i
        b = base_c + i
        lo = L_next[_U(b)]
        Lj = lo + w * (L_next[_U(b + 1)] - lo)
        Lj = Lj if ok else np.inf
        lo = J_next[_U(b)]
        total = (lo + w * (J_next[_U(b + 1)] - lo)) + cj
        total = total if Lj <= _FEASIBLE else np.inf
        if first:
            L_min[_U(t)] = Lj
            J_min[_U(t)] = total
        else:
            lm = L_min[_U(t)]
            L_min[_U(t)] = Lj if Lj < lm else lm
            jm = J_min[_U(t)]
            J_min[_U(t)] = total if total < jm else jm


@njit(cache=True, fastmath=False, nogil=True)
def _fused_uniform_line(
    ptrs,
    spans,
    roff,
    strides,
    n_controls,
    ax,
    T,
    p0,
    tst,
    extend,
    cost,
    bad,
    gsize,
    uniform,
    discrete,
    g0,
    inv_h,
    gpts,
    goff,
    tstride,
    L_next,
    J_next,
    L_out,
    J_out,
    J_ext,
    L_store,
    J_store,
    L_min,
    J_min,
    nxt,
    valid,
    bases,
):
    """A line of the thesis case (see :func:`_line_uniform`), stage values and extension
    included; the first admissible control sets the running minima."""
    n = gsize.shape[0]
    n_valid = 0
    for j in range(n_controls):
        base_c = _locate_const(
            ptrs, spans, roff, strides, j, gsize, uniform, discrete, g0, inv_h, gpts, goff, tstride
        )
        cj = cost[roff[n] + j * strides[n, 0]]
        if base_c < 0 or bad[roff[n + 1] + j * strides[n + 1, 0]] != 0 or not np.isfinite(cj):
            continue
        valid[n_valid] = j
        bases[n_valid] = base_c
        n_valid += 1
    if n_valid == 0:
        for t in range(T):
            L_min[t] = np.inf
            J_min[t] = np.inf
    x = _buffer(ptrs, spans, ax)
    s = strides[ax, ax + 1]
    na = gsize[ax]
    x0 = g0[ax]
    ih = inv_h[ax]
    for q in range(n_valid):
        j = valid[q]
        o = roff[ax] + j * strides[ax, 0]
        cj = cost[roff[n] + j * strides[n, 0]]
        _line_uniform(x, o, s, bases[q], cj, T, na, x0, ih, L_next, J_next, L_min, J_min, q == 0)
    _finish_line(L_min, J_min, nxt, T, p0, tst, L_out, J_out, J_ext, L_store, J_store, extend)


@njit(cache=True, fastmath=False, nogil=True)
def _line_one_axis(
    x,
    o,
    s,
    a,
    base_c,
    cost,
    oc,
    sc,
    bad,
    ob,
    sb,
    T,
    gsize,
    uniform,
    g0,
    inv_h,
    gpts,
    goff,
    tstride,
    L_next,
    J_next,
    L_min,
    J_min,
):
    """Fused sweep of one control along a line with a single interpolated axis ``a``.

    The other (discrete) next states are constant along the line and located in ``base_c``;
    ``x[o + t * s]`` is the next value of state ``a``, ``cost[oc + t * sc]`` the stage cost and
    ``bad[ob + t * sb]`` the infeasible flag at point ``t`` of the line. Updates the running
    minima ``L_min`` (level) and ``J_min`` (cost over level-feasible controls). (The common
    uniform-grid, line-constant-cost case is :func:`_line_uniform`.)
    """
    na = gsize[a]
    ts = tstride[a]
    hi = na - 1.0
    hi_tol = na - 1 + _TOL
    x0 = g0[a]
    ih = inv_h[a]
    uni = uniform[a]
    go = goff[a]
    for t in range(T):
        cj = cost[_U(oc + t * sc)]
        v = x[_U(o + t * s)]
        if uni:
            pos = (v - x0) * ih
        else:
            pos = _search(gpts, go, na, v)
        ok = (bad[_U(ob + t * sb)] == 0) & np.isfinite(cj) & (pos >= -_TOL) & (pos <= hi_tol)
        pos = _clip(pos, hi)
        i = min(np.int64(pos), na - 2)
        w = pos - i
        b = base_c + i * ts
        lo = L_next[_U(b)]
        Lj = lo + w * (L_next[_U(b + ts)] - lo)
        Lj = Lj if ok else np.inf
        lm = L_min[_U(t)]
        L_min[_U(t)] = Lj if Lj < lm else lm
        lo = J_next[_U(b)]
        total = (lo + w * (J_next[_U(b + ts)] - lo)) + cj
        total = total if Lj <= _FEASIBLE else np.inf
        jm = J_min[_U(t)]
        J_min[_U(t)] = total if total < jm else jm


# long: the phase loop of a general line (numba); the arguments take a line each
@njit(cache=True, fastmath=False, nogil=True)
def _line_generic(
    ptrs,
    spans,
    roff,
    strides,
    j,
    ax,
    T,
    cost,
    bad,
    gsize,
    uniform,
    discrete,
    g0,
    inv_h,
    gpts,
    goff,
    tstride,
    L_next,
    J_next,
    L_min,
    J_min,
    ok,
    cst,
    base,
    wts,
    wt,
    cstride,
    accL,
    accJ,
):
    """Sweep of control ``j`` along a line (axis ``ax``), any number of interpolated axes.

    Phases over the line (locate each axis, interpolate both tables at every corner, select),
    each a simple loop; the scratch arrays hold ``T`` values per line.
    """
    n = gsize.shape[0]
    oc = roff[n] + j * strides[n, 0]
    sc = strides[n, ax + 1]
    ob = roff[n + 1] + j * strides[n + 1, 0]
    sb = strides[n + 1, ax + 1]
    for t in range(T):
        cj = cost[oc + t * sc]
        ok[t] = (bad[ob + t * sb] == 0) & np.isfinite(cj)
        cst[t] = cj
        base[t] = 0
    m = 0
    for a in range(n):
        x = _buffer(ptrs, spans, a)
        o = roff[a] + j * strides[a, 0]
        s = strides[a, ax + 1]
        na = gsize[a]
        hi = na - 1.0
        hi_tol = na - 1 + _TOL
        ts = tstride[a]
        for t in range(T):
            v = x[o + t * s]
            if uniform[a]:
                pos = (v - g0[a]) * inv_h[a]
            else:
                pos = _search(gpts, goff[a], na, v)
            ok[t] = ok[t] & (pos >= -_TOL) & (pos <= hi_tol)
            if discrete[a]:
                base[t] += np.int64(_clip(np.rint(pos), hi)) * ts
            else:
                pos = _clip(pos, hi)
                i = min(np.int64(pos), na - 2)
                wts[m, t] = pos - i
                base[t] += i * ts
        if not discrete[a]:
            cstride[m] = ts
            m += 1
    # interpolate both tables at every point (indices are valid even where not ok)
    if m == 1:
        s0 = cstride[0]
        for t in range(T):
            b = base[t]
            w = wts[0, t]
            lo = L_next[b]
            accL[t] = lo + w * (L_next[b + s0] - lo)
            lo = J_next[b]
            accJ[t] = lo + w * (J_next[b + s0] - lo)
    elif m == 0:
        for t in range(T):
            accL[t] = L_next[base[t]]
            accJ[t] = J_next[base[t]]
    else:
        for t in range(T):
            accL[t] = 0.0
            accJ[t] = 0.0
        for corner in range(1 << m):
            offset = 0
            for t in range(T):
                wt[t] = 1.0
            for r in range(m):
                if (corner >> (m - 1 - r)) & 1:
                    offset += cstride[r]
                    for t in range(T):
                        wt[t] = wt[t] * wts[r, t]
                else:
                    for t in range(T):
                        wt[t] = wt[t] * (1.0 - wts[r, t])
            for t in range(T):
                b = base[t] + offset
                accL[t] = accL[t] + wt[t] * L_next[b]
                accJ[t] = accJ[t] + wt[t] * J_next[b]
    for t in range(T):
        Lj = accL[t] if ok[t] else np.inf
        L_min[t] = Lj if Lj < L_min[t] else L_min[t]
        total = accJ[t] + cst[t] if Lj <= _FEASIBLE else np.inf
        J_min[t] = total if total < J_min[t] else J_min[t]


@njit(cache=True, fastmath=False, nogil=True)
def _one_axis_lines(discrete, strides, ax):
    """Whether a line along ``ax`` moves one interpolated axis only: ``ax`` is the only
    continuous axis and no discrete next state varies along it."""
    n = discrete.shape[0]
    n_cont = 0
    for a in range(n):
        if not discrete[a]:
            n_cont += 1
    fused = n_cont == 1 and not discrete[ax]
    for a in range(n):
        if discrete[a] and strides[a, ax + 1] != 0:
            fused = False
    return fused


@njit(cache=True, fastmath=False, nogil=True)
def _line_start(line, ax, gsize, tstride, strides, idx, roff):
    """Flat table index of the first point of line ``line`` (axis ``ax`` at 0); fills its
    multi-index ``idx`` (C order) and each model output's offset ``roff`` there."""
    n = gsize.shape[0]
    rem = line
    for a in range(n - 1, -1, -1):
        if a == ax:
            idx[a] = 0
        else:
            idx[a] = rem % gsize[a]
            rem //= gsize[a]
    p0 = np.int64(0)
    for a in range(n):
        p0 += idx[a] * tstride[a]
    for q in range(n + 2):
        o = 0
        for a in range(n):
            o += idx[a] * strides[q, a + 1]
        roff[q] = o
    return p0


# long: one numba prange loop nest (parallel chunks of lines); its 22 buffer/grid arguments
# take a line each and the docstring 25, the code itself is under 100 lines
@njit(parallel=True, fastmath=False, cache=True, nogil=True)
def backward_step(
    ptrs,
    spans,
    strides,
    n_controls,
    gsize,
    uniform,
    discrete,
    g0,
    inv_h,
    gpts,
    goff,
    tstride,
    L_next,
    J_next,
    L_out,
    J_out,
    J_ext,
    L_store,
    J_store,
    ax,
    extend,
    n_chunks,
):
    """One backward DP stage, fused over controls (``ems.dp.grid._NumpyStages.run``).

    For every grid point: locate each control's next state, reject out-of-grid and infeasible
    controls, interpolate the level set ``L_next`` and the (extended) cost-to-go ``J_next``,
    keep the minimum level and the minimum cost over the level-feasible controls. Writes the
    stage's level set ``L_out`` and cost-to-go ``J_out`` (float64, for the next stage; ``J_out``
    only without ``extend``) and their float32 copies ``L_store``/``J_store``.

    The model's outputs are flat buffers given by address ``ptrs[q]`` and length ``spans[q]``:
    the next value of each state (float64), then the stage cost (float64), then the infeasible
    flags (one byte each); ``strides`` has one row per buffer and ``n + 1`` columns (the control
    axis, then the state axes; 0 along broadcast axes).
    The grid is swept in lines along axis ``ax``; ``n_chunks`` groups of lines run in
    parallel. With one interpolated axis whose discrete partners stay constant along the line
    (the thesis case: SOC interpolated, engine speed shifted), each control is one fused loop
    along the line; otherwise the line goes through phases (:func:`_line_generic`).

    ``extend``: ``ax`` is the only interpolated axis, and ``J_ext`` receives the stage's
    cost-to-go extended from the nearest feasible node along the line
    (``ems.dp.grid._extend_from_feasible``) for the next stage; otherwise ``J_ext`` is not touched.
    """
    n = gsize.shape[0]
    cost = _buffer(ptrs, spans, n)
    bad = _flags(ptrs, spans, n + 1)
    T = gsize[ax]
    tst = tstride[ax]
    P = L_out.shape[0]
    n_lines = P // T
    fused = _one_axis_lines(discrete, strides, ax)
    # cost and feasibility constant along the lines: one value per line and control
    const_cost = strides[n, ax + 1] == 0 and strides[n + 1, ax + 1] == 0
    chunk = (n_lines + n_chunks - 1) // n_chunks
    for c in prange(n_chunks):
        first = c * chunk
        last = min(n_lines, first + chunk)
        if first >= last:
            continue
        idx = np.empty(n, np.int64)
        roff = np.empty(n + 2, np.int64)
        L_min = np.empty(T, np.float64)
        J_min = np.empty(T, np.float64)
        nxt = np.empty(T, np.int64)
        if fused:
            m1 = 1
        else:
            m1 = T
        ok = np.empty(m1, np.bool_)
        cst = np.empty(m1, np.float64)
        base = np.empty(m1, np.int64)
        wts = np.empty((n, m1), np.float64)
        wt = np.empty(m1, np.float64)
        accL = np.empty(m1, np.float64)
        accJ = np.empty(m1, np.float64)
        cstride = np.empty(n, np.int64)
        valid = np.empty(n_controls, np.int64)
        bases = np.empty(n_controls, np.int64)
        for line in range(first, last):
            p0 = _line_start(line, ax, gsize, tstride, strides, idx, roff)
            if fused and const_cost and uniform[ax] and tst == 1 and extend:
                # the thesis case: each admissible control in one fused loop
                _fused_uniform_line(
                    ptrs,
                    spans,
                    roff,
                    strides,
                    n_controls,
                    ax,
                    T,
                    p0,
                    tst,
                    extend,
                    cost,
                    bad,
                    gsize,
                    uniform,
                    discrete,
                    g0,
                    inv_h,
                    gpts,
                    goff,
                    tstride,
                    L_next,
                    J_next,
                    L_out,
                    J_out,
                    J_ext,
                    L_store,
                    J_store,
                    L_min,
                    J_min,
                    nxt,
                    valid,
                    bases,
                )
                continue
            for t in range(T):
                L_min[t] = np.inf
                J_min[t] = np.inf
            for j in range(n_controls):
                if fused:
                    base_c = _locate_const(
                        ptrs,
                        spans,
                        roff,
                        strides,
                        j,
                        gsize,
                        uniform,
                        discrete,
                        g0,
                        inv_h,
                        gpts,
                        goff,
                        tstride,
                    )
                    if base_c < 0:  # a discrete next state is outside its grid
                        continue
                    _line_one_axis(
                        _buffer(ptrs, spans, ax),
                        roff[ax] + j * strides[ax, 0],
                        strides[ax, ax + 1],
                        ax,
                        base_c,
                        cost,
                        roff[n] + j * strides[n, 0],
                        strides[n, ax + 1],
                        bad,
                        roff[n + 1] + j * strides[n + 1, 0],
                        strides[n + 1, ax + 1],
                        T,
                        gsize,
                        uniform,
                        g0,
                        inv_h,
                        gpts,
                        goff,
                        tstride,
                        L_next,
                        J_next,
                        L_min,
                        J_min,
                    )
                else:
                    _line_generic(
                        ptrs,
                        spans,
                        roff,
                        strides,
                        j,
                        ax,
                        T,
                        cost,
                        bad,
                        gsize,
                        uniform,
                        discrete,
                        g0,
                        inv_h,
                        gpts,
                        goff,
                        tstride,
                        L_next,
                        J_next,
                        L_min,
                        J_min,
                        ok,
                        cst,
                        base,
                        wts,
                        wt,
                        cstride,
                        accL,
                        accJ,
                    )
            _finish_line(
                L_min, J_min, nxt, T, p0, tst, L_out, J_out, J_ext, L_store, J_store, extend
            )


@njit(cache=True, fastmath=False, nogil=True)
def _finish_line(L_min, J_min, nxt, T, p0, tst, L_out, J_out, J_ext, L_store, J_store, extend):
    """Final values of a line (``L = min(L, 1e9)``; reachable: ``L <= 0``, else ``J = 0``),
    written at ``p0 + t * tst`` (``J_out`` only without ``extend``), then the extension
    (:func:`_extend_line`) with ``extend``."""
    f_first = np.int64(T)
    f_last = np.int64(-1)
    count = np.int64(0)
    for t in range(T):
        Lm = L_min[_U(t)]
        Lm = Lm if Lm < _UNREACHABLE else _UNREACHABLE
        Jm = J_min[_U(t)]
        reach = np.isfinite(Jm)
        Lr = Lm if Lm < 0.0 else 0.0
        Lm = Lr if reach else Lm
        Jm = Jm if reach else 0.0
        J_min[_U(t)] = Jm
        p = _U(p0 + t * tst)
        L_out[p] = Lm
        L_store[p] = np.float32(Lm)
        J_store[p] = np.float32(Jm)
        feasible = Lm <= _FEASIBLE
        f_first = t if feasible and f_first == T else f_first
        f_last = t if feasible else f_last
        count += feasible
    if not extend:
        for t in range(T):
            J_out[_U(p0 + t * tst)] = J_min[_U(t)]
        return
    _extend_line(L_out, J_min, nxt, T, p0, tst, J_ext, f_first, f_last, count)


__all__ = ["backward_step", "extend_axis", "forward_candidates"]
