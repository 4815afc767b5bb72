"""The battery step, written once: OCV-R current with its limits, Coulomb counting, SOC ceiling.

Every consumer goes through these functions: :meth:`Battery.current` / :meth:`Battery.step` and
the backward and forward simulation (through them), the energy-management problem
(:meth:`ems.problem.EnergyProblem.advance`), the regeneration spill of a run, the compiled
strategy loop (:mod:`ems._fast_loop`), the DP stage model and the recharge energy. The scalar
functions are numba ``njit(inline="always")`` functions, so compiled loops inline them; the
numpy side calls the array loops at the bottom (compiled as well), never a re-written formula.

Conventions (SI): terminal power ``p`` positive = discharge; current the same sign; the battery
tables (OCV and the two resistances) are read by the caller at the SOC (numpy ``interp`` on the
numpy side, :func:`interp` in compiled loops) so that a DP grid reads them once per SOC node.
``lim`` is :meth:`Battery.kernel_limits`: ``(i_dis, i_chg, p_dis, p_chg, v_min, v_max, tol)``.
"""

from __future__ import annotations

import numpy as np

from drivelines.components._jit import njit

__all__ = ["SOC_FLOOR_TOL", "advance", "advance_many", "ceiling", "current", "current_many",
           "interp", "soc_rate", "soc_rate_many"]

#: Slack on the SOC floor of the energy-management step (as it has always been).
SOC_FLOOR_TOL = 1e-12


@njit(cache=True, inline="always")
def interp(x, xp, fp):
    """``np.interp`` for one scalar (clamped ends), without array allocation (compiled loops)."""
    n = xp.size
    if x <= xp[0]:
        return fp[0]
    if x >= xp[n - 1]:
        return fp[n - 1]
    lo, hi = 0, n - 1
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    w = (x - xp[lo]) / (xp[hi] - xp[lo])
    return fp[lo] + w * (fp[hi] - fp[lo])


@njit(cache=True, inline="always")
def current(soc, ocv, r_dis, r_chg, p, lim):
    """Current [A] and feasibility of terminal power ``p`` [W] at open-circuit voltage ``ocv``.

    ``I = 2 P / (OCV + sqrt(OCV^2 - 4 R P))``, ``R = r_dis`` for ``P >= 0`` else ``r_chg``; no
    real root: the maximum-power current ``OCV / (2 R)`` (infeasible). Feasible when the root
    exists, ``p`` and ``soc`` are finite and current, power and terminal voltage are within
    ``lim`` (relative slack ``lim[6]``). The returned current is finite.
    """
    # written without data-dependent branches (selects and non-short-circuit logic), so that
    # a compiled grid loop that inlines it vectorises (the DP stage model)
    r = r_dis if p >= 0 else r_chg
    disc = ocv * ocv - 4.0 * r * p
    solvable = disc >= 0
    i_root = 2.0 * p / (ocv + np.sqrt(max(disc, 0.0)))
    i_maxpower = ocv / (2.0 * max(r, 1e-300)) if r > 0 else 0.0
    i = i_root if solvable else i_maxpower
    v = ocv - r * i
    tol = lim[6]
    ok = (solvable & np.isfinite(p) & np.isfinite(soc)
          & (i <= lim[0] * (1 + tol)) & (-i <= lim[1] * (1 + tol))
          & (p <= lim[2] * (1 + tol)) & (-p <= lim[3] * (1 + tol))
          & (v >= lim[4] * (1 - tol)) & (v <= lim[5] * (1 + tol)))
    return (i if np.isfinite(i) else 0.0), ok


@njit(cache=True, inline="always")
def soc_rate(i, eta_c, cap_ah):
    """Coulomb counting: ``d soc / dt`` [1/s] for current ``i`` [A] (``eta_c`` on charge)."""
    eta = eta_c if i < 0 else 1.0
    return -eta * i / (3600.0 * cap_ah)


@njit(cache=True, inline="always")
def ceiling(soc, soc_raw, soc_max):
    """SOC after the ceiling rule: above ``soc_max`` the SOC stays (regeneration spilled).

    Returns ``(soc_next, over)``; ``soc_raw - soc_next`` is the spilled charge (SOC units).
    """
    over = soc_raw > soc_max
    return (max(soc_max, soc) if over else soc_raw), over


@njit(cache=True, inline="always")
def advance(soc, ocv, r_dis, r_chg, p_apu, demand, dt, lim, eta_c, cap_ah, soc_min, soc_max):
    """One energy-management step of the battery for an APU output ``p_apu`` [W].

    Battery power ``demand - p_apu``; SOC by Coulomb counting, held at ``soc_max`` when it
    would rise above it. Feasible when :func:`current` is, the engine does not charge above the
    ceiling (``p_apu > 0`` while over) and the SOC stays at or above ``soc_min``.

    Returns ``(soc_next, p_batt, feasible, spilled_soc)``.
    """
    p_batt = demand - p_apu
    i, ok = current(soc, ocv, r_dis, r_chg, p_batt, lim)
    soc_raw = soc + soc_rate(i, eta_c, cap_ah) * dt
    soc_next, over = ceiling(soc, soc_raw, soc_max)
    feasible = ok & ((not over) | (not p_apu > 0)) & (soc_next >= soc_min - SOC_FLOOR_TOL)
    return soc_next, p_batt, feasible, (soc_raw - soc_next) if over else 0.0


# --- array loops for the numpy side (1-D, equal lengths; callers broadcast and ravel) -----------
@njit(cache=True)
def current_many(soc, ocv, r_dis, r_chg, p, lim):
    """:func:`current` element by element."""
    n = p.size
    i_out = np.empty(n)
    ok_out = np.empty(n, dtype=np.bool_)
    for k in range(n):
        i_out[k], ok_out[k] = current(soc[k], ocv[k], r_dis[k], r_chg[k], p[k], lim)
    return i_out, ok_out


@njit(cache=True)
def soc_rate_many(i, eta_c, cap_ah):
    """:func:`soc_rate` element by element."""
    out = np.empty(i.size)
    for k in range(i.size):
        out[k] = soc_rate(i[k], eta_c, cap_ah)
    return out


@njit(cache=True)
def advance_many(soc, ocv, r_dis, r_chg, p_apu, demand, dt, lim, eta_c, cap_ah, soc_min,
                 soc_max):
    """:func:`advance` element by element (every argument but the constants an array)."""
    n = soc.size
    soc_next = np.empty(n)
    p_batt = np.empty(n)
    ok = np.empty(n, dtype=np.bool_)
    spill = np.empty(n)
    for k in range(n):
        soc_next[k], p_batt[k], ok[k], spill[k] = advance(
            soc[k], ocv[k], r_dis[k], r_chg[k], p_apu[k], demand[k], dt[k], lim, eta_c, cap_ah,
            soc_min, soc_max)
    return soc_next, p_batt, ok, spill


def flat(*arrays):
    """Broadcast arrays together; return their shape and contiguous 1-D float copies."""
    arrs = np.broadcast_arrays(*[np.asarray(a, dtype=float) for a in arrays])
    shape = arrs[0].shape
    return shape, [np.ascontiguousarray(a).reshape(-1) for a in arrs]
