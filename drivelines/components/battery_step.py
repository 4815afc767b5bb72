"""The battery step, written once: OCV-R current with its limits, Coulomb counting, SOC ceiling.

Every consumer goes through these functions: :meth:`Battery.current`, :meth:`Battery.step`,
:meth:`Battery.advance` and, through them, the backward and forward simulation, the recharge
energy, the energy-management problem (:meth:`ems.strategies.problem.EnergyProblem.advance`) and the
regeneration spill of a run; compiled, the strategy loop (:mod:`ems.strategies._fast_loop`) and the DP
stage model. One source serves both: called on arrays the functions are vectorised numpy,
referenced from numba code they compile scalar by scalar (see :mod:`drivelines.components._jit`).

Conventions (SI): terminal power ``p`` positive = discharge, current the same sign; the battery
tables (OCV and the two resistances) are read by the caller at the SOC (``np.interp`` on the
numpy side, ``ems.strategies._fast_loop._interp`` in compiled loops) so that a DP grid reads them once
per SOC node.
``lim`` is :meth:`Battery.kernel_limits`: ``(i_dis, i_chg, p_dis, p_chg, v_min, v_max, tol)``.
"""

from __future__ import annotations

import numpy as np

from drivelines.components._jit import jitable, sel

__all__ = [
    "SOC_FLOOR_TOL",
    "advance",
    "ceiling",
    "current",
    "battery_side",
    "power_window",
    "settle",
    "soc_rate",
]

#: Slack on the SOC floor of the energy-management step (as it has always been).
SOC_FLOOR_TOL = 1e-12

#: Relative margin the plant keeps inside the battery's limits when it clips a step to them
#: (:func:`settle`), so that the clipped step passes :func:`advance`'s checks after rounding.
_CLIP_MARGIN = 1e-9


@jitable
def current(soc, ocv, r_dis, r_chg, p, lim):
    """Current [A] and feasibility of terminal power ``p`` [W] at open-circuit voltage ``ocv``.

    ``I = 2 P / (OCV + sqrt(OCV^2 - 4 R P))`` with ``R = r_dis`` for ``P >= 0`` else ``r_chg``
    (the smaller root of ``R I^2 - OCV I + P = 0``); no real root: the maximum-power current
    ``OCV / (2 R)`` (infeasible). Feasible when the root exists, ``p`` and ``soc`` are finite
    and current, power and terminal voltage are within ``lim`` (relative slack ``lim[6]``).
    The returned current is finite.
    """
    # no data-dependent branches: a compiled grid loop that inlines this vectorises
    r = sel(p >= 0, r_dis, r_chg)
    disc = ocv * ocv - 4.0 * r * p
    solvable = disc >= 0
    i_root = 2.0 * p / (ocv + np.sqrt(np.maximum(disc, 0.0)))
    i_maxpower = sel(r > 0, ocv / (2.0 * np.maximum(r, 1e-300)), 0.0)
    i = sel(solvable, i_root, i_maxpower)
    v = ocv - r * i
    tol = lim[6]
    ok = (
        solvable
        & np.isfinite(p)
        & np.isfinite(soc)
        & (i <= lim[0] * (1 + tol))
        & (-i <= lim[1] * (1 + tol))
        & (p <= lim[2] * (1 + tol))
        & (-p <= lim[3] * (1 + tol))
        & (v >= lim[4] * (1 - tol))
        & (v <= lim[5] * (1 + tol))
    )
    return sel(np.isfinite(i), i, 0.0), ok


@jitable
def soc_rate(i, eta_c, cap_ah):
    """Coulomb counting: ``d soc / dt`` [1/s] for current ``i`` [A] (``eta_c`` on charge)."""
    eta = sel(i < 0, eta_c, 1.0)
    return -eta * i / (3600.0 * cap_ah)


@jitable
def ceiling(soc, soc_raw, soc_max):
    """SOC after the ceiling rule: above ``soc_max`` (the battery's upper limit) the SOC stays
    (regeneration spilled).

    Returns ``(soc_next, over)``; ``soc_raw - soc_next`` is the spilled charge (SOC units).
    """
    over = soc_raw > soc_max
    return sel(over, np.maximum(soc_max, soc), soc_raw), over


@jitable
def advance(
    soc, ocv, r_dis, r_chg, p_apu, demand, dt, lim, eta_c, cap_ah, soc_min, soc_max, soc_ceiling
):
    """One energy-management step of the battery for an APU output ``p_apu`` [W].

    Battery power ``demand - p_apu``; SOC by Coulomb counting, held at ``soc_ceiling`` (the
    battery's own upper limit) when regeneration would take it above (the excess is spilled to
    the friction brakes). Feasible when :func:`current` is, the engine does not charge the
    battery above ``soc_max`` (the charge-sustaining level: ``p_apu > 0`` while the battery
    charges and the SOC ends above it) and the SOC stays at or above ``soc_min``. Braking
    energy may take the SOC above ``soc_max``.

    Returns ``(soc_next, p_batt, feasible, spilled_soc)``.
    """
    return battery_side(
        soc,
        ocv,
        r_dis,
        r_chg,
        p_apu,
        demand - p_apu,
        dt,
        lim,
        eta_c,
        cap_ah,
        soc_min,
        soc_max,
        soc_ceiling,
    )


@jitable
def battery_side(
    soc, ocv, r_dis, r_chg, p_apu, p_batt, dt, lim, eta_c, cap_ah, soc_min, soc_max, soc_ceiling
):
    """:func:`advance` for a given battery power ``p_batt`` [W] (and the APU's ``p_apu``)."""
    i, ok = current(soc, ocv, r_dis, r_chg, p_batt, lim)
    soc_raw = soc + soc_rate(i, eta_c, cap_ah) * dt
    soc_next, over = ceiling(soc, soc_raw, soc_ceiling)
    engine_charges_above = (p_apu > 0) & (p_batt < 0) & (soc_next > soc_max)
    feasible = ok & np.logical_not(engine_charges_above) & (soc_next >= soc_min - SOC_FLOOR_TOL)
    return soc_next, p_batt, feasible, sel(over, soc_raw - soc_next, 0.0)


@jitable
def power_window(soc, ocv, r_dis, r_chg, lim, eta_c, cap_ah, dt, soc_min, soc_max, engine_on):
    """The battery powers ``(p_lo, p_hi)`` [W] a step of ``dt`` [s] from ``soc`` may take.

    ``p_hi`` (discharge) is an energy limit as well as a power limit: the current that keeps
    the SOC at or above ``soc_min`` at the end of the step, within the current, voltage and
    power limits and the maximum-power point. ``p_lo`` (charge, negative) is the charge
    current and voltage and power limits and, while the engine runs (``engine_on``), the charge
    that takes the SOC to ``soc_max`` (the engine may not charge above it). Both are a
    relative :data:`_CLIP_MARGIN` inside the limits.
    """
    keep = 1.0 - _CLIP_MARGIN
    big = np.inf
    rd = np.maximum(r_dis, 1e-300)
    rc = np.maximum(r_chg, 1e-300)
    i_energy = (soc - soc_min) * 3600.0 * cap_ah / dt
    i_volt = sel(r_dis > 0, (ocv - lim[4]) / rd, big)
    i_peak = sel(r_dis > 0, ocv / (2.0 * rd), big)
    i_hi = np.maximum(np.minimum(np.minimum(i_energy, lim[0]), np.minimum(i_volt, i_peak)), 0.0)
    i_hi = i_hi * keep
    p_hi = np.minimum(lim[2] * keep, (ocv - r_dis * i_hi) * i_hi)
    i_cvolt = sel(r_chg > 0, (lim[5] - ocv) / rc, big)
    i_cs = sel(engine_on, np.maximum(soc_max - soc, 0.0) * 3600.0 * cap_ah / (eta_c * dt), big)
    i_lo = np.maximum(np.minimum(np.minimum(lim[1], i_cvolt), i_cs), 0.0) * keep
    p_lo = -np.minimum(lim[3] * keep, (ocv + r_chg * i_lo) * i_lo)
    return np.minimum(p_lo, p_hi), p_hi


@jitable
def settle(
    soc, ocv, r_dis, r_chg, p_apu, demand, dt, lim, eta_c, cap_ah, soc_min, soc_max, soc_ceiling
):
    """The step :func:`advance` clipped into the battery's window (the plant's safety layer).

    The battery power ``demand - p_apu`` is clipped into :func:`power_window`: demand beyond
    ``p_hi`` is not delivered (the vehicle is derated by ``shortfall`` [W]); charge beyond
    ``p_lo`` is taken off the APU's output first (``curtail`` [W], the generator's output
    reduced, its fuel unchanged) and the rest, regeneration, goes to the friction brakes.
    The result stays inside the SOC window and the battery's limits (``feasible``).

    Returns ``(soc_next, p_batt, p_apu_out, shortfall, curtail, feasible, spilled_soc)``.
    """
    p_raw = demand - p_apu
    p_lo, p_hi = power_window(
        soc, ocv, r_dis, r_chg, lim, eta_c, cap_ah, dt, soc_min, soc_max, p_apu > 0
    )
    p_b = np.minimum(np.maximum(p_raw, p_lo), p_hi)
    shortfall = np.maximum(p_raw - p_b, 0.0)
    curtail = np.minimum(np.maximum(p_b - p_raw, 0.0), np.maximum(p_apu, 0.0))
    p_out = p_apu - curtail
    soc_next, p_batt, feasible, spilled = battery_side(
        soc, ocv, r_dis, r_chg, p_out, p_b, dt, lim, eta_c, cap_ah, soc_min, soc_max, soc_ceiling
    )
    return soc_next, p_batt, p_out, shortfall, curtail, feasible, spilled
