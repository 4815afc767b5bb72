"""Tune the R-ECMS of the BEVx with NSGA-II and check the chosen set (thesis §5.3.5).

:func:`ems.tuning.nsga.tune` runs pymoo's NSGA-II on UDDS and HWFET separately (objectives: fuel
and the absolute final SOC deviation), keeps the solutions within 0.01 % SOC and takes the
per-parameter median (thesis Table 5.1); every generation is one vectorised batch run of the
whole population. The script prints the chosen parameters, the re-run of each cycle with them
(and US06, not tuned on), optionally the DP reference, and saves the Pareto fronts.

The defaults are a quick demonstration (population 60, 6 generations, about a second); the
thesis setting is ``--pop 200 --gens 15`` (a few seconds). ``--dask`` evaluates on a local
dask cluster (2 worker processes), the path a ``dask.distributed.Client`` of a real cluster
takes; ``--checkpoint PATH`` resumes an interrupted run.

Run: ``python examples/tune_recms.py [--pop 60] [--gens 6] [--dp] [--dask]
[--checkpoint run.ck] [--plot-prefix tuning]``.
"""

from __future__ import annotations

import argparse

from drivelines.vehicle.vehicle import get_vehicle
from ems.tuning.nsga import attach_dp, dp_reference, make_executor, plot_fronts, tune


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pop", type=int, default=60)
    ap.add_argument("--gens", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--dp", action="store_true", help="also solve the DP of each cycle")
    ap.add_argument("--dask", action="store_true", help="evaluate on a local dask cluster")
    ap.add_argument("--checkpoint", default=None, metavar="PATH")
    ap.add_argument(
        "--plot-prefix", default=None, metavar="PREFIX", help="save PREFIX_<cycle>_pareto.png"
    )
    args = ap.parse_args(argv)

    bevx = get_vehicle("bevx")
    with make_executor(2 if args.dask else None, dask=args.dask) as executor:
        result = tune(
            "recms",
            bevx,
            pop=args.pop,
            gens=args.gens,
            seed=args.seed,
            executor=executor,
            checkpoint=args.checkpoint,
            progress=False,
        )
    if args.dp:
        attach_dp(result, dp_reference(bevx))
    d = result.to_dict(front_points=False)
    print(
        f"R-ECMS tuning: population {args.pop} x {args.gens} generations on "
        f"{', '.join(d['settings']['cycles'])}, {d['evaluations']} simulations in "
        f"{d['runtime_s']:.1f} s"
    )
    print(
        "chosen (median of the kept solutions): "
        + ", ".join(f"{k} = {v:.4f}" for k, v in d["parameters"].items())
    )
    print(f"kept solutions per cycle: {d['selection']['kept_counts']}")
    print(
        f"{'cycle':6s} {'tuned':>5s} {'fuel g':>8s} {'ΔSOC %':>8s} {'starts':>6s} "
        f"{'best g':>8s} {'/ DP':>6s}"
    )
    for cycle, r in d["results"].items():
        best = "" if r.get("best_fuel_g") is None else f"{r['best_fuel_g']:.1f}"
        ratio = "" if r.get("fuel_ratio_to_dp") is None else f"{r['fuel_ratio_to_dp']:.3f}"
        print(
            f"{cycle:6s} {'yes' if r['tuned'] else 'no':>5s} {r['fuel_g']:8.1f} "
            f"{r['soc_deviation_pct']:+8.4f} {r['engine_starts']:6d} {best:>8s} "
            f"{ratio:>6s}"
        )
    print("best g: the least fuel among the kept solutions of that cycle (its own tuning)")
    for note in d["notes"]:
        print(f"note: {note}")
    if args.plot_prefix:
        for path in plot_fronts(result, args.plot_prefix):
            print(f"saved {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
