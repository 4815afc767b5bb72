"""Compiled (numba) version of :func:`ems.strategies.loop.simulate` for the built-in strategies.

The numpy loop in :mod:`ems.strategies.loop` is the reference; this kernel runs the same loop (candidates,
steady-state prediction, MDT, fallback, plant start/stop, battery step, regeneration spill) for
ECMS, R-ECMS, the thermostat and a DP plan, with the batch members in parallel. The physics is not
written here: the battery step is :mod:`drivelines.components.battery_step`, the APU start/stop
rules :mod:`drivelines.components.apu_rules`, the strategy costs :mod:`ems.strategies.costs`: plain
functions that the numpy side calls on arrays and numba compiles (inlined) here from the same
source (:mod:`drivelines.components._jit`). ``tests/ems/test_fast_loop.py`` checks
that both loops give the same results, ``tests/ems/test_physics_once.py`` that every consumer gives
the numbers of the one implementation. It exists because a single UDDS run through the numpy
loop costs ~200 ms of per-call overhead on arrays of a handful of candidates; compiled, it takes
about a millisecond.

numba's on-disk cache does not track the modules a cached kernel inlines: after editing one of
those three modules, delete the ``__pycache__/*.nbi``/``*.nbc`` files of ``ems`` or the cached
kernels keep the old physics (a known numba limitation; installed releases are not affected).
"""

from __future__ import annotations

import numpy as np

from drivelines.components import _jit, apu_rules, battery_step
from ems.strategies import costs

_jit.configure_cache(__file__)  # where the compiled loops are cached (before numba)
try:
    from numba import njit, prange

    AVAILABLE = True
except ImportError:  # pragma: no cover - exercised when numba is absent
    AVAILABLE = False

if AVAILABLE:
    _jit.register()  # the shared step functions become callable (inlined) from numba code

ECMS_KIND, RECMS_KIND, RULE_KIND, PLAN_KIND = 0, 1, 2, 3

if AVAILABLE:

    @njit(cache=True, inline="always")
    def _interp(x, xp, fp):
        """np.interp for one scalar (clamped ends), without array allocation, with numpy's
        own arithmetic (slope times offset plus the left value; at a node the offset is 0) so
        the compiled loop reads the battery tables bit for bit as the numpy side does (a
        table read, not physics: the battery step itself is battery_step)."""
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
        slope = (fp[hi] - fp[lo]) / (xp[hi] - xp[lo])
        return slope * (x - xp[lo]) + fp[lo]

    @njit(cache=True, inline="always")
    def _advance(
        soc,
        p_apu,
        demand,
        dt,
        b_soc,
        b_ocv,
        b_rdis,
        b_rchg,
        lim,
        eta_c,
        cap_ah,
        soc_min,
        soc_max,
        soc_ceiling,
    ):
        """The battery step (:func:`battery_step.advance`) with the tables read at ``soc``."""
        sn, pb, fe, _ = battery_step.advance(
            soc,
            _interp(soc, b_soc, b_ocv),
            _interp(soc, b_soc, b_rdis),
            _interp(soc, b_soc, b_rchg),
            p_apu,
            demand,
            dt,
            lim,
            eta_c,
            cap_ah,
            soc_min,
            soc_max,
            soc_ceiling,
        )
        return sn, pb, fe

    @njit(cache=True, inline="always")
    def _settle(
        soc,
        p_apu,
        demand,
        dt,
        b_soc,
        b_ocv,
        b_rdis,
        b_rchg,
        lim,
        eta_c,
        cap_ah,
        soc_min,
        soc_max,
        soc_ceiling,
    ):
        """The clipped step (:func:`battery_step.settle`) with the tables read at ``soc``."""
        sn, pb, po, short, curt, fe, _ = battery_step.settle(
            soc,
            _interp(soc, b_soc, b_ocv),
            _interp(soc, b_soc, b_rdis),
            _interp(soc, b_soc, b_rchg),
            p_apu,
            demand,
            dt,
            lim,
            eta_c,
            cap_ah,
            soc_min,
            soc_max,
            soc_ceiling,
        )
        return sn, pb, po, short, curt, fe

    @njit(cache=True, inline="always")
    def _cost(
        kind,
        k,
        b,
        params,
        regen,
        best,
        half,
        soc,
        index,
        on,
        c,
        c_fuel,
        c_pbat,
        c_soc,
        dt,
        soc_target,
        e_per_soc,
        q_lhv,
    ):
        """The cost of candidate ``c`` for the strategy ``kind`` (:mod:`ems.strategies.costs`)."""
        if kind == ECMS_KIND:
            return costs.ecms_cost(
                c_fuel,
                dt,
                c_pbat,
                soc,
                soc_target,
                half,
                params[b, 0],
                params[b, 1],
                q_lhv,
                index == 0 and c > 0,
                params[b, 2],
            )
        if kind == RECMS_KIND:
            return costs.recms_cost(
                c_fuel,
                dt,
                c_soc,
                regen[k, b],
                soc_target,
                e_per_soc,
                params[b, 0],
                params[b, 1],
                q_lhv,
                soc,
            )
        if kind == PLAN_KIND:  # a plan: regen[k, b] holds the planned index
            return costs.plan_cost(c, int(regen[k, b]))
        return costs.thermostat_cost(c, on, soc, params[b, 2], int(params[b, 3]), best)

    @njit(cache=True)
    def _dwell(cand, c_ok, index):
        """MDT: forbid switching the engine state, unless that leaves nothing feasible."""
        keep_state = False
        for j in range(cand.size):
            if c_ok[j] and ((cand[j] > 0) == (index > 0)):
                keep_state = True
        if keep_state:
            for j in range(cand.size):
                if (cand[j] > 0) != (index > 0):
                    c_ok[j] = False

    # The plant's fields are unpacked into locals once: reading them through small inlined
    # helpers taking the whole structure made this loop ~25 % slower.
    # long: one numba loop over the cycle; with the fields unpacked one per line it exceeds 100
    @njit(cache=True, parallel=True)
    def run(kind, params, regen, pl, mdt, best, keep, reach, move_time, unit, window, decide):
        """Advance every batch member over the cycle on the plant ``pl`` (:class:`PlantArrays`).

        ``reach[k]`` is the grid steps the speed rate allows over step ``k`` (0: ``unit``
        steps once ``move_time`` seconds have passed since the last speed change; see
        ``loop._SpeedRate``); between decisions (``decide[k]`` False,
        ``PlantOptions.decisions``) the engine keeps its state and speed where feasible.

        Returns fuel (B,), soc_final (B,), starts (B,), violations (B,), overrides (B,),
        derated steps (B,), derated energy [J] (B,), largest derate [W] (B,) and, for member 0
        when ``keep``, the series soc (n+1), index (n+1), fuel (n), apu power (n), battery
        power (n), derate [W] (n).
        """
        (
            demand,
            dt,
            fuel_rate,
            power,
            kinetic,
            start_fuel,
            idle,
            shifts,
            stop_any,
            b_soc,
            b_ocv,
            b_rdis,
            b_rchg,
            lim,
            eta_c,
            cap_ah,
            soc0,
            soc_min,
            soc_max,
            soc_ceiling,
            soc_target,
            q_lhv,
            e_per_soc,
            restart_soc,
            span_dt,
            span_demand,
        ) = pl
        n, nb, m, nc = demand.size, params.shape[0], fuel_rate.size, shifts.size + 1
        fuel_out, soc_out = np.zeros(nb), np.zeros(nb)
        starts_out, viol_out = np.zeros(nb, dtype=np.int64), np.zeros(nb, dtype=np.int64)
        ls = n + 1 if keep else 1
        lk = n if keep else 1
        s_soc, s_idx = np.zeros(ls), np.zeros(ls, dtype=np.int64)
        s_fuel, s_papu, s_pbat = np.zeros(lk), np.zeros(lk), np.zeros(lk)
        s_short = np.zeros(lk)
        over_out, dsteps_out = np.zeros(nb, dtype=np.int64), np.zeros(nb, dtype=np.int64)
        dj_out, dmax_out = np.zeros(nb), np.zeros(nb)
        half = 0.5 * (soc_max - soc_min)
        for b in prange(nb):
            soc = soc0
            index = 0
            command = 0
            since = np.inf
            since_move = np.inf
            on = False
            fuel_tot = 0.0
            starts = 0
            viol = 0
            over = 0
            dsteps = 0
            dj = 0.0
            dmax = 0.0
            cand = np.zeros(nc, dtype=np.int64)
            c_soc, c_fuel, c_pbat = np.zeros(nc), np.zeros(nc), np.zeros(nc)
            c_ok = np.zeros(nc, dtype=np.bool_)
            if keep and b == 0:
                s_soc[0] = soc0
            for k in range(n):
                # candidates around the previous command (ApuTable.command_candidates), each
                # predicted as Plant.predict does (APU rules, battery step)
                r_k = reach[k]
                if r_k == 0 and since_move + dt[k] >= move_time * (1 - 1e-9):
                    r_k = unit
                base = index if (r_k < window and index > 0) else command
                apu_rules.candidates(base, shifts, idle, m, cand, stop_any, r_k)
                for j in range(nc):
                    c = cand[j]
                    cf, pa = apu_rules.predict(
                        index, c, span_dt[k], fuel_rate, power, kinetic, start_fuel, idle
                    )
                    sn, pb, fe = _advance(
                        soc,
                        pa,
                        span_demand[k],
                        span_dt[k],
                        b_soc,
                        b_ocv,
                        b_rdis,
                        b_rchg,
                        lim,
                        eta_c,
                        cap_ah,
                        soc_min,
                        soc_max,
                        soc_ceiling,
                    )
                    c_soc[j] = sn
                    c_pbat[j] = pb
                    c_fuel[j] = cf
                    c_ok[j] = fe
                if mdt > 0 and since < mdt:
                    _dwell(cand, c_ok, index)
                # the strategy's choice
                if kind == RULE_KIND:
                    on = costs.thermostat_on(on, soc, params[b, 0], params[b, 1])
                best_cost = np.inf
                col = 0
                for j in range(nc):
                    if c_ok[j]:
                        cost = _cost(
                            kind,
                            k,
                            b,
                            params,
                            regen,
                            best,
                            half,
                            soc,
                            index,
                            on,
                            cand[j],
                            c_fuel[j],
                            c_pbat[j],
                            c_soc[j],
                            span_dt[k],
                            soc_target,
                            e_per_soc,
                            q_lhv,
                        )
                        if cost < best_cost:
                            best_cost = cost
                            col = j
                if not c_ok[col]:  # nothing feasible: the command that charges most
                    col = 0
                    for j in range(1, nc):
                        if c_soc[j] > c_soc[col]:
                            col = j
                if not decide[k]:  # between decisions: hold the engine where feasible
                    for j in range(nc):
                        if cand[j] == index and c_ok[j]:
                            col = j
                            break
                command = cand[col]
                # the plant: ApuTable.follow, then the actual step
                nxt = apu_rules.follow(index, command, idle)
                f, p_apu, start = apu_rules.stage(
                    index, nxt, dt[k], fuel_rate, power, kinetic, start_fuel
                )
                sn, pb, fe = _advance(
                    soc,
                    p_apu,
                    demand[k],
                    dt[k],
                    b_soc,
                    b_ocv,
                    b_rdis,
                    b_rchg,
                    lim,
                    eta_c,
                    cap_ah,
                    soc_min,
                    soc_max,
                    soc_ceiling,
                )
                short = 0.0
                curt = 0.0
                if not fe or (nxt == 0 and sn < restart_soc[k]):
                    # the plant's safety layer (loop._override): the nearest feasible choice
                    best_key = np.inf
                    nx_best = nxt
                    for j in range(nc):
                        nx_j = apu_rules.follow(index, cand[j], idle)
                        f_j, pa_j, st_j = apu_rules.stage(
                            index, nx_j, dt[k], fuel_rate, power, kinetic, start_fuel
                        )
                        sn_r, pb_r, fe_r = _advance(
                            soc,
                            pa_j,
                            demand[k],
                            dt[k],
                            b_soc,
                            b_ocv,
                            b_rdis,
                            b_rchg,
                            lim,
                            eta_c,
                            cap_ah,
                            soc_min,
                            soc_max,
                            soc_ceiling,
                        )
                        sn_c, pb_c, po_c, sh_c, cu_c, fe_c = _settle(
                            soc,
                            pa_j,
                            demand[k],
                            dt[k],
                            b_soc,
                            b_ocv,
                            b_rdis,
                            b_rchg,
                            lim,
                            eta_c,
                            cap_ah,
                            soc_min,
                            soc_max,
                            soc_ceiling,
                        )
                        fine = fe_r and (nx_j > 0 or sn_r >= restart_soc[k])
                        key = apu_rules.override_key(
                            fine, sh_c, cu_c, abs(cand[j] - command), nx_j > 0
                        )
                        if key < best_key:
                            best_key = key
                            f, start = f_j, st_j
                            if fe_r:
                                sn, pb, fe, p_apu, short, curt = sn_r, pb_r, fe_r, pa_j, 0.0, 0.0
                            else:
                                sn, pb, fe, p_apu, short, curt = sn_c, pb_c, fe_c, po_c, sh_c, cu_c
                            nx_best = nx_j
                    if nx_best != nxt or curt > 0:
                        over += 1
                    nxt = nx_best
                    if short > 0:
                        dsteps += 1
                        dj += short * dt[k]
                        dmax = max(dmax, short)
                if not fe:
                    viol += 1
                fuel_tot += f
                if start:
                    starts += 1
                if (nxt > 0) != (index > 0):
                    since = 0.0
                else:
                    since += dt[k]
                if nxt != index:
                    since_move = 0.0
                else:
                    since_move += dt[k]
                if keep and b == 0:
                    s_fuel[k], s_papu[k], s_pbat[k], s_short[k] = f, p_apu, pb, short
                    s_soc[k + 1], s_idx[k + 1] = sn, nxt
                soc = sn
                index = nxt
            fuel_out[b], soc_out[b], starts_out[b], viol_out[b] = fuel_tot, soc, starts, viol
            over_out[b], dsteps_out[b], dj_out[b], dmax_out[b] = over, dsteps, dj, dmax
        return (
            fuel_out,
            soc_out,
            starts_out,
            viol_out,
            over_out,
            dsteps_out,
            dj_out,
            dmax_out,
            s_soc,
            s_idx,
            s_fuel,
            s_papu,
            s_pbat,
            s_short,
        )


if AVAILABLE:

    @njit(cache=True)
    def advance_grid(
        soc, ocv, r_dis, r_chg, p_apu, demand, dt, lim, eta_c, cap_ah, soc_min, soc_max, soc_ceil
    ):
        """:meth:`EnergyProblem.advance` for every SOC node x APU power (DP stage model).

        ``ocv``, ``r_dis``, ``r_chg`` are the battery tables read once at the SOC nodes.
        """
        ns, nu = soc.size, p_apu.size
        soc_next = np.empty((ns, nu))
        ok = np.empty((ns, nu), dtype=np.bool_)
        for i in range(ns):
            for j in range(nu):
                soc_next[i, j], _, ok[i, j], _ = battery_step.advance(
                    soc[i],
                    ocv[i],
                    r_dis[i],
                    r_chg[i],
                    p_apu[j],
                    demand,
                    dt,
                    lim,
                    eta_c,
                    cap_ah,
                    soc_min,
                    soc_max,
                    soc_ceil,
                )
        return soc_next, ok


if AVAILABLE:

    @njit(cache=True, nogil=True, error_model="numpy")
    def advance_transitions(
        soc,
        ocv,
        r_dis,
        r_chg,
        powers,
        which,
        demand,
        dt,
        lim,
        eta_c,
        cap_ah,
        soc_min,
        soc_max,
        soc_ceil,
    ):
        """The DP stage on the grid: next SOC of every control x engine node x SOC node.

        ``which[c, e]`` is the index in ``powers`` of the APU power of control ``c`` from
        engine node ``e``. Returns ``soc_next`` shaped (controls, engine nodes, SOC nodes), SOC
        contiguous, NaN where the step is infeasible (the DP treats NaN as outside the grid),
        so that the DP kernel sees a feasibility that is constant along its SOC lines. The
        battery step is :func:`battery_step.advance`, evaluated once per distinct APU power.
        """
        nu = powers.size
        ns = soc.size
        lines = np.empty((nu, ns))
        for u in range(nu):
            pa = powers[u]
            row = lines[u]
            for i in range(ns):
                sn, _, fe, _ = battery_step.advance(
                    soc[i],
                    ocv[i],
                    r_dis[i],
                    r_chg[i],
                    pa,
                    demand,
                    dt,
                    lim,
                    eta_c,
                    cap_ah,
                    soc_min,
                    soc_max,
                    soc_ceil,
                )
                row[i] = sn if fe else np.nan
        nc, ne = which.shape
        soc_next = np.empty((nc, ne, ns))
        for c in range(nc):
            for e in range(ne):
                soc_next[c, e, :] = lines[which[c, e]]
        return soc_next


def battery_arrays(bat):
    """The battery tables and limits in the kernel's layout (:func:`drivelines.sim.plant.battery_arrays`)."""
    from drivelines.sim.plant import battery_arrays as arrays

    return arrays(bat)
