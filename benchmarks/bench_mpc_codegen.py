"""Which CasADi conic plugins can be code-generated, and what generation does to the QP call,
on the anti-jerk QP of ``ems antijerk``.

For each plugin: the same condensed QP as :class:`ems.mpc.linear.LinearMPC` builds (its ``H``,
``Ac``, affine bounds and ``p -> (z, cost)`` Function, with the plugin swapped), then
:func:`ems.mpc.codegen.compile_function` (generate, gcc ``-O3``, load with
``casadi.external``). Timed (``time.perf_counter_ns``, through ``Function.buffer()`` on
pre-allocated memory, as ``LinearMPC`` calls it): the QP at the parameters of the closed loop of
:mod:`bench_mpc` (daqp as built), cold start, ``--warmup`` untimed calls first, the uncompiled
and the compiled Function in turn for ``--repeat`` rounds: the median and max over all calls,
the median over the calls of each call's fastest round ("fastest", the time without
preemption; the speed-up is the ratio of these); the largest difference of the solutions to
daqp's and between compiled and uncompiled.

Run: ``python benchmarks/bench_mpc_codegen.py [--plugins qrqp,daqp,...] [--jerk-limit J]
[--repeat R] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_mpc  # noqa: E402

from ems.mpc import codegen  # noqa: E402

PLUGINS = "qrqp,daqp,osqp,highs,ipqp,piqp,qpoases,proxqp,hpipm"
OPTS = {
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False},
    "qpoases": {"printLevel": "none", "sparse": False},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 20000}},
    "highs": {"highs": {"output_flag": False}},
    "ipqp": {"print_iter": False, "print_header": False, "print_info": False},
}


def qp_function(mpc, plugin: str):
    """``LinearMPC``'s QP Function ``(p, z0) -> (z, cost)`` with the conic plugin ``plugin``."""
    import casadi as ca

    big = 1e20
    qp = {"h": ca.DM(mpc.H).sparsity(), "a": ca.DM(mpc.Ac).sparsity()}
    opts = OPTS.get(plugin, {}) | {"error_on_fail": False}
    if plugin == "hpipm":  # the dense QP as a one-stage OCP (as LinearMPC does)
        opts |= {"N": 1, "nx": [0, 0], "nu": [mpc.nz, 0], "ng": [mpc.Ac.shape[0], 0]}
    conic = ca.conic("qp_" + plugin, plugin, qp, opts)
    p, z0 = ca.MX.sym("p", mpc.np), ca.MX.sym("z0", mpc.nz)
    la, ua = np.nan_to_num(mpc.la, neginf=-big), np.nan_to_num(mpc.ua, posinf=big)
    sol = conic(
        h=ca.DM(mpc.H),
        g=ca.mtimes(ca.DM(mpc.G), p) + ca.DM(mpc.g0),
        a=ca.DM(mpc.Ac),
        lba=ca.fmax(ca.mtimes(ca.DM(mpc.La), p) + ca.DM(la), -big),
        uba=ca.fmin(ca.mtimes(ca.DM(mpc.Ua), p) + ca.DM(ua), big),
        lbx=ca.DM(mpc.lbz),
        ubx=ca.DM(np.minimum(mpc.ubz, big)),
        x0=z0,
    )
    return ca.Function("qp_" + plugin, [p, z0], [sol["x"], sol["cost"]], ["p", "z0"], ["z", "cost"])


class Timed:
    """``fn`` called through ``Function.buffer()`` on pre-allocated memory (as ``LinearMPC``)."""

    def __init__(self, fn):
        n_p, nz = fn.size1_in(0), fn.size1_in(1)
        self.p, z0, self.z, cost = np.zeros(n_p), np.zeros(nz), np.zeros(nz), np.zeros(1)
        self.buf, self.run = fn.buffer()
        for i, arr in enumerate((self.p, z0)):
            self.buf.set_arg(i, memoryview(arr))
        for i, arr in enumerate((self.z, cost)):
            self.buf.set_res(i, memoryview(arr))

    def calls(self, params: np.ndarray, warmup: int) -> tuple[np.ndarray, np.ndarray]:
        """Solutions and call times [ns] at each row of ``params`` (cold start)."""
        self.p[:] = params[0]
        for _ in range(warmup):
            self.run()
        zs, ns = [], []
        for row in params:
            self.p[:] = row
            t0 = time.perf_counter_ns()
            self.run()
            ns.append(time.perf_counter_ns() - t0)
            zs.append(self.z.copy())
        return np.array(zs), np.array(ns, dtype=float)


def interleaved(fns: list, params: np.ndarray, warmup: int, repeat: int):
    """Each of ``fns`` over ``params``, ``repeat`` rounds in turn: solutions and the call times
    ``(rounds, calls)`` [ns]."""
    timed = [Timed(f) for f in fns]
    zs, ns = [None] * len(fns), [[] for _ in fns]
    for _ in range(repeat):
        for i, t in enumerate(timed):
            zs[i], n = t.calls(params, warmup)
            ns[i].append(n)
    return zs, [np.array(n) for n in ns]


def _stats(prefix: str, ns: np.ndarray) -> dict:
    """Pooled median and max, and the median over the calls of each call's fastest round [ms]."""
    return {
        f"{prefix}_median_ms": float(np.median(ns) / 1e6),
        f"{prefix}_fastest_median_ms": float(np.median(ns.min(axis=0)) / 1e6),
        f"{prefix}_max_ms": float(ns.max() / 1e6),
    }


def measure(plugins: list[str], jerk_limit: float | None, warmup: int, repeat: int) -> dict:
    """One row per plugin: construction, code generation, compile time, QP call times."""
    pb, mpc, lim = bench_mpc.load_problem("daqp", jerk_limit)
    params = bench_mpc.closed_loop(pb, mpc, bench_mpc.Ours(mpc, "casadi", mpc.qp_function), warmup)[
        "p"
    ]
    (ref,), _ = interleaved([mpc.qp_function], params, warmup, 1)
    rows = []
    for plugin in plugins:
        row: dict = {"plugin": plugin}
        try:
            fn = qp_function(mpc, plugin)
            Timed(fn).calls(params[:1], 1)
        except RuntimeError as exc:
            rows.append(row | {"error": str(exc).strip().splitlines()[-1][:120]})
            continue
        res = codegen.compile_function(fn, f"bench_cg_{plugin}")  # no check: measured here
        row |= {"codegen": res.compiled, "note": res.note, "compile_s": res.seconds}
        fns = [fn, res.function] if res.compiled else [fn]
        zs, ns = interleaved(fns, params, warmup, repeat)
        row |= _stats("casadi", ns[0])
        row["max_z_diff_vs_daqp"] = float(np.max(np.abs(zs[0] - ref)))
        if res.compiled:
            row |= _stats("codegen", ns[1])
            row["speedup"] = row["casadi_fastest_median_ms"] / row["codegen_fastest_median_ms"]
            row["max_z_diff_codegen"] = float(np.max(np.abs(zs[1] - zs[0])))
        rows.append(row)
    return {
        "command": "python benchmarks/bench_mpc_codegen.py " + " ".join(sys.argv[1:]),
        "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
        "load": [round(x, 2) for x in os.getloadavg()],
        "qp": {"variables": mpc.nz, "rows": int(mpc.Ac.shape[0]), "calls": len(params)},
        "jerk_limit": lim,
        "rows": rows,
    }


def print_report(out: dict) -> None:
    q = out["qp"]
    print(f"anti-jerk QP, {q['variables']} variables x {q['rows']} rows, {q['calls']} calls "
          f"(cold start), {out['date_utc']} UTC, load {out['load']}")  # fmt: skip
    print("plugin   | casadi ms: median fastest    max | codegen | compile s | codegen ms: "
          "median fastest    max | speedup | max |dz| vs daqp, codegen vs not")  # fmt: skip
    for r in out["rows"]:
        if "error" in r:
            print(f"{r['plugin']:8s} | construction/solve failed: {r['error']}")
            continue
        line = (
            f"{r['plugin']:8s} | {r['casadi_median_ms']:16.3f} "
            f"{r['casadi_fastest_median_ms']:7.3f} {r['casadi_max_ms']:7.3f} | "
        )
        if r["codegen"]:
            line += (
                f"{'yes':7s} | {r['compile_s']:9.2f} | {r['codegen_median_ms']:18.3f} "
                f"{r['codegen_fastest_median_ms']:7.3f} {r['codegen_max_ms']:7.3f} | "
                f"{r['speedup']:6.2f}x | "
                f"{r['max_z_diff_vs_daqp']:.1e}, {r['max_z_diff_codegen']:.1e}"
            )
        else:
            line += f"{'no':7s} | {r['note']} | max |dz| vs daqp {r['max_z_diff_vs_daqp']:.1e}"
        print(line)


def main(argv: list[str] | None = None) -> int:
    warnings.filterwarnings(
        "ignore", message=r"\s*casadi: a numpy function", category=FutureWarning
    )
    ap = argparse.ArgumentParser(
        description="Which CasADi conic plugins can be code-generated, and the anti-jerk QP "
        "call with and without (docs/mpc_performance.md)."
    )
    ap.add_argument("--plugins", default=PLUGINS)
    ap.add_argument("--jerk-limit", type=float, default=None, help="m/s³; default: tuned")
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--repeat", type=int, default=5, help="interleaved rounds per plugin")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    plugins = [p.strip() for p in args.plugins.split(",") if p.strip()]
    out = measure(plugins, args.jerk_limit, args.warmup, args.repeat)
    print(json.dumps(out, indent=2, default=float) if args.json else "", end="")
    if not args.json:
        print_report(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
