"""Timing of the DP solver (:mod:`ems.dp.grid`) on the thesis configuration (Table 5.5).

Problem: a series-hybrid BEVx over the UDDS, 1 s steps (1369 stages). States: battery SOC
(2600 points over 0.050-0.065, interpolated) and engine speed (10 points, 0-4500 rpm, a
discrete axis); control: engine-speed shift {-500, 0, +500} rpm; final SOC in
[0.0649, 0.0651], final engine speed 0; start at SOC 0.065, engine off.

The energy model is synthetic but realistic and written here:

* battery: open-circuit voltage 96 x 3.55 V (constant over the 1.5 %-wide SOC window around
  6 %), internal resistance 0.1 ohm, 66 Ah; ``P_batt = P_demand[k] - P_apu(w_next)``, current
  from ``P = (V_oc - R I) I``, infeasible beyond 250 A;
* auxiliary power unit: electrical power and fuel rate tabulated over the 10 engine speeds
  (0 and 500 rpm produce nothing and burn nothing, 1000 rpm is idle: fuel only); stage cost =
  fuel mass [g] at the speed after the shift;
* demand: the UDDS speed profile (``drivelines/data/cycles/udds.csv``) through a road-load
  model ``F = 104 + 3.9 v + 0.62 v^2 + m a`` [N] (v in m/s, m = 1500 kg),
  ``P_demand = F v / 0.85`` when positive, ``0.6 F v`` when negative, + 300 W auxiliaries.

Printed: the wall time of :func:`ems.dp.grid.solve` (median of 3 after one warm-up, which also
absorbs the first touch of the 285 MB of stage tables) with the share of the stage model, its
state-control evaluations per second, the peak memory (tracemalloc during one solve, and the
process's maximum RSS), and, in the same run, a plain per-step numpy DP of the same problem
(written here: a loop over steps, ``np.interp`` per engine speed and control, ``np.min`` over
controls, infinite cost outside the feasible set), its time, the ratio, and the fuel of both
(ours must not use more than 0.5 % more fuel; the exit code is 1 otherwise). The first numba call
compiles the kernels or loads them from numba's on-disk cache; it is not counted in the run: its
time in this process is printed, and for the full cycle also the compile time from an empty cache
(a subprocess).

The same figures are then measured on the real problem that ``ems run bevx udds --strategy dp``
solves: the BEVx energy problem built from the compiled driveline and the vehicle's components
(:class:`ems.strategies.EnergyProblem`, :func:`ems.dp.build_dp`), timed as the solve
(model construction + backward + forward pass) and as the whole run with the replay of the
plan through the simulation loop; its plain per-step numpy DP (written here, from the vehicle's
own numpy energy model ``EnergyProblem.advance``) runs in the same process for the ratio. The
goal verdict is printed for both problems.

Run: ``python benchmarks/bench_dp.py [--cycle-steps N] [--backend auto|numba|numpy]
[--repeat R] [--[no-]cold-jit] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

from ems.dp import grid as dp

GOAL_S = 1.0
REPO = Path(__file__).resolve().parents[1]
UDDS = REPO / "drivelines" / "data" / "cycles" / "udds.csv"

DT = 1.0  # s
SOC_GRID = np.linspace(0.050, 0.065, 2600)
SPEEDS = np.arange(10) * 500.0  # rpm
SHIFTS = np.array([-500.0, 0.0, 500.0])  # rpm per step
SOC_FINAL = (0.0649, 0.0651)
X0 = (0.065, 0.0)

V_OC = 96 * 3.55  # V
R_BATT = 0.1  # ohm
Q_AH = 66.0  # Ah
I_MAX = 250.0  # A
#: APU electrical power [W] and fuel rate [g/s] at each engine speed of SPEEDS
P_APU = np.array([0, 0, 0, 5, 10, 15, 20, 25, 30, 35], float) * 1e3
ETA_APU = np.array([1, 1, 1, 0.26, 0.29, 0.31, 0.32, 0.32, 0.31, 0.30])
LHV = 42.6e6  # J/kg
FUEL_RATE = np.where(P_APU > 0, P_APU / (ETA_APU * LHV) * 1e3, 0.0) + np.where(
    SPEEDS >= 1000, 0.10, 0.0
)


#: A shortened cycle ends like the UDDS does: braking at this rate [m/s^2], then standing still
SHORT_BRAKE, SHORT_STAND_S = 1.0, 30


def cycle_speed(n_steps: int | None = None, path: Path = UDDS) -> np.ndarray:
    """Speed [m/s] at 1 s samples: the UDDS, or its first ``n_steps`` seconds followed by a stop.

    A cycle cut mid-drive cannot meet the final-state window (the engine must be off at the
    end, so the last seconds run on the battery alone, at the top of the SOC grid), so a
    shortened cycle brakes to a standstill at ``SHORT_BRAKE`` and stands ``SHORT_STAND_S``
    seconds, as the full cycle ends.
    """
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    if not np.allclose(np.diff(data[:, 0]), DT):
        raise SystemExit(f"{path}: expected {DT:g} s samples")
    v = data[:, 1]
    if n_steps is None or n_steps >= v.size - 1:
        return v
    v = v[: n_steps + 1]
    brake = np.maximum(
        v[-1] - SHORT_BRAKE * np.arange(1, int(np.ceil(v[-1] / SHORT_BRAKE)) + 1), 0.0
    )
    return np.concatenate([v, brake, np.zeros(SHORT_STAND_S)])


def power_demand(n_steps: int | None = None) -> np.ndarray:
    """Electrical power demand per 1 s step [W] (road load + inertia), see the module doc."""
    v = cycle_speed(n_steps)
    v_mid = 0.5 * (v[1:] + v[:-1])
    accel = np.diff(v) / DT
    force = np.where(v_mid > 0, 104.0 + 3.9 * v_mid + 0.62 * v_mid**2, 0.0) + 1500.0 * accel
    p_wheel = force * v_mid
    return np.where(p_wheel > 0, p_wheel / 0.85, 0.6 * p_wheel) + 300.0


def battery_step(p_batt):
    """(SOC change, infeasible) for a battery power [W] over one step."""
    disc = V_OC * V_OC - 4.0 * R_BATT * p_batt
    current = (V_OC - np.sqrt(np.maximum(disc, 0.0))) / (2.0 * R_BATT)
    return -current * (DT / (3600.0 * Q_AH)), (disc < 0) | (np.abs(current) > I_MAX)


def make_model(p_demand: np.ndarray):
    def model(x, u, k):
        soc, w = x
        (dw,) = u
        w_next = w + dw
        i = np.clip(np.rint(w_next / 500.0), 0, SPEEDS.size - 1).astype(np.intp)
        dsoc, bad = battery_step(p_demand[k] - P_APU[i])
        bad = bad | (w_next < 0) | (w_next > SPEEDS[-1])
        # only this line is full-size (controls x SOC x speed); the rest stays broadcast
        return (soc + dsoc, w_next), FUEL_RATE[i] * DT, bad

    return model


def make_problem(cycle_steps: int | None = None) -> dp.DPProblem:
    """The thesis-configuration problem over the UDDS or a shortened one (see cycle_speed)."""
    p_demand = power_demand(cycle_steps)
    return dp.DPProblem(
        [SOC_GRID, SPEEDS],
        [SHIFTS],
        p_demand.size,
        make_model(p_demand),
        [SOC_FINAL, (0.0, 0.0)],
        discrete=[False, True],
        state_names=["soc", "engine_speed"],
        control_names=["shift"],
    )


def plain_numpy_dp(cycle_steps: int | None = None, x0=X0) -> dict:
    """The baseline: a straightforward per-step numpy DP of the same problem.

    Cost-to-go on the grid, infinite where infeasible; per step, for every control and engine
    speed, the next SOC of the whole SOC grid and ``np.interp`` of the next cost-to-go column;
    ``np.min`` over controls. Forward pass: re-optimise at the exact state with the stored
    (float32) cost-to-go.
    """
    p_demand = power_demand(cycle_steps)
    n_steps = p_demand.size
    ns, nw, nu = SOC_GRID.size, SPEEDS.size, SHIFTS.size
    in_window = (SOC_GRID >= SOC_FINAL[0] - 1e-12) & (SOC_GRID <= SOC_FINAL[1] + 1e-12)
    J = np.full((ns, nw), np.inf)
    J[in_window, 0] = 0.0
    tables = np.empty((n_steps + 1, ns, nw), np.float32)
    tables[n_steps] = J
    candidates = np.empty((nu, ns, nw))
    for k in range(n_steps - 1, -1, -1):
        candidates.fill(np.inf)
        for j, dw in enumerate(SHIFTS):
            for iw in range(len(SPEEDS)):
                iw_next = iw + int(dw // 500)
                if not 0 <= iw_next < nw:
                    continue
                dsoc, bad = battery_step(p_demand[k] - P_APU[iw_next])
                if bad:
                    continue
                j_next = np.interp(
                    SOC_GRID + dsoc, SOC_GRID, J[:, iw_next], left=np.inf, right=np.inf
                )
                candidates[j, :, iw] = FUEL_RATE[iw_next] * DT + j_next
        J = np.min(candidates, axis=0)
        tables[k] = J
    # forward pass
    soc, iw = x0[0], int(x0[1] // 500)
    fuel = 0.0
    for k in range(n_steps):
        best = (np.inf, None)
        for dw in SHIFTS:
            iw_next = iw + int(dw // 500)
            if not 0 <= iw_next < nw:
                continue
            dsoc, bad = battery_step(p_demand[k] - P_APU[iw_next])
            if bad:
                continue
            total = FUEL_RATE[iw_next] * DT + np.interp(
                soc + dsoc,
                SOC_GRID,
                tables[k + 1][:, iw_next].astype(float),
                left=np.inf,
                right=np.inf,
            )
            if total < best[0]:
                best = (total, (soc + dsoc, iw_next))
        if best[1] is None:
            raise RuntimeError(f"plain numpy DP: infeasible at step {k}")
        fuel += FUEL_RATE[best[1][1]] * DT
        soc, iw = best[1]
    return {"fuel_g": fuel, "final_soc": soc, "final_speed_rpm": SPEEDS[iw]}


def bevx_problem():
    """The BEVx charge-sustaining problem on the UDDS, as ``ems run bevx udds`` builds it."""
    from drivelines.vehicle.vehicle import get_vehicle
    from ems.strategies.problem import EnergyProblem

    return EnergyProblem(get_vehicle("bevx"), "udds")


def plain_numpy_bevx_dp(problem, soc_points: int = 2600, final_tol: float = 1e-4) -> dict:
    """The baseline on the real problem: a straightforward per-step numpy DP.

    Same grids, controls, start/stop rules and energy model as :func:`ems.dp.strategy.build_dp`
    (``ApuTable.next_index``/``stage``, ``EnergyProblem.advance``); per step, the battery for
    every SOC node and APU power, then for every control and engine node ``np.interp`` of the
    next cost-to-go column (infinite where infeasible); ``np.min`` over controls. Forward pass:
    re-optimise at the exact state with ``EnergyProblem.step`` and the stored cost-to-go.
    """
    apu = problem.apu
    n_speed = problem.speed_grid_rpm.size
    soc_grid = np.linspace(problem.soc_min, problem.soc_max, soc_points)
    shifts = np.array([-1, 0, 1])
    nxt = apu.next_index(np.arange(n_speed)[None, :], shifts[:, None])  # (shift, node)
    fuel_rate, power, _ = apu.stage(np.arange(n_speed)[None, :], nxt)
    lo, hi = problem.soc_target - final_tol, problem.soc_target + final_tol
    J = np.full((soc_points, n_speed), np.inf)
    J[(soc_grid >= lo - 1e-12) & (soc_grid <= hi + 1e-12), 0] = 0.0
    n = problem.n_steps
    tables = np.empty((n + 1, soc_points, n_speed), np.float32)
    tables[n] = J
    candidates = np.empty((shifts.size, soc_points, n_speed))
    for k in range(n - 1, -1, -1):
        dt = float(problem.dt_s[k])
        soc_next, _, ok, _ = problem.advance(k, soc_grid[:, None], power.reshape(1, -1))
        soc_next = soc_next.reshape(soc_points, shifts.size, n_speed)
        ok = ok.reshape(soc_points, shifts.size, n_speed)
        for j in range(shifts.size):
            for e in range(n_speed):
                j_next = np.interp(
                    soc_next[:, j, e], soc_grid, J[:, nxt[j, e]], left=np.inf, right=np.inf
                )
                candidates[j, :, e] = np.where(ok[:, j, e], fuel_rate[j, e] * dt + j_next, np.inf)
        J = np.min(candidates, axis=0)
        tables[k] = J
    soc, e = float(problem.soc_initial), 0
    fuel = 0.0
    for k in range(n):
        out = problem.step(k, np.full(shifts.size, soc), np.full(shifts.size, e), nxt[:, e])
        total = np.where(out.feasible, out.fuel_g, np.inf) + np.array(
            [
                np.interp(
                    out.soc_next[j],
                    soc_grid,
                    tables[k + 1][:, nxt[j, e]].astype(float),
                    left=np.inf,
                    right=np.inf,
                )
                for j in range(shifts.size)
            ]
        )
        j = int(np.argmin(total))
        if not np.isfinite(total[j]):
            raise RuntimeError(f"plain numpy BEVx DP: infeasible at step {k}")
        fuel += float(out.fuel_g[j])
        soc, e = float(out.soc_next[j]), int(nxt[j, e])
    return {"fuel_g": fuel, "final_soc": soc, "final_speed_rpm": float(problem.speed_grid_rpm[e])}


def real_problem(repeat: int) -> dict:
    """Timings of the real BEVx DP on the UDDS (see the module docstring)."""
    from ems.dp.strategy import build_dp, run_dp

    problem = bevx_problem()
    x0 = [problem.soc_initial, 0.0]

    def solve_real():
        return dp.solve(build_dp(problem), x0)

    solve_real()  # warm-up
    sol, t_solve = timed(solve_real, repeat)
    run, t_run = timed(lambda: run_dp(problem), repeat)
    plain_numpy_bevx_dp(problem)  # warm-up
    ref, t_plain = timed(lambda: plain_numpy_bevx_dp(problem), repeat)
    return {
        "steps": problem.n_steps,
        "evaluations": sol.evaluations,
        "solve_median_s": t_solve,
        "run_median_s": t_run,
        "evaluations_per_s": sol.evaluations / t_solve,
        "fuel_g": run.summary["fuel_g"],
        "soc_final": run.summary["soc_final"],
        "plain_numpy_median_s": t_plain,
        "plain_numpy_fuel_g": ref["fuel_g"],
        "ratio_plain_over_ours": t_plain / t_solve,
        "fuel_agrees_0.5pct": bool(run.summary["fuel_g"] <= ref["fuel_g"] * 1.005),
    }


def timed(fn, repeat: int = 3):
    """(result of the last call, median time over ``repeat`` calls after the warm-up call)."""
    samples, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        samples.append(time.perf_counter() - t0)
    return out, statistics.median(samples)


def jit_first_call(backend: str) -> dict:
    """Time of the first solve in this process on a tiny problem of the same kind: numba's
    compile (or cache load) of the kernels; the kernels' cache hits and misses."""
    if dp._resolve_backend(backend) != "numba":
        return {"backend": "numpy", "first_call_s": 0.0}
    t0 = time.perf_counter()
    dp.solve(make_problem(20), X0, backend="numba")
    elapsed = time.perf_counter() - t0
    from ems.dp import _kernels as _dp_kernels

    kernels = [_dp_kernels.backward_step, _dp_kernels.forward_candidates]
    hits = sum(sum(k.stats.cache_hits.values()) for k in kernels)
    misses = sum(sum(k.stats.cache_misses.values()) for k in kernels)
    return {"backend": "numba", "first_call_s": elapsed, "cache_hits": hits, "cache_misses": misses}


def cold_jit_s() -> float:
    """Compile time of the kernels from scratch: a subprocess with an empty numba cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        here = str(Path(__file__).parent)
        code = (
            f"import time, sys; sys.path.insert(0, {here!r}); import bench_dp as b; "
            "t = time.perf_counter(); b.dp.solve(b.make_problem(20), b.X0, "
            "backend='numba'); print(time.perf_counter() - t)"
        )
        out = subprocess.run(
            [sys.executable, "-c", code], env=env, check=True, capture_output=True, text=True
        )
        return float(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--cycle-steps",
        type=int,
        default=None,
        help="solve only the first N steps of the UDDS (default: all 1369)",
    )
    ap.add_argument("--backend", default="auto", choices=dp.BACKENDS)
    ap.add_argument("--repeat", type=int, default=3, help="timed runs after the warm-up")
    ap.add_argument(
        "--cold-jit",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="measure the numba compile time with an empty cache, in a subprocess "
        "(default: on for the full cycle, off for --cycle-steps)",
    )
    ap.add_argument(
        "--real",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="also time the real BEVx problem of 'ems run bevx udds --strategy dp' "
        "(default: on for the full cycle)",
    )
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.cycle_steps is not None and args.cycle_steps < 1:
        raise SystemExit(f"--cycle-steps must be positive, got {args.cycle_steps}")
    cycle_steps = args.cycle_steps
    x0 = X0
    backend = dp._resolve_backend(args.backend)

    jit = jit_first_call(backend)
    cold = args.cold_jit if args.cold_jit is not None else cycle_steps is None
    if cold and backend == "numba":
        jit["cold_compile_s"] = cold_jit_s()

    problem = make_problem(cycle_steps)
    n_steps = problem.n_steps
    full = cycle_steps is None or n_steps == power_demand().size
    dp.solve(problem, x0, backend=backend)  # warm-up
    sol, t_ours = timed(lambda: dp.solve(problem, x0, backend=backend), args.repeat)
    tracemalloc.start()
    dp.solve(problem, x0, backend=backend)
    peak_traced = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    rss_after_ours = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    _, t_model = timed(lambda: model_only(problem), args.repeat)

    plain_numpy_dp(cycle_steps, x0)  # warm-up
    ref, t_plain = timed(lambda: plain_numpy_dp(cycle_steps, x0), args.repeat)

    fuel_diff = abs(sol.total_cost - ref["fuel_g"]) / ref["fuel_g"]
    result = {
        "problem": {
            "cycle": "udds" if full else f"udds first {cycle_steps} s + stop",
            "steps": n_steps,
            "grid": list(problem.grid_shape),
            "controls": problem.n_controls,
            "x0": list(x0),
            "evaluations": sol.evaluations,
        },
        "ours": {
            "backend": backend,
            "median_s": t_ours,
            "repeat": args.repeat,
            "model_s": t_model,
            "kernel_threads": _threads(backend, problem),
            "evaluations_per_s": sol.evaluations / t_ours,
            "peak_traced_bytes": peak_traced,
            "maxrss_bytes": rss_after_ours,
            "fuel_g": sol.total_cost,
            "final_soc": float(sol.states[-1, 0]),
            "final_speed_rpm": float(sol.states[-1, 1]),
        },
        "plain_numpy": {
            "median_s": t_plain,
            "fuel_g": ref["fuel_g"],
            "final_soc": ref["final_soc"],
            "final_speed_rpm": float(ref["final_speed_rpm"]),
        },
        "ratio_plain_over_ours": t_plain / t_ours,
        "fuel_rel_diff": fuel_diff,
        # both plans end inside the final window; ours may end elsewhere in it (the level set
        # keeps the window's interior), so it must be at least as good, within 0.5 %
        "fuel_agrees_0.5pct": bool(sol.total_cost <= ref["fuel_g"] * 1.005),
        "jit": jit,
        "goal_s": GOAL_S,
    }
    real = args.real if args.real is not None else cycle_steps is None
    if real:
        result["bevx"] = real_problem(args.repeat)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        o, p = result["ours"], result["plain_numpy"]
        print(
            f"DP, thesis configuration: {result['problem']['cycle']}, {n_steps} steps, grid "
            f"{problem.grid_shape} x {problem.n_controls} controls = {sol.evaluations:,} "
            f"state-control evaluations"
        )
        verdict = ("ok" if t_ours < GOAL_S else "MISSED") if full else "n/a (short cycle)"
        print(
            f"  ems.dp.grid.solve ({backend}, kernels on {o['kernel_threads']} thread(s)): "
            f"{t_ours:.3f} s median of {args.repeat}   goal < {GOAL_S:.0f} s: {verdict}"
        )
        print(
            f"    of which the stage model (the numpy code in this script, called "
            f"{2 * n_steps} times): {t_model:.3f} s"
        )
        print(
            f"    {o['evaluations_per_s'] / 1e6:.0f} M evaluations/s, peak traced memory "
            f"{peak_traced / 2**20:.0f} MiB, process max RSS {rss_after_ours / 2**20:.0f} MiB"
        )
        print(
            f"    fuel {o['fuel_g']:.3f} g, final SOC {o['final_soc']:.5f}, "
            f"final speed {o['final_speed_rpm']:.0f} rpm"
        )
        print(
            f"  plain per-step numpy DP: {t_plain:.3f} s median of {args.repeat}   "
            f"ratio {result['ratio_plain_over_ours']:.1f}x"
        )
        print(
            f"    fuel {p['fuel_g']:.3f} g, final SOC {p['final_soc']:.5f}; fuel difference "
            f"{100 * fuel_diff:.3f} % ({'ok' if result['fuel_agrees_0.5pct'] else 'OVER'} "
            f"0.5 %)"
        )
        if backend == "numba":
            line = (
                f"  numba JIT, first call in this process: {jit['first_call_s']:.2f} s "
                f"(kernel cache hits {jit['cache_hits']}, misses {jit['cache_misses']})"
            )
            if "cold_compile_s" in jit:
                line += f"; compile from an empty cache: {jit['cold_compile_s']:.2f} s"
            print(line)
        if real:
            b = result["bevx"]
            print(
                f"DP on the real BEVx problem (ems run bevx udds --strategy dp): {b['steps']} "
                f"steps, {b['evaluations']:,} evaluations"
            )
            print(
                f"  build_dp + ems.dp.grid.solve: {b['solve_median_s']:.3f} s median of "
                f"{args.repeat} ({b['evaluations_per_s'] / 1e6:.0f} M evaluations/s)   "
                f"goal < {GOAL_S:.0f} s: {'ok' if b['solve_median_s'] < GOAL_S else 'MISSED'}"
            )
            print(
                f"  whole run_dp (solve + replay through the simulation loop): "
                f"{b['run_median_s']:.3f} s; fuel {b['fuel_g']:.3f} g, final SOC "
                f"{b['soc_final']:.5f}"
            )
            print(
                f"  plain per-step numpy DP of the same problem: "
                f"{b['plain_numpy_median_s']:.3f} s   ratio "
                f"{b['ratio_plain_over_ours']:.1f}x; fuel {b['plain_numpy_fuel_g']:.3f} g "
                f"({'ok' if b['fuel_agrees_0.5pct'] else 'OVER'} 0.5 %)"
            )
    ok = result["fuel_agrees_0.5pct"] and (not real or result["bevx"]["fuel_agrees_0.5pct"])
    return 0 if ok else 1


def model_only(problem: dp.DPProblem) -> None:
    """The model calls of one solve: every stage on the grid (backward pass) and at one state
    (forward pass)."""
    mesh = dp._mesh(problem)
    ctrl = dp._control_arrays(problem, len(problem.state_grids))
    point = tuple(np.full((problem.n_controls, 1, 1), v) for v in X0)
    for k in range(problem.n_steps):
        problem.model(mesh, ctrl, k)
        problem.model(point, ctrl, k)


def _threads(backend: str, problem: dp.DPProblem) -> int:
    """Threads the backward kernels run on (see ems.dp.grid.PARALLEL_MIN_EVALUATIONS)."""
    if backend != "numba":
        return 1
    import numba

    if int(np.prod(problem.grid_shape)) * problem.n_controls < dp.PARALLEL_MIN_EVALUATIONS:
        return 1
    return numba.get_num_threads()


if __name__ == "__main__":
    raise SystemExit(main())
