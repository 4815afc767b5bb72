"""Timing of the thesis-size R-ECMS tuning (issue goal: under 60 s on 2 cores).

Runs :func:`ems.tuning.nsga.tune` for R-ECMS on the BEVx at the thesis size (NSGA-II, population
200, 15 generations, UDDS and HWFET each; 6000 simulations) and prints the wall time of the
whole call (optimisation, selection and the re-runs of UDDS, HWFET and US06), the time of the
GA generations alone and the evaluations per second.

A warm-up tuning on a short cycle piece runs first so numba's compiled loop is loaded from its
cache (or compiled once) outside the timed call; ``--cold`` times the first call instead.

Run: ``python benchmarks/bench_tuning.py [--strategy recms|ecms] [--workers N [--dask]]
[--repeat N] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
import warnings

GOAL_S = 60.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--strategy", default="recms", choices=("recms", "ecms"))
    ap.add_argument("--pop", type=int, default=200)
    ap.add_argument("--gens", type=int, default=15)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=1, help="timed runs (median reported)")
    ap.add_argument(
        "--workers",
        type=int,
        default=None,
        help="evaluate on N worker processes (default: in-process)",
    )
    ap.add_argument("--dask", action="store_true", help="with --workers: a dask LocalCluster")
    ap.add_argument("--cold", action="store_true", help="no warm-up run")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    from drivelines.cycles.cycles import load_cycle
    from drivelines.vehicle.vehicle import get_vehicle
    from ems.tuning.nsga import make_executor, tune

    vehicle = get_vehicle("bevx")
    samples, result = [], None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        with make_executor(args.workers, args.dask) as executor:
            if not args.cold:
                short = load_cycle("udds").segment(0, 120, name="warmup")
                tune(
                    args.strategy,
                    vehicle,
                    cycles=[short],
                    pop=8,
                    gens=1,
                    progress=False,
                    check_cycles=(),
                    executor=executor,
                )
            for _ in range(max(1, args.repeat)):
                t0 = time.perf_counter()
                result = tune(
                    args.strategy,
                    vehicle,
                    pop=args.pop,
                    gens=args.gens,
                    seed=args.seed,
                    executor=executor,
                    progress=False,
                )
                samples.append(time.perf_counter() - t0)
    wall = statistics.median(samples)
    out = {
        "strategy": args.strategy,
        "pop": args.pop,
        "gens": args.gens,
        "cycles": result.settings["cycles"],
        "workers": args.workers,
        "dask": args.dask,
        "cpu_count": os.cpu_count(),
        "runs": len(samples),
        "wall_s": wall,
        "optimisation_s": result.optimisation_s,
        "evaluations": result.evaluations,
        "evaluations_per_s": result.evaluations / result.optimisation_s,
        "goal_s": GOAL_S,
        "goal_met": wall < GOAL_S,
        "parameters": result.parameters,
        "results": {
            c: {k: r[k] for k in ("fuel_g", "soc_deviation_pct", "engine_starts")}
            for c, r in result.results.items()
        },
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(
            f"{args.strategy} tuning, pop {args.pop} x {args.gens} generations on "
            f"{' + '.join(out['cycles'])} ({out['evaluations']} simulations), "
            f"{os.cpu_count()} CPUs, executor: "
            f"{'dask ' if args.dask else ''}{args.workers or 'in-process'}"
        )
        print(
            f"  whole tune() call   {wall:7.2f} s   (goal < {GOAL_S:.0f} s: "
            f"{'met' if out['goal_met'] else 'MISSED'})"
        )
        print(
            f"  GA generations      {result.optimisation_s:7.2f} s   "
            f"{out['evaluations_per_s']:.0f} evaluations/s"
        )
        print("  chosen: " + ", ".join(f"{k} = {v:.4f}" for k, v in result.parameters.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
