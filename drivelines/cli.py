"""Command line: ``drivelines show|templates|cycles|perf|export`` (also ``python -m drivelines``).

Errors on bad input print one line on stderr and exit with code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from drivelines.cli_support import OneLineParser, parse_pairs, refuse_options, run_command
from drivelines.errors import ParameterError
from drivelines.outputs import OutputPlan


def _load_target(target: str):
    from drivelines.model import templates
    from drivelines.model.toml_file import load_topology

    if target.endswith(".toml"):
        return load_topology(target)
    return templates.get(target)


def _model_report(model, params, symbolic: bool, exact: bool = False) -> dict:
    from drivelines.model.analysis import analyse, analyse_exact, exact_summary

    nm = model.numeric(params)
    verdict = analyse(model, params)
    report = {
        "name": model.name,
        "mode": {k: v for k, v in model.mode.items()},
        "reduction": model.reduction,
        "states": list(model.states),
        "inputs": list(model.inputs),
        "disturbances": list(model.disturbances),
        "outputs": list(model.outputs),
        "parameters": nm.parameters,
        "A": nm.A.tolist(),
        "B": nm.B.tolist(),
        "H": nm.H.tolist(),
        "C": nm.C.tolist(),
        "D": nm.D.tolist(),
        "controllable": verdict.controllable,
        "observable": verdict.observable,
        "analysis": verdict.to_dict(),
    }
    if symbolic:
        report["symbolic"] = model.symbolic_strings()
        report["structured"] = model.structured_equations().to_dict()
    if exact:
        report["exact"] = exact_summary(analyse_exact(model, params))
    return report


def _print_text(model, report: dict, expanded: bool = False) -> None:
    import numpy as np

    from drivelines.model.analysis import Verdict, exact_text

    mode = ", ".join(f"{k}={v}" for k, v in report["mode"].items()) or "none"
    print(
        f"model {report['name']}  (mode: {mode}"
        + (f"; reduction: {report['reduction']}" if report["reduction"] else "")
        + ")"
    )
    print(f"  states  x = [{', '.join(report['states'])}]")
    print(f"  inputs  u = [{', '.join(report['inputs'])}]   [N·m]")
    print("  load    l = [F_road]   [N]")
    print(f"  outputs y = [{', '.join(report['outputs'])}]")
    if expanded:
        print("equations (x' = A x + B u + H l, y = C x):")
    else:
        print("equations (structured; --expanded for x' = A x + B u + H l multiplied out):")
    for line in model.equations(expanded=expanded):
        print("  " + line)
    np.set_printoptions(precision=5, suppress=False, linewidth=110)
    for key in ("A", "B", "H", "C"):
        print(f"{key} =\n{np.array(report[key])}")
    print(Verdict(**report["analysis"]).summary())
    if "exact" in report:
        print(exact_text(report["exact"]))


def _cmd_show(args) -> int:
    from drivelines.model.modes import mode_from_arguments

    if args.latex:  # only the fragment: the options of the other outputs do not apply
        refuse_options(args, ("symbolic", "modal", "exact"), "does not apply with --latex")
    if args.json:
        refuse_options(args, ("expanded",), "applies to the text output, not with --json")
    else:
        refuse_options(args, ("symbolic",), "applies to --json only")
    topo = _load_target(args.target)
    mode = mode_from_arguments(topo, args.mode)
    params = parse_pairs(args.param, "--param")
    model = topo.compile(mode, outputs=args.output, reduction=args.reduce)
    if args.latex:
        if args.json or args.expanded:
            raise ParameterError(
                "--latex prints only the LaTeX fragment: drop "
                + ("--json" if args.json else "--expanded")
            )
        model.resolve_parameters(params)  # a bad --param still fails
        print(model.latex(), end="")
        return 0
    report = _model_report(model, params, args.symbolic, args.exact)
    modal = model.modal(params) if args.modal else None
    if modal is not None:
        report["modal"] = modal.to_dict()  # {"modes": [...], "real_modes": [...]}
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        _print_text(model, report, expanded=args.expanded)
        if modal is not None:
            print("\n".join(modal.table()))
    return 0


def _cmd_modes(args) -> int:
    from drivelines.model.modes import (
        check_limit,
        format_modes,
        mode_combinations,
        mode_from_arguments,
        modes_report,
    )

    topo = _load_target(args.target)
    combos = mode_combinations(
        topo, mode_from_arguments(topo, args.mode), limit=check_limit(args.limit)
    )
    report = modes_report(topo, combos)
    print(json.dumps(report, indent=2) if args.json else format_modes(report))
    return 0


def _cmd_draw(args) -> int:
    from drivelines.model.draw import check_format, draw_topology
    from drivelines.model.modes import mode_from_arguments

    check_format(args.output)
    plan = OutputPlan([args.target])  # checked before any work, written all or none
    plan.add("-o", args.output)
    topo = _load_target(args.target)
    with plan:
        draw_topology(topo, args.output, mode=mode_from_arguments(topo, args.mode))
    with plan.report():
        print(f"wrote {args.output}")
    return 0


def _cmd_reference(args) -> int:
    from drivelines.model.reference import reference_markdown

    print(reference_markdown(), end="")
    return 0


def _cmd_templates(args) -> int:
    from drivelines.model.templates import TEMPLATES

    if args.json:
        print(
            json.dumps(
                [{"name": t.name, "summary": t.summary} for t in TEMPLATES.values()], indent=2
            )
        )
    else:
        for t in TEMPLATES.values():
            print(f"{t.name:18s} {t.summary}")
    return 0


def _cmd_cycles(args) -> int:
    from drivelines.cycles.cycles import cycles_summary

    bad: list = []  # malformed user files: reported on stderr, the others still listed
    rows = cycles_summary(args.cycle_dir, errors=bad)
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        for r in rows:
            print(
                f"{r['name']:8s} {r['duration_s']:7.0f} s  {r['distance_mi']:6.2f} mi  "
                f"max {r['max_speed_mph']:5.1f} mph  {r['stops']:3d} stops"
            )
    if bad:  # one line, as every error (several bad files: "N problems: a; b")
        many = f"{len(bad)} cycle files cannot be read: " if len(bad) > 1 else ""
        print(f"drivelines: error: {many}{'; '.join(map(str, bad))}", file=sys.stderr)
    return 2 if bad else 0


def _cmd_perf(args) -> int:
    from drivelines.sim import performance
    from drivelines.vehicle import get_vehicle

    params = parse_pairs(args.param, "--param")
    if {"m", "load_kg"} & set(params):
        refuse_options(args, ("load_kg",), "does not apply with --param m or load_kg")
    vehicle = get_vehicle(args.vehicle, params)
    if not args.load_kg >= 0:
        raise ParameterError(f"--load-kg: must be >= 0, got {args.load_kg:g}")
    out = performance(vehicle, load_kg=args.load_kg, dt_s=args.dt, duration_s=args.duration)
    if args.json:
        print(json.dumps(out, indent=2))
    else:

        def fmt(x):
            return "not reached" if x is None else f"{x:.2f} s"

        print(
            f"{out['vehicle']} full-pedal acceleration (forward, traction-limited, "
            f"mass {out['mass_kg']:.0f} kg)"
        )
        print(f"  top speed  {out['top_speed_kph']:.1f} km/h")
        for key, label in (
            ("t_0_48_s", "0-48 km/h"),
            ("t_0_96_s", "0-96 km/h"),
            ("t_0_100_s", "0-100 km/h"),
            ("t_60_100_s", "60-100 km/h"),
            ("t_80_120_s", "80-120 km/h"),
        ):
            print(f"  {label:11s} {fmt(out[key])}")
        print(f"  traction-limited for {out['traction_limited_s']:.2f} s")
    return 0


def _cmd_export(args) -> int:
    from drivelines.model.fmu import check_output_path

    check_output_path(args.fmu)  # refuse a bad target before compiling anything
    OutputPlan([args.target]).add("--fmu", args.fmu, (".fmu",), staged=False)  # one file
    topo = _load_target(args.target)
    model = topo.compile(
        parse_pairs(args.mode, "--mode"), outputs=args.output, reduction=args.reduce
    )
    info = model.to_fmu(args.fmu, parse_pairs(args.param, "--param"))
    v = info.variables
    print(
        f"wrote {info.path} (FMI 3.0 model exchange, {info.platform}, "
        f"{info.size_bytes / 1024:.1f} KiB, {info.seconds:.2f} s)"
    )
    for key in ("parameters", "inputs", "outputs", "states"):
        print(f"  {key:10s} {', '.join(v[key])}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``drivelines`` command."""
    p = OneLineParser(prog="drivelines", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    _add_show(sub)
    _add_modes(sub)
    _add_draw(sub)
    _add_reference(sub)
    _add_templates(sub)
    _add_cycles(sub)
    _add_perf(sub)
    _add_export(sub)
    return p


def _add_show(sub) -> None:
    """``drivelines show``."""
    s = sub.add_parser("show", help="compile a template or TOML topology and print its model")
    s.add_argument("target", help="template name (see 'drivelines templates') or a .toml file")
    s.add_argument(
        "--mode",
        action="append",
        default=[],
        metavar="NAME|BLOCK=STATE",
        help="a named mode (ev1) and/or block modes, e.g. cl=open or tr=3, "
        "overriding it (repeatable)",
    )
    s.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="parameter override in SI units, e.g. m=1400 (repeatable)",
    )
    s.add_argument(
        "--output",
        action="append",
        default=[],
        metavar="BLOCK",
        help="extra output: a block speed, BLOCK.PORT or a state (repeatable)",
    )
    s.add_argument(
        "--reduce", default=None, metavar="NAME", help="apply a named reduction (split: 'beta')"
    )
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.add_argument(
        "--symbolic",
        action="store_true",
        help="JSON: include symbolic A, B, H, C and the structured form",
    )
    s.add_argument(
        "--expanded",
        action="store_true",
        help="print x' = A x + B u + H l multiplied out instead of the structured form",
    )
    s.add_argument(
        "--latex",
        action="store_true",
        help="print the structured equations as a LaTeX fragment (amsmath align)",
    )
    s.add_argument(
        "--modal",
        action="store_true",
        help="also print natural frequencies, damping ratios and mode shapes",
    )
    s.add_argument(
        "--exact",
        action="store_true",
        help="also the exact verdict in rational arithmetic at the parameters",
    )
    s.set_defaults(func=_cmd_show)


def _add_modes(sub) -> None:
    """``drivelines modes``."""
    m = sub.add_parser(
        "modes", help="list the mode combinations (clutch states x gears) and what each compiles to"
    )
    m.add_argument("target", help="template name or a .toml file")
    m.add_argument(
        "--mode",
        action="append",
        default=[],
        metavar="NAME|BLOCK=STATE",
        help="pin blocks to a state (or to a named mode's states) (repeatable)",
    )
    m.add_argument(
        "--limit",
        type=int,
        default=256,
        help="largest number of combinations to check (default 256)",
    )
    m.add_argument("--json", action="store_true", help="print one JSON object")
    m.set_defaults(func=_cmd_modes)


def _add_draw(sub) -> None:
    """``drivelines draw``."""
    dr = sub.add_parser("draw", help="draw the topology (matplotlib) to .svg, .png or .pdf")
    dr.add_argument("target", help="template name or a .toml file")
    dr.add_argument(
        "-o", "--output", required=True, metavar="FILE", help="output picture: .svg, .png or .pdf"
    )
    dr.add_argument(
        "--mode",
        action="append",
        default=[],
        metavar="NAME|BLOCK=STATE",
        help="draw clutches and gears in this mode (repeatable)",
    )
    dr.set_defaults(func=_cmd_draw)


def _add_reference(sub) -> None:
    """``drivelines reference``."""
    r = sub.add_parser("reference", help="print the DSL/TOML vocabulary reference (markdown)")
    r.set_defaults(func=_cmd_reference)


def _add_templates(sub) -> None:
    """``drivelines templates``."""
    t = sub.add_parser("templates", help="list the templates")
    t.add_argument("--json", action="store_true")
    t.set_defaults(func=_cmd_templates)


def _add_cycles(sub) -> None:
    """``drivelines cycles``."""
    c = sub.add_parser("cycles", help="list the bundled drive cycles")
    c.add_argument("--json", action="store_true")
    c.add_argument("--cycle-dir", default=None, help="also a directory of user cycles")
    c.set_defaults(func=_cmd_cycles)


def _add_perf(sub) -> None:
    """``drivelines perf``."""
    pf = sub.add_parser("perf", help="full-pedal acceleration and top speed of a vehicle")
    pf.add_argument("vehicle", help="bundled vehicle name (spark_ev, bevx) or a .toml vehicle file")
    pf.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="vehicle parameter override, e.g. m=1500 (repeatable)",
    )
    from drivelines.sim.settings import PerfSettings as Perf

    pf.add_argument(
        "--load-kg",
        type=float,
        default=Perf.load_kg,
        help=f"load on top of the curb mass, kg (default {Perf.help('load_kg')}: "
        f"one driver; not with --param m or load_kg)",
    )
    pf.add_argument(
        "--dt", type=float, default=Perf.dt_s, help=f"step, s (default {Perf.help('dt_s')})"
    )
    pf.add_argument(
        "--duration",
        type=float,
        default=Perf.duration_s,
        help=f"run length, s (default {Perf.help('duration_s')})",
    )
    pf.add_argument("--json", action="store_true", help="print one JSON object")
    pf.set_defaults(func=_cmd_perf)


def _add_export(sub) -> None:
    """``drivelines export``."""
    ex = sub.add_parser("export", help="export a compiled model as an FMI 3.0 FMU")
    ex.add_argument("target", help="template name or a .toml file")
    ex.add_argument("--fmu", required=True, metavar="OUT.fmu", help="FMU file to write")
    ex.add_argument(
        "--mode",
        action="append",
        default=[],
        metavar="BLOCK=STATE",
        help="block mode, e.g. tr=3 (repeatable)",
    )
    ex.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="start value of an FMU parameter, SI units (repeatable)",
    )
    ex.add_argument(
        "--output",
        action="append",
        default=[],
        metavar="BLOCK",
        help="extra output: a block speed, BLOCK.PORT or a state (repeatable)",
    )
    ex.add_argument("--reduce", default=None, metavar="NAME", help="apply a named reduction")
    ex.set_defaults(func=_cmd_export)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (0 ok, 2 bad input)."""
    return run_command("drivelines", build_parser, argv)


if __name__ == "__main__":
    sys.exit(main())
