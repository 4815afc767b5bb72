"""Backward BEV simulation against FASTSim 3.x, measured in the same process.

For UDDS and HWFET this prints the median wall time of repeated runs of

* ours: :func:`drivelines.sim.simulate.backward` of the Spark EV (vectorised numpy, with the
  electrical side, battery current and SOC);
* FASTSim 3.x: ``SimDrive(vehicle, cycle).run()`` (construction not timed) of its bundled BEV
  resource "2020 Chevrolet Bolt EV thrml.yaml" (and every other BEV it ships, for reference),
  with the cycle resources of the same name (FASTSim's own copies of the EPA schedules);

and the ratio FASTSim / ours (goal: >= 10). It also prints the forward simulation speed in
simulated seconds per wall second (PI driver, 0.1 s step, UDDS). The vehicles differ (Spark EV
here, Bolt EV there), so the comparison is of simulation cost per cycle, not of results;
each side records its full time series (FASTSim's default ``save_interval = 1``).

Run: ``python benchmarks/bench_bev_vs_fastsim.py [--repeat N] [--json]``. Needs the ``bench``
extra (``pip install fastsim``); without it the script says so and exits with code 0.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
import warnings

GOAL_RATIO = 10.0
FASTSIM_BEV = "2020 Chevrolet Bolt EV thrml.yaml"


def _median_s(fn, repeat: int, setup=None) -> float:
    """Median wall time of ``fn(setup())`` (the setup is not timed)."""
    fn(setup() if setup else None)  # warm-up (imports, caches)
    times = []
    for _ in range(repeat):
        arg = setup() if setup else None
        t0 = time.perf_counter()
        fn(arg)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _fastsim_bevs(fsim) -> list[str]:
    names = []
    for res in fsim.Vehicle.list_resources():
        name = str(res)
        try:
            veh = fsim.Vehicle.from_resource(name)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                pt = veh.to_dict().get("pt_type", {})
        except Exception:  # noqa: BLE001 - a resource that does not load is skipped
            continue
        if isinstance(pt, dict) and "BEV" in pt:
            names.append(name)
    names.sort(key=lambda n: (n != FASTSIM_BEV, n))
    return names


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=21, help="timed repeats per item (median)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    try:
        import fastsim as fsim
    except ImportError:
        print(
            "bench_bev_vs_fastsim: fastsim is not installed (pip install 'fastsim>=3', "
            "the 'bench' extra); nothing to compare against."
        )
        return 0

    from drivelines.cycles.cycles import load_cycle
    from drivelines.sim import backward, forward
    from drivelines.vehicle.vehicle import get_vehicle

    vehicle = get_vehicle("spark_ev")
    bevs = _fastsim_bevs(fsim)
    if not bevs:
        print(
            "bench_bev_vs_fastsim: this fastsim ships no BEV vehicle resource; nothing to "
            "compare against."
        )
        return 0
    rows = []
    for cycle_name in ("udds", "hwfet"):
        cyc = load_cycle(cycle_name)
        ours = _median_s(lambda _, cyc=cyc: backward(vehicle, cyc), args.repeat)
        fs_cyc = fsim.Cycle.from_resource(f"{cycle_name}.csv")
        for bev in bevs:
            veh = fsim.Vehicle.from_resource(bev)

            theirs = _median_s(
                lambda sd: sd.run(),
                max(5, args.repeat // 2),
                setup=lambda veh=veh, fs_cyc=fs_cyc: fsim.SimDrive(veh, fs_cyc),
            )
            rows.append(
                {
                    "cycle": cycle_name,
                    "fastsim_vehicle": bev,
                    "ours_ms": ours * 1e3,
                    "fastsim_ms": theirs * 1e3,
                    "ratio": theirs / ours,
                }
            )
    udds = load_cycle("udds")
    t_fwd = _median_s(lambda _: forward(vehicle, udds, dt_s=0.1), max(3, args.repeat // 5))
    fwd_rate = udds.duration_s / t_fwd
    primary = [r for r in rows if r["fastsim_vehicle"] == bevs[0]]
    ok = all(r["ratio"] >= GOAL_RATIO for r in primary)
    result = {
        "fastsim_version": getattr(fsim, "__version__", "3.x"),
        "rows": rows,
        "forward_udds_s": t_fwd,
        "forward_sim_s_per_wall_s": fwd_rate,
        "goal_ratio": GOAL_RATIO,
        "goal_met": ok,
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"backward simulation, median of repeats (fastsim {result['fastsim_version']})")
    print(f"{'cycle':6s} {'FASTSim vehicle':36s} {'ours':>9s} {'FASTSim':>9s} {'ratio':>7s}")
    for r in rows:
        print(
            f"{r['cycle']:6s} {r['fastsim_vehicle']:36s} {r['ours_ms']:7.2f}ms "
            f"{r['fastsim_ms']:7.2f}ms {r['ratio']:6.1f}x"
        )
    print(
        f"goal: ours >= {GOAL_RATIO:g}x faster than FASTSim ({bevs[0]}): "
        f"{'met' if ok else 'NOT met'}"
    )
    print(
        f"forward simulation (PI driver, dt 0.1 s, UDDS {udds.duration_s:g} s): "
        f"{t_fwd * 1e3:.0f} ms = {fwd_rate:,.0f} simulated s per wall s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
