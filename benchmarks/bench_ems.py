"""Energy-management speed on the BEVx, measured in one process.

* **R-ECMS** and **ECMS** on UDDS (1369 steps): median wall time of 5 runs of
  :func:`ems.strategies.run_strategy` on a prebuilt :class:`~ems.strategies.EnergyProblem`
  (goal < 20 ms each), and the same R-ECMS loop written plainly in this script (per-step numpy
  over the candidate commands, same energy model, same regen table) as the baseline: the ratio
  baseline / library says what the library's loop costs or saves against the obvious code. The
  two must give the same fuel (checked).
* **DP** in the thesis configuration (Table 5.5: 2600 SOC points x 10 engine speeds x 3
  shifts) on UDDS through :func:`ems.strategies.run_strategy` (solve + replay): the first run
  in the process (it loads the numba kernels from their disk cache), then the median wall time
  of 3 more, state-control evaluations per second, peak memory (tracemalloc peak of a further
  run, and the process's maximum RSS); goal < 1 s and < 1 GB. ``benchmarks/bench_dp.py`` has
  the DP's own breakdown and its plain-numpy baseline.

Parameters are the thesis values (Tables 5.1 and 5.3), so the timings do not depend on a tuning
file. Run: ``python benchmarks/bench_ems.py [--repeat 5] [--soc-points 2600] [--json]
[--no-tracemalloc]``.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import sys
import time
import tracemalloc

import numpy as np

GOAL_CAUSAL_MS = 20.0
GOAL_DP_S = 1.0
GOAL_DP_MB = 1024.0


def _median_ms(fn, repeat: int) -> tuple[float, object]:
    out = fn()  # warm-up: imports, regen table, numba caches
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return 1000.0 * statistics.median(times), out


def plain_recms(problem, r_chg: float, r_dis: float, d_ex: float) -> tuple[float, float]:
    """The R-ECMS loop of :mod:`ems.strategies.recms` and :func:`ems.strategies.simulate`, plainly.

    One step at a time over the candidate commands (±1000 rpm at 500 rpm, plus off), each
    evaluated at its steady running point with the battery model of the problem, cost
    ``m_f + r / Q_LHV * P_res`` with the regen prediction, argmin over feasible candidates (the
    most-charging one when none is), then the APU start/stop rules and the actual step.
    Returns (fuel [g], final SOC).
    """
    from ems.strategies.loop import candidate_shifts
    from ems.strategies.recms import _predictor, drive_off_acceleration

    apu = problem.apu
    shifts = candidate_shifts(problem, 1000.0, 500.0)
    predictor = _predictor(problem.vehicle, float(problem.soc_target))
    a_off = drive_off_acceleration(problem.speed_mps[:-1], problem.accel_mps2)
    regen = predictor(problem.speed_mps[1:], a_off * d_ex)
    e_soc = problem.battery_energy_per_soc_j
    q = problem.q_lhv_j_per_g
    target = problem.soc_target
    soc, index, command, fuel = problem.soc_initial, 0, 0, 0.0
    for k in range(problem.n_steps):
        dt = float(problem.dt_s[k])
        cand = apu.command_candidates(np.array([command]), shifts)
        rate, p_apu, _ = apu.stage(cand, cand)
        soc_next, _, ok, _ = problem.advance(k, np.full(cand.shape, soc), p_apu)
        p_res = (target - (soc_next + regen[k])) * e_soc / dt
        cost = rate + np.where(p_res > 0, r_dis, r_chg) / q * p_res
        if ok.any():
            j = int(np.argmin(np.where(ok, cost, np.inf)))
        else:
            j = int(np.argmax(soc_next))
        command = int(cand[j])
        nxt = int(apu.follow(np.array(index), np.array(command)))
        rate1, p1, _ = apu.stage(np.array(index), np.array(nxt))
        soc_arr, _, _, _ = problem.advance(k, np.array([soc]), np.atleast_1d(p1))
        soc = float(soc_arr[0])
        fuel += float(rate1) * dt
        index = nxt
    return fuel, soc


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="timed runs per causal strategy")
    ap.add_argument("--soc-points", type=int, default=2600, help="DP SOC grid (thesis 2600)")
    ap.add_argument(
        "--no-tracemalloc", action="store_true", help="skip the second DP run under tracemalloc"
    )
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    if args.repeat < 1 or args.soc_points < 10:
        ap.error("--repeat must be >= 1 and --soc-points >= 10")

    from drivelines.vehicle.vehicle import get_vehicle
    from ems.strategies.problem import EnergyProblem
    from ems.strategies.registry import THESIS_PARAMETERS, run_strategy

    bevx = get_vehicle("bevx")
    problem = EnergyProblem(bevx, "udds")
    rows = {}
    for name in ("recms", "ecms"):
        params = THESIS_PARAMETERS[name]
        ms, res = _median_ms(
            lambda name=name, params=params: run_strategy(problem, name, params), args.repeat
        )
        rows[name] = {
            "median_ms": ms,
            "fuel_g": res.summary["fuel_g"],
            "goal_ms": GOAL_CAUSAL_MS,
            "goal_met": ms < GOAL_CAUSAL_MS,
        }
    p = THESIS_PARAMETERS["recms"]
    base_ms, (base_fuel, base_soc) = _median_ms(
        lambda: plain_recms(problem, p["r_chg"], p["r_dis"], p["d_ex"]), args.repeat
    )
    rows["recms"]["baseline_ms"] = base_ms
    rows["recms"]["baseline_fuel_g"] = base_fuel
    rows["recms"]["baseline_ratio"] = base_ms / rows["recms"]["median_ms"]
    rows["recms"]["baseline_agrees"] = bool(abs(base_fuel - rows["recms"]["fuel_g"]) < 1e-6)

    # DP: the first run (numba cache load), the timed runs, then the memory run
    t0 = time.perf_counter()
    run_strategy(problem, "dp", soc_points=args.soc_points)
    first = time.perf_counter() - t0
    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        dp = run_strategy(problem, "dp", soc_points=args.soc_points)
        walls.append(time.perf_counter() - t0)
    wall = statistics.median(walls)
    s = dp.summary
    peak_mb = None
    if not args.no_tracemalloc:
        tracemalloc.start()
        run_strategy(problem, "dp", soc_points=args.soc_points)
        peak_mb = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    rss_mb = rss / 2**20 if sys.platform == "darwin" else rss / 1024.0
    rows["dp"] = {
        "soc_points": args.soc_points,
        "wall_s": wall,
        "first_run_s": first,
        "solve_s": s["dp_solve_s"],
        "evaluations": s["dp_evaluations"],
        "evaluations_per_s": s["dp_evaluations"] / s["dp_solve_s"],
        "fuel_g": s["fuel_g"],
        "tracemalloc_peak_mb": peak_mb,
        "max_rss_mb": rss_mb,
        "goal_s": GOAL_DP_S,
        "goal_mb": GOAL_DP_MB,
        "goal_met": bool(wall < GOAL_DP_S and (peak_mb or rss_mb) < GOAL_DP_MB),
    }
    report = {"cycle": "udds", "steps": problem.n_steps, "parameters": "thesis", **rows}
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    r, e, d = rows["recms"], rows["ecms"], rows["dp"]
    print(f"BEVx on UDDS ({problem.n_steps} steps), thesis parameters, median of {args.repeat}")
    print(f"  {'run':34s} {'time':>12s} {'goal':>10s}  fuel g")
    print(
        f"  {'R-ECMS (run_strategy)':34s} {r['median_ms']:9.1f} ms {'< 20 ms':>10s}  "
        f"{r['fuel_g']:.2f}  {'met' if r['goal_met'] else 'NOT met'}"
    )
    print(
        f"  {'ECMS (run_strategy)':34s} {e['median_ms']:9.1f} ms {'< 20 ms':>10s}  "
        f"{e['fuel_g']:.2f}  {'met' if e['goal_met'] else 'NOT met'}"
    )
    print(
        f"  {'R-ECMS plain per-step numpy':34s} {r['baseline_ms']:9.1f} ms {'':>10s}  "
        f"{r['baseline_fuel_g']:.2f}  (baseline / library = {r['baseline_ratio']:.2f}x; "
        f"same fuel: {r['baseline_agrees']})"
    )
    mem = (
        f"tracemalloc peak {d['tracemalloc_peak_mb']:.0f} MB, "
        if d["tracemalloc_peak_mb"] is not None
        else ""
    )
    print(
        f"  {'DP ' + str(d['soc_points']) + ' SOC x 10 speeds x 3':34s} {d['wall_s']:10.2f} s "
        f"{'< 1 s':>10s}  {d['fuel_g']:.2f}  {'met' if d['goal_met'] else 'NOT met'}"
        f"  (median of 3; first run in the process {d['first_run_s']:.2f} s)"
    )
    print(
        f"      {d['evaluations']:.3g} state-control evaluations, "
        f"{d['evaluations_per_s']:.3g} /s; {mem}max RSS {d['max_rss_mb']:.0f} MB (< 1 GB)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
