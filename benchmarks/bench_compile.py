"""Timing of the symbolic compiler, the verdicts and the FMU export (issue goals, 2 cores).

Measures, as the first run and the median of repeated runs in this process:

* symbolic compile of the ``hybrid_p0p4`` template, of a 30-block chain, of ``split``, and of
  ``generic_flexible`` + its generic (all-parameters) verdict (goal < 1 s each, first run);
* for the five example topologies of issue 8 (``examples/topologies/``: two-speed EV, P2
  six-speed hybrid, dual-motor AWD EV, two-planetary power split, Volt-like with three clutches)
  in their default mode: compile, numeric verdict (goal < 10 ms), exact verdict at the defaults
  (goal < 1 s for <= 6 states), generic symbolic verdict (goal < 5 s for <= 6 states), and the
  FMI 3.0 FMU export (code generation + C compile + zip; needs ``cc`` and FMPy's headers).

SymPy caches expressions, so the first run of each item in a fresh process is reported next
to the median of the warm repeats; the goals apply to the first run, except the numeric
verdict's, which applies to the warm median (its first call builds the numeric evaluator once).

Run: ``python benchmarks/bench_compile.py [--repeat N] [--no-fmu] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

from drivelines.errors import DrivelineError
from drivelines.model import templates
from drivelines.model.analysis import analyse, analyse_exact, analyse_symbolic
from drivelines.model.blocks import Gear, Mover, Shaft, Wheel
from drivelines.model.toml_file import load_topology
from drivelines.model.topology import Topology

ROOT = Path(__file__).resolve().parents[1]
GOAL_S = 1.0
GOALS_S = {"numeric": 0.010, "exact": 1.0, "generic": 5.0}
GOAL_MAX_STATES = 6
#: The five topologies of issue 8, written as examples.
EXAMPLES = ("two_speed_ev", "p2_six_speed", "awd_dual_motor", "prius_two_planetary", "volt_like")


def chain30() -> Topology:
    t = Topology("chain30")
    t.add(Mover("m0", J=0.2, b=0.001))
    names = ["m0"]
    for k in range(1, 29):
        blk = Gear(f"g{k}", ratio=1.0 + 0.05 * k, J=0.01, b=0.0005) if k % 2 else Shaft(f"s{k}")
        t.add(blk)
        names.append(blk.name)
    t.add(Wheel("wh", radius=0.3, mass=1300.0, J=0.6))
    names.append("wh")
    t.chain(*names)
    return t


def timed(fn, repeat: int) -> tuple[float, float]:
    """(first run, median of the following runs) [s]."""
    samples = []
    for _ in range(repeat + 1):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return samples[0], statistics.median(samples[1:]) if repeat else samples[0]


def _fmu_export(model, folder: Path, repeat: int) -> tuple[float, float] | str:
    try:
        return timed(lambda: model.to_fmu(folder / f"{model.name}.fmu"), max(1, repeat // 2))
    except DrivelineError as exc:  # no C compiler or no FMI headers here: say so
        return f"skipped: {exc}"


def example_rows(repeat: int, fmu: bool) -> list[dict]:
    """Per example topology: compile, three verdicts and the FMU export, (first, median) s."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in EXAMPLES:
            path = ROOT / "examples" / "topologies" / f"{name}.toml"
            topo = load_topology(path)
            compile_s = timed(lambda path=path: load_topology(path).compile(), max(1, repeat // 2))
            model = topo.compile()
            numeric = analyse(model)
            exact = analyse_exact(model)
            row = {
                "model": name,
                "states": len(model.states),
                "compile_s": compile_s,
                "numeric_s": timed(lambda model=model: analyse(model), repeat),
                "exact_s": timed(lambda model=model: analyse_exact(model), repeat),
                "generic_s": timed(
                    lambda model=model: analyse_symbolic(model), max(1, repeat // 2)
                ),
                "ranks": [exact.controllability_rank, exact.observability_rank],
                "numeric_equals_exact": (numeric.controllability_rank, numeric.observability_rank)
                == (exact.controllability_rank, exact.observability_rank),
            }
            if fmu:
                row["fmu_export_s"] = _fmu_export(model, Path(tmp), repeat)
            rows.append(row)
    return rows


def _goals_met(row: dict) -> bool:
    if row["numeric_s"][1] >= GOALS_S["numeric"] or not row["numeric_equals_exact"]:
        return False
    if row["states"] <= GOAL_MAX_STATES:
        return row["exact_s"][0] < GOALS_S["exact"] and row["generic_s"][0] < GOALS_S["generic"]
    return True


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-fmu", action="store_true", help="skip the FMU export timing")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    r = args.repeat
    rows = {
        "compile hybrid_p0p4 (symbolic)": timed(lambda: templates.get("hybrid_p0p4").compile(), r),
        "compile 30-block chain (symbolic)": timed(lambda: chain30().compile(), r),
        "generic_flexible compile + generic verdict": timed(
            lambda: analyse_symbolic(templates.get("generic_flexible").compile()), r
        ),
        "split (planetary) compile": timed(lambda: templates.get("split").compile(), r),
    }
    model = templates.get("generic_flexible").compile()
    model.numeric()  # build the lambdified evaluator once
    extra = {
        "generic_flexible numeric verdict": timed(lambda: analyse(model), r),
        "generic_flexible numeric evaluation": timed(lambda: model.numeric({"m": 1400}), r),
    }
    examples = example_rows(r, fmu=not args.no_fmu)
    if args.json:
        print(
            json.dumps(
                {
                    "goal_s": GOAL_S,
                    "goals_s": GOALS_S,
                    "first_run_s": {k: v[0] for k, v in rows.items()},
                    "median_s": {k: v[1] for k, v in {**rows, **extra}.items()},
                    "examples": examples,
                },
                indent=2,
            )
        )
        return 0
    print(f"{'benchmark':56s} {'first':>9s} {'median':>9s}  goal (first run)")
    for name, (first, med) in rows.items():
        verdict = "ok" if first < GOAL_S else "MISSED"
        print(f"{name:56s} {first * 1e3:6.1f} ms {med * 1e3:6.1f} ms  < {GOAL_S:.0f} s {verdict}")
    for name, (first, med) in extra.items():
        print(f"{name:56s} {first * 1e3:6.2f} ms {med * 1e3:6.3f} ms")
    print()
    print("example topologies (default mode), first / median in ms")
    print(
        f"{'model':20s} {'n':>2s} {'compile':>15s} {'numeric':>13s} {'exact':>13s} "
        f"{'generic':>13s} {'FMU export':>15s}  ranks ==exact goals"
    )
    for e in examples:
        cells = [f"{1e3 * a:6.0f} /{1e3 * b:6.0f}" for a, b in (e["compile_s"],)]
        cells += [
            f"{1e3 * a:5.1f} /{1e3 * b:5.2f}"
            for a, b in (e["numeric_s"], e["exact_s"], e["generic_s"])
        ]
        fmu = e.get("fmu_export_s", "-")
        fmu_cell = (
            f"{1e3 * fmu[0]:6.0f} /{1e3 * fmu[1]:6.0f}" if isinstance(fmu, tuple) else str(fmu)[:15]
        )
        print(
            f"{e['model']:20s} {e['states']:2d} {cells[0]:>15s} {cells[1]:>13s} "
            f"{cells[2]:>13s} {cells[3]:>13s} {fmu_cell:>15s}  {e['ranks'][0]},"
            f"{e['ranks'][1]:<4d} {'yes' if e['numeric_equals_exact'] else 'NO':6s} "
            f"{'met' if _goals_met(e) else 'MISSED'}"
        )
    print(
        f"goals: numeric median < {1e3 * GOALS_S['numeric']:.0f} ms and equal to the exact "
        f"ranks; for <= {GOAL_MAX_STATES} states exact < {GOALS_S['exact']:g} s and generic "
        f"< {GOALS_S['generic']:g} s on the first run"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
