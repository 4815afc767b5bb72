"""Primitives shared by the DP kernels (:mod:`ems.dp._kernels`): buffer access by address,
grid search, clipping, the level-set extension of one line, and the shared tolerances."""

from __future__ import annotations

import os

# Idle OpenMP workers sleep instead of spinning, unless the user chose otherwise (before numba
# first loads libgomp): see ems.dp._kernels.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402

from drivelines.components import _jit  # noqa: E402

_jit.configure_cache(__file__)  # where the compiled kernels are cached (before numba)
from numba import carray, njit, types  # noqa: E402
from numba.extending import intrinsic  # noqa: E402

#: Level-set values at or below this count as feasible (grid units); as in ems.dp.grid.
_FEASIBLE = 1e-6
#: Level-set value of states from which no control is admissible at all; as in ems.dp.grid.
_UNREACHABLE = 1e9
_TOL = 1e-9
#: Unsigned index cast: numba skips the negative-index wrap-around for unsigned indices.
_U = np.uint64


def _pointer_intrinsic(dtype):
    @intrinsic
    def address_as_pointer(typingctx, address):
        """``(dtype *) address``: the model's buffers reach the kernels as addresses, so one
        compiled signature serves any number of states and any array flags."""
        if not isinstance(address, types.Integer):
            return None
        sig = types.CPointer(dtype)(address)

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

        return sig, codegen

    return address_as_pointer


_as_f64 = _pointer_intrinsic(types.float64)
_as_u8 = _pointer_intrinsic(types.uint8)


@njit(cache=True, fastmath=False, nogil=True)
def _buffer(ptrs, spans, q):
    """Model buffer ``q`` (a state's next values, or the cost) as a flat float64 array."""
    return carray(_as_f64(ptrs[q]), (spans[q],))


@njit(cache=True, fastmath=False, nogil=True)
def _flags(ptrs, spans, q):
    """Model buffer ``q`` (the infeasible flags, one byte each) as a flat uint8 array."""
    return carray(_as_u8(ptrs[q]), (spans[q],))


@njit(cache=True, fastmath=False, nogil=True)
def _search(gpts, o, n, v):
    """Fractional position of ``v`` on a non-uniform grid ``gpts[o:o + n]``.

    As ``_GridInterpolator.locate``: ``searchsorted(side="right") - 1`` clipped to
    ``[0, n - 2]``, then the fraction within that cell.
    """
    lo, hi = 0, n
    while lo < hi:
        mid = (lo + hi) >> 1
        if gpts[o + mid] <= v:
            lo = mid + 1
        else:
            hi = mid
    idx = lo - 1
    if idx < 0:
        idx = 0
    elif idx > n - 2:
        idx = n - 2
    return idx + (v - gpts[o + idx]) / (gpts[o + idx + 1] - gpts[o + idx])


@njit(cache=True, fastmath=False, nogil=True, inline="always")
def _clip(v, hi):
    """``fmax(fmin(v, hi), 0)``: NaN maps to ``hi`` (as numpy's fmin/fmax), never an index
    outside the grid."""
    v = v if v < hi else hi
    return v if v > 0.0 else 0.0


@njit(cache=True, fastmath=False, nogil=True)
def _extend_line(L_out, J_line, nxt, T, p0, tst, J_ext, f_first, f_last, count):
    """``J_ext`` along a line: the cost-to-go ``J_line`` extended from the nearest feasible node
    (``L_out <= _FEASIBLE``; ties to the lower index, a line without feasible node unchanged;
    as ``ems.dp.grid._extend_from_feasible``). ``f_first``, ``f_last``, ``count``: first and last
    feasible node and their number."""
    if count == 0:
        f_first, f_last = 0, T - 1
    if count == 0 or count == f_last - f_first + 1:
        # no holes (the usual case): nodes outside [first, last] take the nearest end
        for t in range(T):
            src = t if t > f_first else f_first
            src = src if src < f_last else f_last
            J_ext[_U(p0 + t * tst)] = J_line[_U(src)]
        return
    k = T
    for t in range(T - 1, -1, -1):
        k = t if L_out[_U(p0 + t * tst)] <= _FEASIBLE else k
        nxt[_U(t)] = k
    lastf = -1
    for t in range(T):
        nx = nxt[_U(t)]
        lastf = t if nx == t else lastf  # nx == t: node t is feasible
        up = nx if nx < T else t
        src = lastf if lastf >= 0 and (nx >= T or t - lastf <= nx - t) else up
        J_ext[_U(p0 + t * tst)] = J_line[_U(src)]
