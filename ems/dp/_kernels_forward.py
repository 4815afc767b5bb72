"""DP kernels after the backward sweep of a stage (:mod:`ems.dp._kernels`): the level-set
extension along an axis and the forward pass's candidate evaluation."""

from __future__ import annotations

import os

# Idle OpenMP workers sleep instead of spinning, unless the user chose otherwise (before numba
# first loads libgomp): see ems.dp._kernels.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402
from numba import njit, prange  # noqa: E402

from ems.dp._kernel_common import _FEASIBLE, _TOL, _clip, _search  # noqa: E402


@njit(parallel=True, fastmath=False, cache=True, nogil=True)
def extend_axis(J_in, F_in, J_out, F_out, outer, n, inner, threads):
    """Nearest-feasible extension along one axis (as ``ems.dp.grid._extend_from_feasible``).

    The tables are flat views of C-ordered arrays shaped ``(outer, n, inner)``; every node takes
    ``J_in`` of the nearest node with ``F_in`` set along its line (ties to the lower index, its
    own value if the line has none); ``F_out`` is ``F_in`` gathered the same way. Lines are
    processed in blocks of adjacent columns (contiguous inner loops), in parallel.
    """
    per_outer = max(1, min(inner, (2 * threads + outer - 1) // outer))
    width = (inner + per_outer - 1) // per_outer
    for item in prange(outer * per_outer):
        o = item // per_outer
        c0 = (item - o * per_outer) * width
        c1 = min(inner, c0 + width)
        if c0 >= c1:
            continue
        w = c1 - c0
        nxt = np.empty((n, w), np.int64)
        lastf = np.empty(w, np.int64)
        k = np.empty(w, np.int64)
        first = o * n * inner + c0
        for i in range(w):
            k[i] = n
            lastf[i] = -1
        for t in range(n - 1, -1, -1):
            row = first + t * inner
            for i in range(w):
                if F_in[row + i]:
                    k[i] = t
                nxt[t, i] = k[i]
        for t in range(n):
            row = first + t * inner
            for i in range(w):
                if F_in[row + i]:
                    lastf[i] = t
                la = lastf[i]
                nx = nxt[t, i]
                if la >= 0 and (nx >= n or t - la <= nx - t):
                    src = la
                elif nx < n:
                    src = nx
                else:
                    src = t
                J_out[row + i] = J_in[first + src * inner + i]
                F_out[row + i] = F_in[first + src * inner + i]


@njit(cache=True, fastmath=False, nogil=True)
def _interpolate(table, base, cstride, cweight, m):
    """Multilinear interpolation of a flat table at one point (as
    ``_GridInterpolator.interpolate``): ``m`` continuous corners with strides ``cstride[:m]``
    and upper-node weights ``cweight[:m]``, in ``itertools.product((0, 1), repeat=m)`` order."""
    if m == 1:
        lo = table[base]
        return lo + cweight[0] * (table[base + cstride[0]] - lo)
    result = 0.0
    for c in range(1 << m):
        offset = 0
        weight = 1.0
        for r in range(m):
            if (c >> (m - 1 - r)) & 1:
                offset += cstride[r]
                weight = weight * cweight[r]
            else:
                weight = weight * (1.0 - cweight[r])
        result = result + weight * table[base + offset]
    return result


@njit(cache=True, fastmath=False, nogil=True)
def forward_candidates(
    xs, cost, bad, gsize, uniform, discrete, g0, inv_h, gpts, goff, tstride, L_table, J_table
):
    """Pick the forward-pass control among ``len(cost)`` candidates (as ``ems.dp.grid._forward``).

    ``xs[a, j]``: next value of state ``a`` for candidate ``j``; ``L_table`` and ``J_table`` are
    the flat float32 tables of the next stage. Returns ``(j, any_feasible)`` where ``j`` is the
    first minimiser of the cost over the level-feasible candidates (numpy ``argmin``).
    """
    n = gsize.shape[0]
    nu = cost.shape[0]
    cstride = np.empty(n, np.int64)
    cweight = np.empty(n, np.float64)
    best = 0
    best_val = np.inf
    any_ok = False
    for j in range(nu):
        cj = cost[j]
        val = np.inf
        if not bad[j] and np.isfinite(cj):
            base = 0
            m = 0
            outside = False
            for a in range(n):
                v = xs[a, j]
                if uniform[a]:
                    pos = (v - g0[a]) * inv_h[a]
                else:
                    pos = _search(gpts, goff[a], gsize[a], v)
                na = gsize[a]
                if not (pos >= -_TOL and pos <= na - 1 + _TOL):
                    outside = True
                    break
                if discrete[a]:
                    i = np.int64(_clip(np.rint(pos), na - 1.0))
                else:
                    pos = _clip(pos, na - 1.0)
                    i = min(np.int64(pos), na - 2)
                    cstride[m] = tstride[a]
                    cweight[m] = pos - i
                    m += 1
                base += i * tstride[a]
            if not outside:
                Lj = _interpolate(L_table, base, cstride, cweight, m)
                if Lj <= _FEASIBLE:
                    any_ok = True
                    val = cj + _interpolate(J_table, base, cstride, cweight, m)
        if j == 0 or val < best_val:
            best = j
            best_val = val
    return best, any_ok
