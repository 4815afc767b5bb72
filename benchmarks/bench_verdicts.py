"""Timing of the controllability/observability verdicts (issue 8 goals, on 2 cores).

For every example topology (``examples/topologies/*.toml``) and every template, compiled in its
default mode:

* numeric verdict (:func:`drivelines.model.analysis.analyse`), goal < 10 ms;
* exact verdict at the defaults (:func:`drivelines.model.analysis.analyse_exact`), goal < 1 s for
  <= 6 states;
* generic symbolic verdict (:func:`drivelines.model.analysis.analyse_symbolic`), goal < 5 s for
  <= 6 states.

Each is timed on a freshly compiled model (``first``: includes the one-off evaluator build) and
as the median of ``--repeat`` warm runs.

Run: ``python benchmarks/bench_verdicts.py [--repeat N] [--json]``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from bench_compile import GOAL_MAX_STATES, GOALS_S, _goals_met, timed

from drivelines.model import templates
from drivelines.model.analysis import analyse, analyse_exact, analyse_symbolic
from drivelines.model.blocks import Gear, Mover, Shaft, Wheel
from drivelines.model.toml_file import load_topology
from drivelines.model.topology import Topology

ROOT = Path(__file__).resolve().parents[1]


def flexible_chain(n_flex: int) -> Topology:
    """A motor, ``n_flex`` flexible shafts with inertia and a gear after every other one."""
    t = Topology(f"flex_chain_{n_flex}")
    t.add(Mover("mot", J=0.1, b=0.01))
    names = ["mot"]
    for k in range(n_flex):
        t.add(Shaft(f"s{k}", k=1000.0 * (k + 1), c=1.0, J=0.05, b=0.001))
        names.append(f"s{k}")
        if k % 2 == 0:
            t.add(Gear(f"g{k}", ratio=2.0, J=0.01, b=0.001))
            names.append(f"g{k}")
    t.add(Wheel("wh", radius=0.3, mass=1500.0, J=1.0, b=0.1))
    t.chain(*names, "wh")
    return t


def topologies() -> dict:
    """Label -> topology: the example TOML files, the templates, two larger flexible chains."""
    out = {
        f"{p.stem}.toml": load_topology(str(p))
        for p in sorted((ROOT / "examples/topologies").glob("*.toml"))
    }
    out.update({name: templates.get(name) for name in templates.TEMPLATES})
    out.update({f"flex_chain_{n}": flexible_chain(n) for n in (3, 5)})
    return out


def verdict_timings(repeat: int = 5) -> list[dict]:
    """Per model: states and (first, median) seconds of the numeric, exact, generic verdicts."""
    rows = []
    for label, topo in topologies().items():
        model = topo.compile()
        numeric = timed(lambda model=model: analyse(model), repeat)
        exact = timed(lambda model=model: analyse_exact(model), repeat)
        generic = timed(lambda model=model: analyse_symbolic(model), max(1, repeat // 2))
        v, e = analyse(model), analyse_exact(model)
        rows.append(
            {
                "model": label,
                "states": len(model.states),
                "numeric_s": numeric,
                "exact_s": exact,
                "generic_s": generic,
                "ranks": [v.controllability_rank, v.observability_rank],
                "numeric_equals_exact": (v.controllability_rank, v.observability_rank)
                == (e.controllability_rank, e.observability_rank),
            }
        )
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    rows = verdict_timings(args.repeat)
    if args.json:
        print(json.dumps({"goals_s": GOALS_S, "rows": rows}, indent=2))
        return 0
    print(
        f"{'model':26s} {'n':>2s} {'numeric ms':>16s} {'exact ms':>16s} {'generic ms':>16s}"
        "  ranks  ==exact  goals"
    )
    print(
        f"{'':26s} {'':>2s} {'first / median':>16s} {'first / median':>16s} {'first / median':>16s}"
    )
    for r in rows:
        cells = [
            f"{1e3 * a:7.1f} /{1e3 * b:7.2f}"
            for a, b in (r["numeric_s"], r["exact_s"], r["generic_s"])
        ]
        print(
            f"{r['model']:26s} {r['states']:2d} {cells[0]:>16s} {cells[1]:>16s} "
            f"{cells[2]:>16s}  {r['ranks'][0]},{r['ranks'][1]:<4d} "
            f"{'yes' if r['numeric_equals_exact'] else 'NO':7s}  "
            f"{'met' if _goals_met(r) else 'MISSED'}"
        )
    print(
        f"goals: numeric median < {1e3 * GOALS_S['numeric']:.0f} ms and equal to the exact "
        f"ranks; for <= "
        f"{GOAL_MAX_STATES} states exact < {GOALS_S['exact']:g} s and generic < "
        f"{GOALS_S['generic']:g} s on the first run"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
