"""The BEVx (Spark EV + APU) on UDDS with every energy-management strategy.

Runs DP (the offline optimum), R-ECMS, ECMS and the thermostat baseline on one charge-sustaining
UDDS test from the CS level (6.5 %), prints a comparison table (fuel, MPG, final SOC deviation,
fuel corrected to the DP's final SOC, engine starts, J1711, run time) and, with
``--plot PATH``, saves the SOC traces, engine speeds and operating points
(:func:`ems.plots.plot_runs`).

Run: ``python examples/bevx_ems.py [--cycle udds] [--mdt 10] [--soc-grid 2600]
[--plot bevx_udds.png]``.
"""

from __future__ import annotations

import argparse

from drivelines.vehicle.vehicle import get_vehicle
from ems.procedures.charge_sustaining import corrected_fuel_g, j1711, load_cs_cycle
from ems.strategies.problem import EnergyProblem
from ems.strategies.registry import run_strategy

STRATEGIES = ("dp", "recms", "ecms", "rule")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--cycle", default="udds", help="cycle (default udds; sc03 from the shared folder)"
    )
    ap.add_argument(
        "--mdt", type=float, default=0.0, help="dwell time of the causal strategies, s (default 0)"
    )
    ap.add_argument(
        "--soc-grid",
        type=int,
        default=2600,
        help="DP SOC grid points (default 2600, the thesis configuration)",
    )
    ap.add_argument("--plot", default=None, metavar="PATH", help="save a PNG of the runs")
    args = ap.parse_args(argv)

    bevx = get_vehicle("bevx")
    problem = EnergyProblem(bevx, load_cs_cycle(args.cycle))
    print(
        f"{bevx.name}: {problem.cycle.name}, {problem.distance_m / 1609.344:.2f} mi, "
        f"SOC {100 * problem.soc_initial:g} % -> target {100 * problem.soc_target:g} % "
        f"(window {100 * problem.soc_min:g}-{100 * problem.soc_max:g} %)"
    )
    results = {}
    for name in STRATEGIES:
        results[name] = run_strategy(
            problem, name, mdt_s=0.0 if name == "dp" else args.mdt, soc_points=args.soc_grid
        )
    dp_final = results["dp"].summary["soc_final"]
    dp_fuel = results["dp"].summary["fuel_g"]
    print(
        f"{'strategy':8s} {'fuel g':>8s} {'mpg':>6s} {'ΔSOC %':>8s} {'corr. g':>8s} "
        f"{'vs DP':>6s} {'starts':>6s} {'J1711':>5s} {'ms':>7s}"
    )
    for name, res in results.items():
        s = res.summary
        corr = corrected_fuel_g(problem, s, dp_final)
        print(
            f"{name:8s} {s['fuel_g']:8.1f} {s['mpg']:6.1f} {s['soc_deviation_pct']:+8.4f} "
            f"{corr:8.1f} {100 * dp_fuel / corr:5.1f}% {s['engine_starts']:6d} "
            f"{'ok' if j1711(problem, s)['ok'] else 'FAIL':>5s} "
            f"{1000 * s['runtime_s']:7.0f}"
        )
    print(
        "corr. g: fuel moved to the DP's final SOC at the APU's best efficiency; "
        "vs DP: DP fuel / corrected fuel"
    )
    print(
        "ms: wall time of the run; in a fresh environment the first compiled run also pays "
        "numba's one-off JIT compile (cached afterwards)"
    )
    if args.plot:
        from ems.plots import plot_runs

        plot_runs(list(results.values()), bevx, args.plot)
        print(f"saved {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
