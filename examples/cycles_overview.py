"""Print the statistics of the bundled drive cycles (UDDS, HWFET, US06, FTP-75, SC03) and of any
CSV cycles in a folder of your own.

Usage::

    python examples/cycles_overview.py [--cycle-dir DIR] [--json] [--plot out.png]

``--cycle-dir`` adds every ``*.csv`` cycle in DIR (``drivelines.cycles`` CSV format).
``--plot`` saves one speed-trace panel per cycle (matplotlib, Agg backend).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from drivelines.cycles import BUNDLED_CYCLES, Cycle, load_cycle

REPO = Path(__file__).resolve().parents[1]


def plot(cycles: list[Cycle], path: Path) -> None:
    """Save a figure with one speed-versus-time panel per cycle."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(cycles), 1, figsize=(9, 1.9 * len(cycles)), squeeze=False)
    for ax, c in zip(axes[:, 0], cycles, strict=True):
        ax.plot(c.time_s, c.speed_mps * 3.6, lw=0.8)
        ax.set_title(f"{c.name}: {c.duration_s:g} s, {c.distance_mi:.2f} mi", fontsize=9)
        ax.set_ylabel("speed [km/h]")
        ax.set_xlim(c.time_s[0], c.time_s[-1])
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycle-dir", help="a folder of your own CSV cycles to add")
    parser.add_argument("--json", action="store_true", help="print the full stats as JSON")
    parser.add_argument("--plot", type=Path, metavar="OUT.png", help="save speed traces")
    args = parser.parse_args(argv)

    cycles = [load_cycle(name) for name in BUNDLED_CYCLES]
    if args.cycle_dir:
        cycles += [load_cycle(p) for p in sorted(Path(args.cycle_dir).glob("*.csv"))]

    if args.json:
        print(json.dumps([c.stats() for c in cycles], indent=2))
    else:
        head = (
            f"{'cycle':<7} {'duration':>9} {'distance':>9} {'max':>7} {'mean':>7} "
            f"{'moving':>7} {'idle':>6} {'stops':>5}"
        )
        print(head)
        print(
            f"{'':<7} {'[s]':>9} {'[mi]':>9} {'[mph]':>7} {'[mph]':>7} {'[mph]':>7} "
            f"{'[%]':>6} {'':>5}"
        )
        for c in cycles:
            s = c.stats()
            print(
                f"{c.name:<7} {s['duration_s']:>9.0f} {s['distance_mi']:>9.2f} "
                f"{s['max_speed_mph']:>7.1f} {s['mean_speed_mph']:>7.2f} "
                f"{s['mean_driving_speed_mph']:>7.2f} {100 * s['idle_fraction']:>6.1f} "
                f"{s['stops']:>5d}"
            )
    if args.plot:
        plot(cycles, args.plot)
        print(f"speed traces saved to {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
