"""A tour of the driveline core on the five example topologies of ``examples/topologies/``.

For each file: its named operating modes and how many mode combinations compile, then for
each named mode (or the default) the states, the numeric and exact controllability /
observability verdicts (they must agree), and the lowest oscillatory mode. Finally the TOML
round trip (``Topology.to_toml``) is checked on every file, and with ``--draw DIR`` each
topology is drawn to ``DIR/<name>.svg``.

Run: ``python examples/topology_tour.py [--draw DIR]``.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from drivelines.model.analysis import analyse, analyse_exact
from drivelines.model.modes import mode_combinations
from drivelines.model.toml_file import load_topology

HERE = Path(__file__).resolve().parent / "topologies"
FILES = ("two_speed_ev", "p2_six_speed", "awd_dual_motor", "prius_two_planetary", "volt_like")


def verdict_text(verdict) -> str:
    """``C 5/5, O 3/5`` with the lost directions, and the weak flags."""
    text = (
        f"C {verdict.controllability_rank}/{verdict.order}, "
        f"O {verdict.observability_rank}/{verdict.order}"
    )
    if verdict.unobservable:
        text += f" (unobservable: {', '.join(verdict.unobservable)})"
    if verdict.uncontrollable:
        text += f" (uncontrollable: {', '.join(verdict.uncontrollable)})"
    weak = [
        w
        for w, flag in (
            ("weakly controllable", verdict.weakly_controllable),
            ("weakly observable", verdict.weakly_observable),
        )
        if flag
    ]
    return text + (f" [{', '.join(weak)}]" if weak else "")


def same_model(a, b) -> bool:
    """Two compiled models equal in names and in their matrices at the defaults."""
    if (a.states, a.inputs, a.outputs, a.parameters) != (
        b.states,
        b.inputs,
        b.outputs,
        b.parameters,
    ):
        return False
    na, nb = a.numeric(), b.numeric()
    return all(
        np.allclose(getattr(na, k), getattr(nb, k), rtol=1e-12, atol=0)
        for k in ("A", "B", "H", "C")
    )


def tour(name: str, draw_dir: Path | None) -> None:
    topo = load_topology(HERE / f"{name}.toml")
    combos = mode_combinations(topo)
    ok = sum(c.ok for c in combos)
    print(f"== {name}: {topo.description}")
    print(
        f"   {ok} of {len(combos)} mode combinations compile; named modes: "
        f"{', '.join(topo.modes) or 'none'}"
    )
    for mode in list(topo.modes) or [None]:
        model = topo.compile(mode)
        numeric, exact = analyse(model), analyse_exact(model)
        agree = (numeric.controllability_rank, numeric.observability_rank) == (
            exact.controllability_rank,
            exact.observability_rank,
        )
        shuffle = next(iter(model.modal()), None)
        label = mode or "default"
        print(f"   [{label}] {len(model.states)} states {list(model.states)}")
        print(f"      numeric {verdict_text(numeric)}; exact agrees: {'yes' if agree else 'NO'}")
        if shuffle is not None:
            print(
                f"      lowest oscillatory mode {shuffle.frequency_hz:.2f} Hz, "
                f"zeta {shuffle.damping_ratio:.3f}: {shuffle.name}"
            )
    with tempfile.TemporaryDirectory() as tmp:
        again = Path(tmp) / f"{name}.toml"
        again.write_text(topo.to_toml(), encoding="utf-8")
        back = load_topology(again)
        print(
            f"   to_toml round trip gives the same model: "
            f"{'yes' if same_model(topo.compile(), back.compile()) else 'NO'}"
        )
    if draw_dir is not None:
        out = draw_dir / f"{name}.svg"
        topo.draw(str(out))
        print(f"   drawn to {out}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--draw",
        type=Path,
        default=None,
        metavar="DIR",
        help="also draw each topology to DIR/<name>.svg",
    )
    args = ap.parse_args(argv)
    if args.draw is not None:
        args.draw.mkdir(parents=True, exist_ok=True)
    for name in FILES:
        tour(name, args.draw)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
