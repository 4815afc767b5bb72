"""Timing and size of the FMI 3.0 Model Exchange export (``DrivelineModel.to_fmu``).

For each template: the export time of the first run in this process and the median of the
repeats, split into code generation (DaeBuilder + CasADi C code), C compilation and packing,
plus the size of the ``.fmu``; and, when FMPy is installed, the time FMPy needs to simulate
10 s of the FMU (CVode, output every 10 ms). The model is compiled before timing: the figures
are the export alone.

Run: ``python benchmarks/bench_fmu.py [--repeat N] [--json]``.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import statistics
import tempfile
import time
from pathlib import Path

from drivelines.model import templates

CASES = (
    ("bev", {}),
    ("generic_flexible", {}),
    ("hybrid_p0p4", {}),
    ("split", {"reduction": "beta"}),
)


def bench(name: str, compile_kw: dict, repeat: int, folder: Path) -> dict:
    model = templates.get(name).compile(**compile_kw)
    runs = [model.to_fmu(folder / f"{name}_{k}.fmu") for k in range(repeat + 1)]
    rest = runs[1:] or runs
    row = {
        "states": len(model.states),
        "inputs": len(model.inputs) + len(model.disturbances),
        "parameters": len(model.parameters),
        "first_s": runs[0].seconds,
        "median_s": statistics.median(r.seconds for r in rest),
        **{
            f"median_{k}_s": statistics.median(r.phases[k] for r in rest)
            for k in ("codegen", "compile", "pack")
        },
        "size_bytes": runs[-1].size_bytes,
    }
    if importlib.util.find_spec("fmpy") is not None:
        import fmpy

        t0 = time.perf_counter()
        fmpy.simulate_fmu(
            str(runs[-1].path),
            fmi_type="ModelExchange",
            stop_time=10.0,
            output_interval=0.01,
            validate=False,
            start_values={model.inputs[0]: 100.0},
        )
        row["fmpy_simulate_10s_s"] = time.perf_counter() - t0
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        rows = {
            name + (" (beta)" if kw else ""): bench(name, kw, args.repeat, Path(tmp))
            for name, kw in CASES
        }
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(
        f"{'model':18s} {'x/u/p':>8s} {'first':>8s} {'median':>8s} {'codegen':>8s} "
        f"{'cc':>8s} {'pack':>7s} {'size':>9s} {'FMPy 10 s':>10s}"
    )
    for name, r in rows.items():
        sim = f"{r['fmpy_simulate_10s_s']:8.2f} s" if "fmpy_simulate_10s_s" in r else "-"
        print(
            f"{name:18s} {r['states']:>2d}/{r['inputs']}/{r['parameters']:<3d} "
            f"{r['first_s']:6.2f} s {r['median_s']:6.2f} s {r['median_codegen_s']:6.2f} s "
            f"{r['median_compile_s']:6.2f} s {r['median_pack_s']:5.3f} s "
            f"{r['size_bytes'] / 1024:6.1f} KiB {sim:>10s}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
