"""Compiled (numba) version of :func:`ems.simulate.simulate` for the built-in strategies.

The numpy loop in :mod:`ems.simulate` is the reference; this kernel implements the same
rules step for step (candidates, steady-state prediction, MDT, fallback, plant start/stop,
battery OCV-R with its limits, regeneration spill) for ECMS, R-ECMS and the thermostat, with the
batch members in parallel. ``tests/test_fast_loop.py`` checks that both give the same results.
It exists because a single UDDS run through the numpy loop costs ~200 ms of per-call overhead on
arrays of a handful of candidates; compiled, it takes about a millisecond.
"""

from __future__ import annotations

import numpy as np

try:
    from numba import njit, prange
    AVAILABLE = True
except ImportError:  # pragma: no cover - exercised when numba is absent
    AVAILABLE = False

ECMS_KIND, RECMS_KIND, RULE_KIND, PLAN_KIND = 0, 1, 2, 3

if AVAILABLE:
    @njit(cache=True, inline="always")
    def _interp(x, xp, fp):
        """np.interp for one scalar (clamped ends), without array allocation."""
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
    def _battery(soc, p, b_soc, b_ocv, b_rdis, b_rchg, lim):
        """Current and feasibility as Battery.current (lim: i_dis, i_chg, p_dis, p_chg,
        v_min, v_max, tol)."""
        ocv = _interp(soc, b_soc, b_ocv)
        r = _interp(soc, b_soc, b_rdis) if p >= 0 else _interp(soc, b_soc, b_rchg)
        disc = ocv * ocv - 4.0 * r * p
        solvable = disc >= 0
        if solvable:
            i = 2.0 * p / (ocv + np.sqrt(disc))
        else:
            i = ocv / (2.0 * r) if r > 0 else 0.0
        v = ocv - r * i
        tol = lim[6]
        ok = (solvable and np.isfinite(p) and np.isfinite(soc)
              and i <= lim[0] * (1 + tol) and -i <= lim[1] * (1 + tol)
              and p <= lim[2] * (1 + tol) and -p <= lim[3] * (1 + tol)
              and v >= lim[4] * (1 - tol) and v <= lim[5] * (1 + tol))
        if not np.isfinite(i):
            i = 0.0
        return i, ok

    @njit(cache=True, inline="always")
    def _advance(soc, p_apu, demand, dt, b_soc, b_ocv, b_rdis, b_rchg, lim, eta_c, cap_ah,
                 soc_min, soc_max):
        p_batt = demand - p_apu
        i, ok = _battery(soc, p_batt, b_soc, b_ocv, b_rdis, b_rchg, lim)
        eta = eta_c if i < 0 else 1.0
        soc_raw = soc + (-eta * i / (3600.0 * cap_ah)) * dt
        over = soc_raw > soc_max
        soc_next = max(soc_max, soc) if over else soc_raw
        feasible = ok and not (over and p_apu > 0) and soc_next >= soc_min - 1e-12
        return soc_next, p_batt, feasible

    @njit(cache=True, parallel=True)
    def run(kind, params, regen, demand, dt, fuel_rate, power, crank_w, idle, shifts,
            b_soc, b_ocv, b_rdis, b_rchg, lim, eta_c, cap_ah, soc0, soc_min, soc_max,
            soc_target, q_lhv, e_per_soc, mdt, best, keep):
        """Advance every batch member over the cycle.

        Returns fuel (B,), soc_final (B,), starts (B,), violations (B,) and, for member 0 when
        ``keep``, the series soc (n+1), index (n+1), fuel (n), apu power (n), battery power (n).
        """
        n = demand.size
        nb = params.shape[0]
        m = fuel_rate.size
        ns = shifts.size
        nc = ns + 1
        fuel_out = np.zeros(nb)
        soc_out = np.zeros(nb)
        starts_out = np.zeros(nb, dtype=np.int64)
        viol_out = np.zeros(nb, dtype=np.int64)
        ls = n + 1 if keep else 1
        lk = n if keep else 1
        s_soc = np.zeros(ls)
        s_idx = np.zeros(ls, dtype=np.int64)
        s_fuel = np.zeros(lk)
        s_papu = np.zeros(lk)
        s_pbat = np.zeros(lk)
        half = 0.5 * (soc_max - soc_min)
        n_up = 0
        for j in range(ns):
            if shifts[j] >= 0:
                n_up += 1
        for b in prange(nb):
            soc = soc0
            index = 0
            command = 0
            since = np.inf
            on = False
            fuel_tot = 0.0
            starts = 0
            viol = 0
            cand = np.zeros(nc, dtype=np.int64)
            c_soc = np.zeros(nc)
            c_fuel = np.zeros(nc)
            c_pbat = np.zeros(nc)
            c_ok = np.zeros(nc, dtype=np.bool_)
            if keep and b == 0:
                s_soc[0] = soc0
            for k in range(n):
                # candidates around the previous command (ApuTable.command_candidates)
                if command == 0:
                    for j in range(nc):
                        cand[j] = 0
                    jj = 1
                    for j in range(ns):
                        if shifts[j] >= 0 and jj < nc - 1:
                            cand[jj] = min(max(idle + shifts[j], 0), m - 1)
                            jj += 1
                else:
                    for j in range(ns):
                        c = min(max(command + shifts[j], 0), m - 1)
                        cand[j] = 0 if c < idle else c
                    cand[nc - 1] = 0
                # steady-state prediction of each command
                any_ok = False
                for j in range(nc):
                    c = cand[j]
                    sn, pb, fe = _advance(soc, power[c], demand[k], dt[k], b_soc, b_ocv,
                                          b_rdis, b_rchg, lim, eta_c, cap_ah, soc_min, soc_max)
                    c_soc[j] = sn
                    c_pbat[j] = pb
                    c_fuel[j] = fuel_rate[c] * dt[k]
                    c_ok[j] = fe
                    any_ok = any_ok or fe
                if mdt > 0 and since < mdt:
                    dwell_any = False
                    for j in range(nc):
                        if c_ok[j] and ((cand[j] > 0) == (index > 0)):
                            dwell_any = True
                    if dwell_any:
                        for j in range(nc):
                            if (cand[j] > 0) != (index > 0):
                                c_ok[j] = False
                # the strategy's choice
                if kind == 2:
                    if soc < params[b, 0]:
                        on = True
                    elif soc >= params[b, 1]:
                        on = False
                best_cost = np.inf
                col = 0
                for j in range(nc):
                    if not c_ok[j]:
                        continue
                    if kind == 0:
                        pb = c_pbat[j]
                        s = params[b, 0] if pb < 0 else params[b, 1]
                        x = (soc - soc_target) / half
                        corr = 1.0 - x * x * x
                        cost = c_fuel[j] / dt[k] + s / q_lhv * pb * corr
                        if soc > soc_target and index == 0 and cand[j] > 0:
                            cost += params[b, 2]
                    elif kind == 1:
                        final = c_soc[j] + regen[k, b]
                        p_res = (soc_target - final) * e_per_soc / dt[k]
                        r = params[b, 1] if p_res > 0 else params[b, 0]
                        cost = c_fuel[j] / dt[k] + r / q_lhv * p_res
                    elif kind == 3:     # a plan: regen[k, b] holds the planned index
                        cost = float(abs(cand[j] - int(regen[k, b])))
                    else:
                        target = 0
                        if on:
                            target = int(params[b, 3]) if soc < params[b, 2] else best
                        cost = float(abs(cand[j] - target))
                    if cost < best_cost:
                        best_cost = cost
                        col = j
                if not c_ok[col]:      # nothing feasible: the command that charges most
                    col = 0
                    for j in range(1, nc):
                        if c_soc[j] > c_soc[col]:
                            col = j
                command = cand[col]
                # plant: ApuTable.follow, then the actual step
                if index == 0:
                    nxt = idle if command > 0 else 0
                else:
                    nxt = 0 if command < idle else command
                start = index == 0 and nxt > 0
                f = 0.0 if start else fuel_rate[nxt] * dt[k]
                p_apu = -crank_w if start else power[nxt]
                sn, pb, fe = _advance(soc, p_apu, demand[k], dt[k], b_soc, b_ocv, b_rdis,
                                      b_rchg, lim, eta_c, cap_ah, soc_min, soc_max)
                if not fe:
                    viol += 1
                fuel_tot += f
                if start:
                    starts += 1
                if (nxt > 0) != (index > 0):
                    since = 0.0
                else:
                    since += dt[k]
                if keep and b == 0:
                    s_fuel[k] = f
                    s_papu[k] = p_apu
                    s_pbat[k] = pb
                    s_soc[k + 1] = sn
                    s_idx[k + 1] = nxt
                soc = sn
                index = nxt
            fuel_out[b] = fuel_tot
            soc_out[b] = soc
            starts_out[b] = starts
            viol_out[b] = viol
        return fuel_out, soc_out, starts_out, viol_out, s_soc, s_idx, s_fuel, s_papu, s_pbat


if AVAILABLE:
    @njit(cache=True)
    def advance_grid(soc, ocv, r_dis, r_chg, p_apu, demand, dt, lim, eta_c, cap_ah, soc_min,
                     soc_max):
        """:meth:`EnergyProblem.advance` for every SOC node x APU power (DP stage model).

        ``ocv``, ``r_dis``, ``r_chg`` are the battery tables read once at the SOC nodes. The
        battery step of :func:`_battery`/:func:`_advance` is written out here on purpose:
        calling those helpers (tuple returns) made this inner loop ~1.8x slower.
        """
        ns, nu = soc.size, p_apu.size
        soc_next = np.empty((ns, nu))
        ok = np.empty((ns, nu), dtype=np.bool_)
        tol = lim[6]
        for i in range(ns):
            s = soc[i]
            for j in range(nu):
                p = demand - p_apu[j]
                r = r_dis[i] if p >= 0 else r_chg[i]
                o = ocv[i]
                disc = o * o - 4.0 * r * p
                solvable = disc >= 0
                if solvable:
                    cur = 2.0 * p / (o + np.sqrt(disc))
                else:
                    cur = o / (2.0 * r) if r > 0 else 0.0
                v = o - r * cur
                fe = (solvable and np.isfinite(p)
                      and cur <= lim[0] * (1 + tol) and -cur <= lim[1] * (1 + tol)
                      and p <= lim[2] * (1 + tol) and -p <= lim[3] * (1 + tol)
                      and v >= lim[4] * (1 - tol) and v <= lim[5] * (1 + tol))
                eta = eta_c if cur < 0 else 1.0
                raw = s + (-eta * cur / (3600.0 * cap_ah)) * dt
                over = raw > soc_max
                sn = max(soc_max, s) if over else raw
                soc_next[i, j] = sn
                ok[i, j] = fe and not (over and p_apu[j] > 0) and sn >= soc_min - 1e-12
        return soc_next, ok


if AVAILABLE:
    @njit(cache=True, nogil=True)
    def advance_transitions(soc, ocv, r_dis, r_chg, powers, which, demand, dt, lim, eta_c,
                            cap_ah, soc_min, soc_max):
        """The DP stage on the grid: next SOC of every control x engine node x SOC node.

        ``which[c, e]`` is the index in ``powers`` of the APU power of control ``c`` from
        engine node ``e``. Returns ``soc_next`` shaped (controls, engine nodes, SOC nodes), SOC
        contiguous, NaN where the step is infeasible (the DP treats NaN as outside the grid),
        so that the DP kernel sees a feasibility that is constant along its SOC lines.

        Same arithmetic as :func:`advance_grid` for the feasible steps; the battery power is
        constant along a SOC line, so its branches (resistance table, power limits) are taken
        once per line and the loop over the SOC nodes runs without data-dependent branches.
        """
        nu = powers.size
        ns = soc.size
        tol = lim[6]
        lines = np.empty((nu, ns))
        for u in range(nu):
            p = demand - powers[u]
            r_tab = r_dis if p >= 0 else r_chg
            p_ok = (np.isfinite(p) and p <= lim[2] * (1 + tol) and -p <= lim[3] * (1 + tol))
            charging_apu = powers[u] > 0
            i_dis, i_chg = lim[0] * (1 + tol), lim[1] * (1 + tol)
            v_lo, v_hi = lim[4] * (1 - tol), lim[5] * (1 + tol)
            floor = soc_min - 1e-12
            row = lines[u]
            if not p_ok:
                row[:] = np.nan
                continue
            for i in range(ns):
                s = soc[i]
                o = ocv[i]
                r = r_tab[i]
                disc = o * o - 4.0 * r * p
                cur = 2.0 * p / (o + np.sqrt(max(disc, 0.0)))
                v = o - r * cur
                fe = ((disc >= 0) & (cur <= i_dis) & (-cur <= i_chg) & (v >= v_lo)
                      & (v <= v_hi))
                eta = eta_c if cur < 0 else 1.0
                raw = s + (-eta * cur / (3600.0 * cap_ah)) * dt
                over = raw > soc_max
                sn = max(soc_max, s) if over else raw
                ok = fe & ~(over & charging_apu) & (sn >= floor)
                row[i] = sn if ok else np.nan
        nc, ne = which.shape
        soc_next = np.empty((nc, ne, ns))
        for c in range(nc):
            for e in range(ne):
                soc_next[c, e, :] = lines[which[c, e]]
        return soc_next


def battery_arrays(bat):
    """The battery tables and limits in the kernel's layout."""
    from drivelines.components.battery import _TOL

    lim = np.array([bat.max_discharge_current_a, bat.max_charge_current_a,
                    bat.max_discharge_power_w, bat.max_charge_power_w, bat.v_min, bat.v_max,
                    _TOL], float)
    return (np.asarray(bat.soc_points, float), np.asarray(bat.ocv_table, float),
            np.asarray(bat.r_dis_table, float), np.asarray(bat.r_chg_table, float), lim,
            float(bat.coulombic_efficiency), float(bat.capacity_ah))
