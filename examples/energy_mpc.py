"""Energy MPC on the BEVx: horizons and previews against the DP, R-ECMS and ECMS.

Runs the energy MPC (strategy ``mpc``, docs/mpc_energy.md) on one charge-sustaining cycle from
the CS level for each horizon, with the perfect and the noisy preview, plus R-ECMS and ECMS,
and compares every run with the DP solved to its own final SOC (same plant, same options).
Prints fuel, final SOC deviation, the fuel ratio to that DP, engine starts and the MPC's solve
time per step; ``--plot PATH`` saves the SOC traces and engine speeds (:func:`ems.plots.plot_runs`).

Run: ``python examples/energy_mpc.py [--cycle udds] [--horizons 10,30] [--seconds N]
[--plot mpc.png]`` (``--seconds N``: only the first N seconds of the cycle, for a quick look).
"""

from __future__ import annotations

import argparse

from drivelines.cycles.cycles import Cycle, load_cycle
from drivelines.vehicle.vehicle import get_vehicle
from ems.dp.reference import dp_at_final_soc
from ems.strategies.problem import EnergyProblem
from ems.strategies.registry import run_strategy


def _cycle(name: str, seconds: int | None) -> Cycle:
    c = load_cycle(name)
    if seconds is None:
        return c
    n = min(int(seconds) + 1, c.time_s.size)
    return Cycle(f"{name}_{seconds}s", c.time_s[:n], c.speed_mps[:n], c.grade[:n])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycle", default="udds", help="cycle (default udds)")
    ap.add_argument("--horizons", default="10,30", help="MPC horizons, s (default 10,30)")
    ap.add_argument("--seconds", type=int, default=None, help="only the first N s of the cycle")
    ap.add_argument("--soc-grid", type=int, default=2600, help="DP SOC grid points (2600)")
    ap.add_argument("--plot", default=None, metavar="PATH", help="save a PNG of the runs")
    args = ap.parse_args(argv)

    bevx = get_vehicle("bevx")
    problem = EnergyProblem(bevx, _cycle(args.cycle, args.seconds))
    print(f"{bevx.name}: {problem.cycle.name}, {problem.n_steps} s, SOC target 6.5 %")
    runs = {}
    for h in (float(x) for x in args.horizons.split(",") if x.strip()):
        for preview in ("perfect", "noisy"):
            params = {"horizon_s": h, "preview": preview}
            runs[f"mpc {h:g}s {preview}"] = run_strategy(problem, "mpc", params)
    for name in ("recms", "ecms"):
        runs[name] = run_strategy(problem, name)
    print(
        f"{'run':20s} {'fuel g':>8s} {'ΔSOC %':>8s} {'DP@SOC g':>8s} {'/ DP':>6s} "
        f"{'starts':>6s} {'solve ms':>9s}"
    )
    for name, res in runs.items():
        s = res.summary
        dp = dp_at_final_soc(problem, s["soc_final"], args.soc_grid)["fuel_g"]
        solve = f"{s['solve_time_ms_median']:9.2f}" if "solve_time_ms_median" in s else f"{'-':>9s}"
        ratio = f"{s['fuel_g'] / dp:6.3f}" if dp > 0 else f"{'-':>6s}"  # DP without fuel
        print(
            f"{name:20s} {s['fuel_g']:8.1f} {s['soc_deviation_pct']:+8.4f} {dp:8.1f} "
            f"{ratio} {s['engine_starts']:6d} {solve}"
        )
    print(
        "DP@SOC g: the DP solved to the run's own final SOC ('-': it needs no fuel); "
        "solve ms: median per decision"
    )
    if args.plot:
        from ems.plots import plot_runs

        plot_runs(list(runs.values()), bevx, args.plot)
        print(f"saved {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
