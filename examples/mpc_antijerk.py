"""Anti-jerk MPC on the Spark EV with a flexible drive shaft: tip-in and tip-out of the driver's
torque request, three controllers on the same truth plant (nonlinear road load, noisy motor and
wheel speeds): the open-loop step, a rate-limited request and the MPC with a Kalman filter.

The layer by hand: discretise the vehicle's driveline, build the MPC and the filter, run the
comparison (:func:`ems.mpc.antijerk.run_antijerk`), print the table and the goal verdicts.
``--budget settling_time_s`` tunes both the rate limiter and the MPC to the time to settle
within 10 % of the request instead of the first 90 % crossing (docs/mpc.md).

``--nonlinear`` reruns the chosen MPC with the quadratic road law in its prediction (ipopt).

Run: ``python examples/mpc_antijerk.py [--budget settling_time_s] [--quick] [--nonlinear]
[--plot out.png]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from drivelines.vehicle.vehicle import get_vehicle
from ems.mpc.antijerk import (
    AntijerkScenario,
    antijerk_problem,
    metrics,
    run_antijerk,
    simulate_controller,
    summary,
)
from ems.mpc.model import discretize

VEHICLE = Path(__file__).resolve().parent / "vehicles" / "spark_ev_flexible.toml"


def _nonlinear(out: dict) -> None:
    """The chosen MPC again with the coast-down law in the prediction, solved by ipopt (jerk
    bound at the samples only, so the linear MPC is rerun the same way beside it)."""
    import dataclasses

    pb0 = out["problem"]
    pb = antijerk_problem(pb0.vehicle, dataclasses.replace(pb0.scenario, rate_substeps=1))
    ol = out["runs"]["open_loop"]
    for kind in ("mpc", "nmpc"):
        run = simulate_controller(pb, kind, jerk_limit=out["jerk_limit_mps3"])
        m = metrics(pb, run, ol)
        st = run["solve_times_s"] * 1e3
        print(
            f"{'ipopt (nonlinear road law)' if kind == 'nmpc' else 'QP (linear, same bounds)':27s}"
            f" peak jerk {m['peak_jerk_mps3']:.2f} m/s3, rise {1e3 * m['rise_time_s']:.0f} ms, "
            f"solve median {np.median(st):.3f} ms, max {np.max(st):.3f} ms, "
            f"fallbacks {run['fallbacks']}"
        )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", choices=("rise_time_s", "settling_time_s"), default="rise_time_s")
    ap.add_argument("--quick", action="store_true", help="three MPC jerk limits instead of ten")
    ap.add_argument("--plot", help="save the figure (PNG) here")
    ap.add_argument(
        "--nonlinear",
        action="store_true",
        help="also run the MPC with the quadratic road law in its prediction (ipopt)",
    )
    args = ap.parse_args(argv)
    vehicle = get_vehicle(VEHICLE)
    model = discretize(vehicle.numeric, 0.01)
    shuffle = vehicle.model.modal(vehicle.numeric.parameters).shuffle
    print(f"{vehicle.name}: states {', '.join(model.states)}; outputs {', '.join(model.outputs)}")
    print(
        f"shuffle mode {shuffle.frequency_hz:.2f} Hz, zeta {shuffle.damping_ratio:.3f}: "
        f"dt = 10 ms is {1 / (shuffle.damped_frequency_hz * 0.01):.0f} samples per period"
    )
    limits = (0.05, 0.3, 0.8) if args.quick else AntijerkScenario().jerk_limits
    out = run_antijerk(vehicle, AntijerkScenario(rise_metric=args.budget, jerk_limits=limits))
    f = summary(out)
    print(f"{'controller':14s}{'peak jerk':>11s}{'rise':>8s}{'settle':>8s}{'overshoot':>11s}")
    for kind in ("open_loop", "rate_limited", "mpc"):
        print(
            f"{kind:14s}{f['peak_jerk_mps3'][kind]:>8.1f} m/s3"
            f"{1e3 * f['rise_time_s'][kind]:>5.0f} ms{1e3 * f['settling_time_s'][kind]:>5.0f} ms"
            f"{f['twist_overshoot_pct'][kind]:>9.1f} %"
        )
    tu = f["tuning"]
    print(
        f"budget {tu['budget_metric']} <= {1e3 * tu['budget_s']:.1f} ms: rate limit "
        f"{tu['rate_limit_nm_s']:.0f} N·m/s, MPC jerk limit {tu['mpc_jerk_limit_mps3']:.1f} m/s3"
    )
    print(
        f"jerk reduction {f['goals']['jerk_reduction_pct']:.1f} % vs the open loop; "
        f"violations {f['constraint_violations']}; fallbacks {f['fallbacks']}"
    )
    st = out["runs"]["mpc"]["solve_times_s"] * 1e3
    print(f"QP solve ({f['solver']}): median {np.median(st):.3f} ms, max {np.max(st):.3f} ms")
    print(f"twist estimate rms error {1e3 * f['twist_estimate_rms_error_rad']:.3f} mrad")
    if args.nonlinear:
        _nonlinear(out)
    if args.plot:
        from ems.mpc.plot import plot_antijerk

        plot_antijerk(out, args.plot)
        print("saved", args.plot)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
