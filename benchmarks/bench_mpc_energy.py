"""Solve-time distribution of the energy MPC (strategy ``mpc``) per horizon, closed loop.

Runs ``ems run bevx udds --strategy mpc --horizon H`` for each horizon (perfect preview by
default) and prints, per horizon, the median / p90 / max time of one horizon solve (the DP
inside the horizon, :mod:`ems.strategies.horizon_dp`) over every decision of the cycle, with
the run's fuel and final SOC deviation. Performance goal (issue 12): median <= 20 ms per step at
30 s, printed as a ratio. Timings vary by +-20 % on the shared 2-core machine.

``run(horizons=(...)) -> dict`` is what ``benchmarks/bench_mpc.py`` calls.

Usage::

    python benchmarks/bench_mpc_energy.py [--horizons 5,10,20,30,60] [--cycle udds]
                                          [--preview perfect|noisy] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import time

#: The goal on the median solve time at the 30 s horizon [ms].
GOAL_MEDIAN_MS = 20.0
DEFAULT_HORIZONS = (5, 10, 20, 30, 60)


def run(
    horizons=DEFAULT_HORIZONS,
    cycle: str = "udds",
    preview: str = "perfect",
    vehicle: str = "bevx",
) -> dict:
    """Closed-loop runs of the energy MPC, one per horizon [s]; solve-time statistics [ms].

    Returns
    -------
    dict
        ``{"cycle", "vehicle", "preview", "machine_note", "horizons": {str(H): {"horizon_s",
        "solves", "median_ms", "p90_ms", "max_ms", "fuel_g", "soc_deviation_pct",
        "mpc_fallbacks", "run_s"}}}``
    """
    from drivelines.vehicle.vehicle import get_vehicle
    from ems.strategies.problem import EnergyProblem
    from ems.strategies.registry import run_strategy

    problem = EnergyProblem(get_vehicle(vehicle), cycle)
    out: dict = {
        "cycle": cycle,
        "vehicle": vehicle,
        "preview": preview,
        "machine_note": f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} at start",
        "horizons": {},
    }
    for h in horizons:
        t0 = time.perf_counter()
        s = run_strategy(problem, "mpc", {"horizon_s": float(h), "preview": preview}).summary
        out["horizons"][str(int(h))] = {
            "horizon_s": float(h),
            "solves": int(s["mpc_solves"]),
            "median_ms": float(s["solve_time_ms_median"]),
            "p90_ms": float(s["solve_time_ms_p90"]),
            "max_ms": float(s["solve_time_ms_max"]),
            "fuel_g": float(s["fuel_g"]),
            "soc_deviation_pct": float(s["soc_deviation_pct"]),
            "mpc_fallbacks": int(s["mpc_fallbacks"]),
            "run_s": time.perf_counter() - t0,
        }
    return out


def _print(out: dict) -> None:
    print(
        f"energy MPC on {out['vehicle']} {out['cycle']}, {out['preview']} preview "
        f"({out['machine_note']})"
    )
    print("horizon s | solves | median ms | p90 ms | max ms | fuel g | dSOC % | fallbacks | run s")
    for r in out["horizons"].values():
        print(
            f"{r['horizon_s']:9.0f} | {r['solves']:6d} | {r['median_ms']:9.2f} | {r['p90_ms']:6.2f}"
            f" | {r['max_ms']:6.2f} | {r['fuel_g']:6.1f} | {r['soc_deviation_pct']:+.4f} |"
            f" {r['mpc_fallbacks']:9d} | {r['run_s']:5.1f}"
        )
    h30 = out["horizons"].get("30")
    if h30:
        ratio = h30["median_ms"] / GOAL_MEDIAN_MS
        verdict = "met" if ratio <= 1 else "MISSED"
        print(
            f"goal median <= {GOAL_MEDIAN_MS:g} ms at 30 s: {h30['median_ms']:.2f} ms, "
            f"ratio {ratio:.2f} ({verdict})"
        )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizons", default=",".join(str(h) for h in DEFAULT_HORIZONS))
    ap.add_argument("--cycle", default="udds")
    ap.add_argument("--preview", choices=("perfect", "noisy"), default="perfect")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    horizons = [float(h) for h in args.horizons.split(",") if h.strip()]
    out = run(horizons, args.cycle, args.preview)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        _print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
