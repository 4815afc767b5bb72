"""``ems antijerk VEHICLE``: the drivability MPC against the open-loop and rate-limited request.

A tip-in and tip-out of the driver's torque request on a vehicle with a flexible drive shaft
(:mod:`ems.mpc.antijerk`); prints the peak jerk, rise time, settling time and twist overshoot
of the three controllers, the MPC's solve times, constraint violations and fallbacks, and the
goal verdicts (``--json [FILE]``: one JSON object; ``--plot FILE``: the figure). A vehicle
without a flexible shaft is refused with one line naming the vehicles that have one (exit 2).
"""

from __future__ import annotations

import json
from pathlib import Path

from drivelines.cli_support import parse_pairs
from drivelines.errors import DrivelineError, ParameterError
from drivelines.outputs import PICTURE_SUFFIXES, OutputPlan, command_inputs
from drivelines.results import jsonable

__all__ = ["add_antijerk", "flexible_vehicles"]

_EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "vehicles"


def flexible_vehicles() -> list[str]:
    """Bundled vehicles and example vehicle files whose driveline has a flexible shaft."""
    from drivelines.vehicle.vehicle import available_vehicles, get_vehicle
    from ems.mpc.model import flexible_shafts

    names = list(available_vehicles())
    if _EXAMPLES.is_dir():
        names += [str(p.relative_to(Path.cwd())) if p.is_relative_to(Path.cwd()) else str(p)
                  for p in sorted(_EXAMPLES.glob("*.toml"))]  # fmt: skip
    out = []
    for name in names:
        try:
            states = get_vehicle(name).model.states
        except DrivelineError:
            continue
        if flexible_shafts(states):
            out.append(name)
    return out


def _cmd_antijerk(args) -> int:
    from drivelines.vehicle.vehicle import get_vehicle
    from ems.mpc.antijerk import AntijerkScenario, antijerk_problem, run_antijerk, summary
    from ems.mpc.model import flexible_shafts

    plan = OutputPlan(command_inputs(args.vehicle, ()))
    json_file = args.json if args.json not in (None, "-") else None
    plan.add("--json", json_file, (".json",))
    plan.add("--plot", args.plot, PICTURE_SUFFIXES)
    scenario = AntijerkScenario(
        horizon=args.horizon,
        dt_s=args.dt,
        solver=args.solver,
        rise_metric=args.budget,
        codegen=args.codegen,
    )  # every value checked here, before the vehicle is built or anything solved
    from ems.mpc.checks import check_horizon

    check_horizon(args.horizon, 200)
    vehicle = get_vehicle(args.vehicle, parse_pairs(args.param))
    if not flexible_shafts(vehicle.model.states):
        have = ", ".join(flexible_vehicles()) or "none"
        raise ParameterError(
            f"vehicle '{vehicle.name}' has no flexible drive shaft (states "
            f"{', '.join(vehicle.model.states)}); vehicles with one: {have}"
        )
    antijerk_problem(vehicle, scenario)  # the vehicle against the scenario, before any solve
    out = run_antijerk(vehicle, scenario)
    figures = summary(out)
    with plan:  # all outputs or none
        if args.plot:
            from ems.mpc.plot import plot_antijerk

            plot_antijerk(out, args.plot)
        if json_file:
            from drivelines.fileio import write_atomic

            text = json.dumps(jsonable(figures), indent=2) + "\n"
            write_atomic(json_file, lambda fh: fh.write(text))
    with plan.report():
        if args.json == "-":
            print(json.dumps(jsonable(figures), indent=2))
        else:
            _print(figures)
    return 0


def _print(f: dict) -> None:
    kinds = ("open_loop", "rate_limited", "mpc")
    print(
        f"{f['vehicle']}: anti-jerk, shaft {f['shaft']}, dt {1e3 * f['dt_s']:g} ms, "
        f"horizon {f['horizon']}, solver {f['solver']}"
    )
    print(f"{'':22s}{'open loop':>12s}{'rate-limited':>14s}{'MPC + KF':>12s}")
    for key, label, scale in (
        ("peak_jerk_mps3", "peak jerk [m/s^3]", 1.0),
        ("rise_time_s", "rise time [ms]", 1e3),
        ("settling_time_s", "settling time [ms]", 1e3),
        ("twist_overshoot_pct", "twist overshoot [%]", 1.0),
    ):
        vals = "".join(
            f"{scale * f[key][k]:>{w}.1f}" for k, w in zip(kinds, (12, 14, 12), strict=True)
        )
        print(f"{label:22s}{vals}")
    g, tu = f["goals"], f["tuning"]
    print(
        f"budget: {tu['budget_metric']} <= {1e3 * tu['budget_s']:.1f} ms; rate limit "
        f"{tu['rate_limit_nm_s']:.0f} N·m/s; MPC jerk limit {tu['mpc_jerk_limit_mps3']:.1f} m/s^3"
    )
    print(
        f"MPC: solve median {f['solve_time_ms_median']:.3f} ms, p99 {f['solve_time_ms_p99']:.3f} ms, "
        f"max {f['solve_time_ms_max']:.3f} ms ({f['solve_steps']} steps; each QP again, fastest of 5: "
        f"median {f['solve_time_ms_repeat']['median']:.3f}, max {f['solve_time_ms_repeat']['max']:.3f} ms)"
    )
    print(
        f"violations {f['constraint_violations']}; fallbacks "
        f"{f['fallbacks']}; twist estimate rms error {1e3 * f['twist_estimate_rms_error_rad']:.3f} mrad"
    )
    if f["peak_jerk_bound_at_budget_mps3"] is not None:
        print(f"lowest peak jerk any controller can have within the budget: "
              f"{f['peak_jerk_bound_at_budget_mps3']:.1f} m/s^3 (a ramp)")  # fmt: skip
    print(
        f"goals: jerk reduction {g['jerk_reduction_pct']:.1f} % "
        f"({'met' if g['jerk_reduction_ge_50pct'] else 'MISSED'} >= 50 %), within budget "
        f"{'yes' if g[tu['budget_metric'] + '_within_budget'] else 'NO'}, no violations "
        f"{'yes' if g['no_violations'] else 'NO'}"
    )


def add_antijerk(sub) -> None:
    """``ems antijerk``."""
    from ems.mpc.linear import DEFAULT_SOLVER, SOLVERS

    a = sub.add_parser("antijerk", help="drivability MPC on a flexible drive shaft (tip-in/out)")
    a.add_argument(
        "vehicle", help="vehicle with a flexible shaft (examples/vehicles/spark_ev_flexible.toml)"
    )
    a.add_argument(
        "--horizon", type=int, default=20, metavar="N", help="MPC horizon, steps (default 20)"
    )
    a.add_argument(
        "--dt", type=float, default=0.01, metavar="S", help="control period, s (default 0.01)"
    )
    a.add_argument(
        "--solver",
        choices=tuple(SOLVERS),
        default=DEFAULT_SOLVER,
        help=f"conic solver (default {DEFAULT_SOLVER})",
    )
    a.add_argument(
        "--codegen",
        action="store_true",
        help="solve through generated, compiled C code (daqp; falls back with a note)",
    )
    a.add_argument(
        "--budget",
        choices=("rise_time_s", "settling_time_s"),
        default="rise_time_s",
        help="the time both tuned controllers must reach within 1.2x the open loop's (default rise_time_s)",
    )
    a.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="vehicle parameter override (repeatable)",
    )
    a.add_argument(
        "--json",
        nargs="?",
        const="-",
        default=None,
        metavar="FILE",
        help="JSON object (to FILE if given)",
    )
    a.add_argument("--plot", default=None, metavar="FILE", help="save the figure (png, pdf, svg)")
    a.set_defaults(func=_cmd_antijerk)
