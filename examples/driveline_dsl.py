"""Build a driveline in Python, compile it in two modes, analyse it and use the numeric views.

A P2 parallel hybrid: engine -> clutch -> P2 motor -> 6-speed gearbox -> final drive ->
flexible driveshaft -> wheels. Run: ``python examples/driveline_dsl.py [--plot out.png]``.
"""

from __future__ import annotations

import argparse

import numpy as np

from drivelines.model.analysis import analyse
from drivelines.model.blocks import Clutch, Gear, Mover, Shaft, Transmission, Wheel
from drivelines.model.topology import Topology


def p2_hybrid() -> Topology:
    t = Topology("p2_hybrid", "engine, clutch, P2 motor, 6-speed, flexible driveshaft")
    t.add(Mover("ice", J=0.15, b=0.001, role="engine"))
    t.add(Clutch("cl"))
    t.add(Mover("em2", J=0.05, b=0.001, role="motor"))
    t.add(Transmission("tr", ratios=(4.1, 2.5, 1.6, 1.2, 1.0, 0.8), gear=2, J=0.05, b=0.002))
    t.add(Gear("fd", ratio=3.5, J=0.2))
    t.add(Shaft("ds", k=6000.0, c=30.0))
    t.add(Wheel("wh", radius=0.31, mass=1600.0, J=0.8))
    t.chain("ice", "cl", "em2", "tr", "fd", "ds", "wh")
    return t


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plot", help="save a step-response figure (PNG) here")
    args = ap.parse_args(argv)
    topo = p2_hybrid()
    for mode in ({"cl": "engaged", "tr": 2}, {"cl": "open", "tr": 2}):
        model = topo.compile(mode, outputs=["em2"])
        print(f"mode {mode}: states {model.states}, inputs {model.inputs}")
        for line in model.equations():
            print("   ", line)
        print("   ", analyse(model).summary().replace("\n", "\n    "))
    model = topo.compile({"cl": "engaged", "tr": 2})
    sys_c = model.to_control({"m": 1700})
    poles = np.sort_complex(sys_c.poles())
    print("poles at m = 1700 kg:", ", ".join(f"{p:.3g}" for p in poles))
    if args.plot:
        import control
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        t = np.linspace(0, 2.0, 2001)
        resp = control.forced_response(sys_c[:, 0], t, U=100.0 * np.ones_like(t))
        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.plot(resp.time, np.squeeze(resp.outputs) * 3.6)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("vehicle speed [km/h]")
        ax.set_title("P2 hybrid, 2nd gear: 100 N·m engine torque step")
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
        print("saved", args.plot)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
