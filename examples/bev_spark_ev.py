"""The baseline BEV (2015 Chevrolet Spark EV): EPA label, one cycle, performance.

Builds the vehicle from the registry (compiled 'bev' driveline + FASTSim/thesis components),
prints its EPA 2-cycle label, simulates UDDS backward and forward, and runs the full-pedal
acceleration test. Optional: ``--plot PATH`` saves the UDDS speed/torque/SOC figure.

Run: ``python examples/bev_spark_ev.py [--plot udds.png]``.
"""

from __future__ import annotations

import argparse

from drivelines.cycles.cycles import load_cycle
from drivelines.sim import backward, forward, performance
from drivelines.vehicle.vehicle import get_vehicle
from ems.procedures.bev import label


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plot", default=None, help="save a PNG of the UDDS run")
    args = ap.parse_args(argv)

    spark = get_vehicle("spark_ev")
    print(spark)
    print(
        f"  motor speed / wheel speed from the compiled model: "
        f"{spark.numeric.speed_ratio('mot'):.2f}"
    )

    lab = label(spark)
    print("EPA 2-cycle label (full-depletion tests, adjusted x0.7):")
    print(
        f"  city {lab['mpge_city_adj']:.1f}  highway {lab['mpge_highway_adj']:.1f}  "
        f"combined {lab['mpge_combined_adj']:.1f} MPGe   (label 128 / 109 / 119)"
    )
    print(
        f"  wall energy UDDS {lab['udds_wh_per_mi']:.1f}, HWFET {lab['hwfet_wh_per_mi']:.1f}"
        f" Wh/mi unadjusted;  range {lab['range_mi_adj']:.1f} mi adjusted (label 82)"
    )

    udds = load_cycle("udds")
    back = backward(spark, udds).summary()
    fwd = forward(spark, udds)
    print(
        f"UDDS from SOC {back['soc_initial']:.2f}: {back['wh_per_mi']:.1f} Wh/mi at the "
        f"battery, {back['wh_per_mi_ac']:.1f} from the wall; forward run "
        f"{fwd.summary()['wh_per_mi']:.1f} Wh/mi, max speed error "
        f"{fwd.summary()['max_speed_error_mph']:.3f} mph"
    )

    perf = performance(spark)
    print(
        f"performance ({perf['mass_kg']:.0f} kg): top speed {perf['top_speed_kph']:.1f} km/h, "
        f"0-48 km/h {perf['t_0_48_s']:.2f} s, 0-96 km/h {perf['t_0_96_s']:.2f} s"
    )

    if args.plot:
        from ems.cli import plot_run

        plot_run(backward(spark, udds), fwd, args.plot)
        print(f"saved {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
