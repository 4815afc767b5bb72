"""Speed of the anti-jerk MPC (:mod:`ems.mpc`) against do-mpc on the same problem, with and
without code generation, and the energy MPC's solve-time distribution per horizon.

Problem: the anti-jerk MPC of ``ems antijerk`` (:func:`ems.mpc.antijerk.antijerk_problem` on
``examples/vehicles/spark_ev_flexible.toml``, Spark EV with a flexible drive shaft; the jerk
limit :func:`ems.mpc.antijerk.run_antijerk` tunes, or ``--jerk-limit``): control period 10 ms,
horizon 20, the condensed dense QP of :class:`ems.mpc.linear.LinearMPC` (decision
``[du_0..du_19, s_twist, s_jerk]``; acceleration and torque tracking, jerk weight, du weight,
Riccati terminal cost; hard torque and torque-rate bounds; soft twist bound and soft jerk bound
(also between the samples, ``rate_substeps``), one slack each shared over the horizon, cost
``rho_1 s + rho_2 s^2``).

Closed loop: the tip-in/tip-out of :class:`ems.mpc.antijerk.AntijerkScenario` on the exact
discretisation of the same driveline (``DiscreteModel.step``), the road force of the vehicle's
road load at the current speed held over each step, the full state fed back (no Kalman filter,
no noise: both controllers see identical states). Each controller runs its own closed loop.

do-mpc (``benchmarks/bench_mpc_dompc.py``) is given the SAME QP in do-mpc's terms: a discrete
model in velocity form (states ``[x; u_prev; s_prev]``, inputs ``[du; s]``); every stage cost of
``LinearMPC`` (outputs at ``k = 1..N`` written through ``x_{k+1} = Ad x_k + Bd u_k + Ed l``) in
``lterm``; the Riccati terminal cost in ``mterm`` (its target a time-varying parameter); torque
bounds on ``u_prev``, rate bounds on ``du``; the soft bounds as hard nonlinear constraints on
the slack inputs, the slacks shared over the horizon by ``s_k = s_{k-1}`` for ``k >= 1`` (a
0/1 time-varying factor). do-mpc's own soft constraints (a linear penalty only) are not used,
so nothing of the problem changes. Solver: ipopt (MUMPS) with the options of ``IPOPT_QP``
(constant derivatives, adaptive barrier: the fastest settings found), one run per tolerance of
``--tol``, and one with do-mpc's NLP code-generated (``--dompc-codegen``, first tolerance);
do-mpc warm-starts from its previous solution (its default); printing off.

Timing: ``time.perf_counter_ns`` around one controller call (``LinearMPC.step``; do-mpc's
``make_step``) and around the solver call alone (``LinearMPC.solve_times_s``, the ipopt call
inside do-mpc); ``--warmup`` untimed calls at the initial state before each run. Ours runs
``--repeat`` times per variant, the variants interleaved: the statistics pool every call, and
"fastest of R" takes each step's fastest repeat (a call that was not preempted). Variants:
the QP Function as built (``casadi``) and code-generated, compiled and loaded with
``casadi.external`` (``codegen``, :mod:`ems.mpc.codegen`), per conic solver of ``--solvers``.

Accuracy: max over the closed loop of ``|u_ours - u_dompc|`` relative to the torque range, and
at every state of do-mpc's closed loop the QP cost of do-mpc's plan minus the optimum of ours
at the same parameters, relative to the largest objective along the loop. "The same accuracy":
both below 1e-4; the ratio is taken against the fastest do-mpc run that meets it.

Goals (issue 12): ours median <= 0.1 ms and max <= 0.5 ms per step at N = 20 (checked on the
QP call and on the whole step), >= 10x faster than do-mpc. Printed with the machine load
(``os.getloadavg``) before and after.

Energy MPC: ``run(horizons)`` of ``benchmarks/bench_mpc_energy.py`` when it is present.

Run: ``python benchmarks/bench_mpc.py [--solvers daqp,qpoases] [--tol 1e-8,1e-6]
[--warmup 10] [--repeat 5] [--jerk-limit J] [--no-dompc] [--[no-]dompc-codegen]
[--horizons 10,30,60] [--no-energy] [--json]``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from ems.mpc import antijerk as aj
from ems.mpc import codegen

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_mpc_dompc import compile_nlp, dompc_controller  # noqa: E402

VEHICLE = Path(__file__).resolve().parents[1] / "examples" / "vehicles" / "spark_ev_flexible.toml"
GOAL_MEDIAN_MS, GOAL_MAX_MS, GOAL_RATIO, GOAL_ACCURACY = 0.1, 0.5, 10.0, 1e-4
MODES = ("casadi", "codegen")


# -- the problem and the closed loop -------------------------------------------------------
def load_problem(solver: str, jerk_limit: float | None):
    """``(problem, mpc, jerk_limit)``: the anti-jerk problem of ``ems antijerk`` and its MPC at
    the jerk limit :func:`ems.mpc.antijerk.run_antijerk` tunes (or the one given) [m/s³]."""
    from drivelines.vehicle.vehicle import get_vehicle

    vehicle = get_vehicle(VEHICLE)
    sc = aj.AntijerkScenario(solver=solver)
    pb = aj.antijerk_problem(vehicle, sc)
    if jerk_limit is None:
        jerk_limit = float(aj.run_antijerk(vehicle, sc)["jerk_limit_mps3"])
    return pb, pb.mpc(jerk_limit), jerk_limit


def _initial_state(pb) -> np.ndarray:
    return np.asarray(pb.initial_state(), float)


def _refs(pb, request_nm: float, road_n: float) -> list[float]:
    return [float(v) for v in pb.references(request_nm, road_n)]


def scenario(pb) -> np.ndarray:
    """The driver's torque request at each control step [N·m]."""
    sc = pb.scenario
    t = np.arange(round(sc.t_end_s / sc.dt_s)) * sc.dt_s
    return np.where((t >= sc.t_tip_in_s) & (t < sc.t_tip_out_s), sc.torque_nm, 0.0)


def first_parameter(pb, mpc) -> np.ndarray:
    """The QP parameter at the initial state of the scenario (zero torque, request 0)."""
    nm = pb.vehicle.numeric
    x0 = _initial_state(pb)
    road_n = float(pb.vehicle.road_load.force(nm.parameters["r_wh"] * x0[nm.states.index("w_wh")]))
    return mpc.parameter(x0, [0.0], road_n, _refs(pb, scenario(pb)[0], road_n))


def closed_loop(pb, mpc, control, warmup: int) -> dict:
    """Run ``control(p) -> u`` over the scenario; the inputs, parameters and call times.

    ``p = [x; u_prev; l; refs]`` as :meth:`LinearMPC.parameter` builds it; the plant is the
    exact discrete model with the road force of the current speed held over the step.
    """
    nm = pb.vehicle.numeric
    r, iw = nm.parameters["r_wh"], nm.states.index("w_wh")
    road = pb.vehicle.road_load
    x0, req, p0 = _initial_state(pb), scenario(pb), first_parameter(pb, mpc)
    reset = getattr(control, "reset", lambda: None)
    reset()  # (for ours: binds this variant's Function before its warm-up)
    for _ in range(warmup):
        control(p0)
    reset()
    x, u = x0, 0.0
    us, ps, ns = [], [], []
    for k in range(len(req)):
        road_n = float(road.force(r * x[iw]))
        p = mpc.parameter(x, [u], road_n, _refs(pb, req[k], road_n))
        t0 = time.perf_counter_ns()
        u = control(p)
        ns.append(time.perf_counter_ns() - t0)
        us.append(u), ps.append(p)
        x = pb.model.step(x, [u], road_n)
    return {"u": np.array(us), "p": np.array(ps), "ns": np.array(ns, dtype=np.int64)}


# -- our controller --------------------------------------------------------------------------
def _bind(mpc, fn) -> None:
    """Make ``mpc`` solve with ``fn`` (same inputs/outputs as its ``qp_function``)."""
    mpc.use_qp_function(fn)


class Ours:
    """``LinearMPC.step`` as a ``p -> u`` call, with the QP Function as built (``casadi``) or
    code-generated, compiled and loaded by ``casadi.external`` (``codegen``); :meth:`reset`
    (called by :func:`closed_loop` before timing) makes ``mpc`` solve with this one."""

    def __init__(self, mpc, mode: str, original, check=None):
        self.mpc, self.mode, self.note, self.compiled = mpc, mode, None, mode == "casadi"
        self.function, self.compile_s = original, 0.0
        if mode == "codegen":
            res = codegen.compile_function(original, f"bench_mpc_{mpc.solver}", check=check)
            self.note, self.compiled, self.compile_s = res.note, res.compiled, res.seconds
            self.function = res.function
        self.nx, self.nu = mpc.nx, mpc.nu

    def reset(self) -> None:
        if self.mpc.qp_function is not self.function:
            _bind(self.mpc, self.function)
        self.mpc.reset()
        self.mpc.solve_times_s.clear()

    def __call__(self, p: np.ndarray) -> float:
        nx, nu = self.nx, self.nu
        return float(self.mpc.step(p[:nx], p[nx : nx + nu], p[nx + nu], p[nx + nu + 1 :])[0])


def qp_cost(mpc, z: np.ndarray, p: np.ndarray) -> float:
    """``1/2 z'Hz + (G p + g0)'z``: the QP objective of ``LinearMPC`` (constant dropped)."""
    return float(0.5 * z @ mpc.H @ z + (mpc.G @ p + mpc.g0) @ z)


def qp_optimum(mpc, p: np.ndarray) -> np.ndarray:
    """Our optimal decision at ``p`` (cold start), for the accuracy check."""
    return np.asarray(mpc.qp_function(p, np.zeros(mpc.nz))[0], float).ravel()


# -- measurements ------------------------------------------------------------------------------
def _stats_ms(ns_or_s, scale: float) -> dict:
    v = np.asarray(ns_or_s, float) * scale
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"median_ms": None, "p90_ms": None, "max_ms": None}
    return {
        "median_ms": float(np.median(v)),
        "p90_ms": float(np.percentile(v, 90)),
        "max_ms": float(np.max(v)),
    }


def _timings(ns_runs: list[np.ndarray], qp_runs: list[list[float]]) -> dict:
    """Step and QP-call statistics over repeated closed loops: all calls pooled, and per step
    the fastest of the repeats (``step_min``: what is left when a call was not preempted)."""
    ns = np.array(ns_runs, dtype=float)
    return {
        "step": _stats_ms(ns.ravel(), 1e-6),
        "step_min": _stats_ms(ns.min(axis=0), 1e-6),
        "qp": _stats_ms(np.concatenate([np.asarray(q, float) for q in qp_runs]), 1e3),
        "qp_min": _stats_ms(np.array(qp_runs, dtype=float).min(axis=0), 1e3),
    }


def run_ours(solver: str, jerk_limit: float | None, warmup: int, repeat: int):
    """Our closed loop ``repeat`` times per code-generation mode for one conic solver, the
    modes interleaved (a change of the machine's load hits both alike)."""
    pb, mpc, lim = load_problem(solver, jerk_limit)
    original = mpc.qp_function
    check = [first_parameter(pb, mpc), np.zeros(mpc.nz)]
    ctrls = {mode: Ours(mpc, mode, original, check) for mode in MODES}
    rows = [
        {"solver": solver, "mode": m, "skipped": c.note} for m, c in ctrls.items() if not c.compiled
    ]
    ctrls = {m: c for m, c in ctrls.items() if c.compiled}
    runs: dict = {m: {"ns": [], "qp": [], "u": [], "fallbacks": 0} for m in ctrls}
    for _ in range(repeat):
        for mode, ctrl in ctrls.items():
            before = mpc.fallbacks
            out = closed_loop(pb, mpc, ctrl, warmup)
            r = runs[mode]
            r["ns"].append(out["ns"]), r["qp"].append(list(mpc.solve_times_s))
            r["u"].append(out["u"]), r.update(fallbacks=r["fallbacks"] + mpc.fallbacks - before)
    for mode, r in runs.items():
        us = r["u"]
        row = {"solver": solver, "mode": mode, "steps": len(us[0]), "repeats": repeat}
        row |= _timings(r["ns"], r["qp"]) | {"fallbacks": r["fallbacks"]}
        row["repeat_max_u_diff_nm"] = float(max(np.max(np.abs(u - us[0])) for u in us))
        row["compile_s"] = ctrls[mode].compile_s
        row["u_diff_vs_casadi_nm"] = float(np.max(np.abs(us[0] - runs["casadi"]["u"][0])))
        rows.append(row)
    _bind(mpc, original)
    loops = {m: {"u": r["u"][0]} for m, r in runs.items()}
    rows.sort(key=lambda r: MODES.index(r["mode"]))
    return rows, {"problem": pb, "mpc": mpc, "jerk_limit": lim, "loops": loops}


def run_dompc(pb, mpc, tol: float, warmup: int, generate: bool = False) -> tuple[dict, dict]:
    """do-mpc's closed loop (its NLP code-generated when ``generate``), then at each of its
    states the QP cost of its plan against the optimum of ours at the same parameters."""
    t0 = time.perf_counter()
    ctrl = dompc_controller(mpc, tol)
    setup_s = time.perf_counter() - t0
    compile_s = compile_nlp(ctrl) if generate else 0.0
    out = closed_loop(pb, mpc, ctrl, warmup)
    mode = "codegen" if generate else "do-mpc"
    row = {"solver": f"do-mpc/ipopt tol {tol:g}", "mode": mode, "steps": len(out["ns"])}
    row |= _timings([out["ns"]], [np.array(ctrl.timed.ns) * 1e-9])
    row |= {"repeats": 1, "ipopt_iterations_median": float(np.median(ctrl.iterations))}
    row |= {"setup_s": setup_s, "compile_s": compile_s}
    ctrl.reset()
    gap, full_opt, dz = [], [], []
    for p in out["p"]:
        ctrl(p)
        z_d, z_o = ctrl.plan(), qp_optimum(mpc, p)
        j_d, j_o = qp_cost(mpc, z_d, p), qp_cost(mpc, z_o, p)
        gap.append(j_d - j_o)
        full_opt.append(j_o + ctrl.full_objective() - j_d)  # our optimum + the constant of p
        dz.append(abs(z_d[0] - z_o[0]))
    scale = max(float(np.max(full_opt)), 1e-12)
    acc = {
        "cost_scale": scale,
        "max_cost_gap_abs": float(np.max(np.abs(gap))),
        "max_cost_gap_rel": float(np.max(np.abs(gap))) / scale,
        "cost_gap_range": [float(np.min(gap)), float(np.max(gap))],
        "max_first_move_diff_nm": float(np.max(dz)),
    }
    return row, {"loop": out, "accuracy": acc}


def energy_section(horizons: list[int]) -> dict:
    """The energy MPC's solve-time distribution per horizon from bench_mpc_energy.run."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    try:
        import bench_mpc_energy  # type: ignore[import-not-found]
    except ImportError as exc:
        return {
            "skipped": f"benchmarks/bench_mpc_energy.py not importable ({exc}); not merged yet?"
        }
    run = getattr(bench_mpc_energy, "run", None)
    if not callable(run):
        return {"skipped": "benchmarks/bench_mpc_energy.py has no run(horizons)"}
    return {"per_horizon": run(horizons)}


def _verdicts(ours: dict, dompc: dict | None, acc: dict | None, u_range: float) -> dict:
    """Goal checks on the given row of ours (median, max, ratio, accuracy)."""
    med, mx, mn = ours["step"]["median_ms"], ours["step"]["max_ms"], ours["step_min"]["max_ms"]
    qmed, qmx, qmn = ours["qp"]["median_ms"], ours["qp"]["max_ms"], ours["qp_min"]["max_ms"]
    v = {}
    for key, val, goal in (
        ("step_median_ms", med, GOAL_MEDIAN_MS),
        ("step_max_ms", mx, GOAL_MAX_MS),
        ("step_max_ms_fastest_of_repeats", mn, GOAL_MAX_MS),
        ("qp_median_ms", qmed, GOAL_MEDIAN_MS),
        ("qp_max_ms", qmx, GOAL_MAX_MS),
        ("qp_max_ms_fastest_of_repeats", qmn, GOAL_MAX_MS),
    ):
        v[key] = {"value": val, "goal": goal, "met": val <= goal}
    if dompc is not None and acc is not None:
        ratio = dompc["step"]["median_ms"] / med
        v["ratio_vs_dompc"] = {"value": ratio, "goal": GOAL_RATIO, "met": ratio >= GOAL_RATIO}
        solver = dompc["qp"]["median_ms"] / ours["qp"]["median_ms"]  # ipopt call / QP call
        v["ratio_solver_only"] = {"value": solver, "goal": GOAL_RATIO, "met": solver >= GOAL_RATIO}
        worst = acc["worst_rel"]
        v["same_accuracy"] = {"value": worst, "goal": GOAL_ACCURACY, "met": worst <= GOAL_ACCURACY}
    return v


def measure(args) -> dict:
    """Everything the benchmark prints, as one dict."""
    load0 = os.getloadavg()
    solvers = [s.strip() for s in args.solvers.split(",") if s.strip()]
    rows, first = [], None
    jerk_limit = args.jerk_limit
    for solver in solvers:
        r, ctx = run_ours(solver, jerk_limit, args.warmup, args.repeat)
        rows += r
        first = first or ctx
        jerk_limit = first["jerk_limit"]  # the same MPC for every solver
    assert first is not None
    mpc, pb = first["mpc"], first["problem"]
    u_range = float(mpc.u_hi[0] - mpc.u_lo[0])
    dompc = []
    runs = [(t, False) for t in args.tol_list] + [(args.tol_list[0], True)] * args.dompc_codegen
    for tol, generate in [] if args.no_dompc else runs:
        row, d = run_dompc(pb, mpc, tol, args.warmup, generate)
        acc = d["accuracy"]
        u_ours = first["loops"]["casadi"]["u"]
        acc["max_u_diff_nm"] = float(np.max(np.abs(u_ours - d["loop"]["u"])))
        acc["max_u_diff_rel"] = acc["max_u_diff_nm"] / u_range
        acc["worst_rel"] = max(acc["max_u_diff_rel"], acc["max_cost_gap_rel"])
        rows.append(row)
        dompc.append({"tol": tol, "codegen": generate, "row": row, "accuracy": acc})
    # the reference: the fastest do-mpc run at the same accuracy (else the most accurate one)
    same = [d for d in dompc if d["accuracy"]["worst_rel"] <= GOAL_ACCURACY]
    ref = (
        min(same, key=lambda d: d["row"]["step"]["median_ms"])
        if same
        else min(dompc, key=lambda d: d["accuracy"]["worst_rel"], default=None)
    )
    dompc_row, acc = (ref["row"], ref["accuracy"]) if ref else (None, None)
    timed = [r for r in rows if "step" in r and r["mode"] != "do-mpc"]
    best = min(timed, key=lambda r: r["step"]["median_ms"])
    default = next(r for r in timed if r["solver"] == solvers[0] and r["mode"] == MODES[0])
    energy = None if args.no_energy else energy_section(args.horizon_list)
    return {
        "command": "python benchmarks/bench_mpc.py " + " ".join(sys.argv[1:]),
        "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
        "load_before": [round(x, 2) for x in load0],
        "load_after": [round(x, 2) for x in os.getloadavg()],
        "problem": {
            "vehicle": VEHICLE.stem,
            "horizon": mpc.N,
            "dt_s": mpc.model.dt_s,
            "decision_vars": mpc.nz,
            "constraint_rows": int(mpc.Ac.shape[0]),
            "jerk_limit": first["jerk_limit"],
            "torque_range_nm": u_range,
            "steps": int(len(scenario(pb))),
        },
        "rows": rows,
        "dompc": [
            {"tol": d["tol"], "codegen": d["codegen"], "accuracy": d["accuracy"]} for d in dompc
        ],
        "dompc_reference": (
            f"ipopt tol {ref['tol']:g}" + (", NLP code-generated" if ref["codegen"] else "")
            if ref
            else None
        ),
        "verdicts": {
            "default": {"row": f"{default['solver']} {default['mode']}"}
            | _verdicts(default, dompc_row, acc, u_range),
            "best": {"row": f"{best['solver']} {best['mode']}"}
            | _verdicts(best, dompc_row, acc, u_range),
        },
        "energy": energy,
    }


def _fmt(v) -> str:
    return "-" if v is None else f"{v:8.3f}"


def print_report(out: dict) -> None:
    pr = out["problem"]
    print(
        f"anti-jerk MPC, {pr['vehicle']}, N={pr['horizon']}, dt={pr['dt_s'] * 1e3:g} ms, "
        f"{pr['decision_vars']} variables x {pr['constraint_rows']} rows, "
        f"jerk limit {pr['jerk_limit']:.3g} m/s³, {pr['steps']} closed-loop steps"
    )
    print(
        f"{out['date_utc']} UTC, {out['machine']}, load {out['load_before']} -> {out['load_after']}"
    )
    print(
        f"{'controller':22s} {'mode':7s} | step ms: median    p90      max | fastest of R: "
        "median     max | QP call ms: median     max"
    )
    for r in out["rows"]:
        if "skipped" in r:
            print(f"{r['solver']:22s} {r['mode']:7s} | skipped: {r['skipped']}")
            continue
        s, m, q = r["step"], r["step_min"], r["qp"]
        print(
            f"{r['solver']:22s} {r['mode']:7s} | {_fmt(s['median_ms'])} {_fmt(s['p90_ms'])} "
            f"{_fmt(s['max_ms'])} | R={r['repeats']} {_fmt(m['median_ms'])} {_fmt(m['max_ms'])} "
            f"| {_fmt(q['median_ms'])} {_fmt(q['max_ms'])}"
        )
    for d in out["dompc"]:
        acc = d["accuracy"]
        print(
            f"accuracy (do-mpc ipopt tol {d['tol']:g}{', codegen' if d['codegen'] else ''}): "
            "closed-loop max "
            f"|u_ours - u_dompc| = "
            f"{acc['max_u_diff_nm']:.2e} N·m ({acc['max_u_diff_rel']:.1e} of the torque range); "
            f"QP cost of do-mpc's plan minus our optimum at the same state: "
            f"{acc['cost_gap_range'][0]:.1e} .. {acc['cost_gap_range'][1]:.1e} "
            f"(max |gap| {acc['max_cost_gap_rel']:.1e} of the largest objective "
            f"{acc['cost_scale']:.3g}); "
            f"first move max diff {acc['max_first_move_diff_nm']:.1e} N·m"
        )
    for name, v in out["verdicts"].items():
        print(f"goals, {name} = {v['row']}:")
        for k, g in v.items():
            if k != "row":
                verdict = "met" if g["met"] else "MISSED"
                print(f"  {k:32s} {g['value']:10.4g}  (goal {g['goal']:g}: {verdict})")
    if out["dompc_reference"] is not None:
        print(
            f"(ratios against do-mpc with {out['dompc_reference']}: the fastest do-mpc run "
            f"within {GOAL_ACCURACY:g} of ours)"
        )
    en = out["energy"]
    if en is None:
        return
    if "skipped" in en:
        print(f"energy MPC: skipped: {en['skipped']}")
        return
    e = en["per_horizon"]
    print(
        f"energy MPC ({e.get('vehicle')} {e.get('cycle')}, {e.get('preview')} preview), "
        "solve time per step:"
    )
    print("horizon s | solves | median ms | p90 ms | max ms")
    for h in e.get("horizons", {}).values():
        print(
            f"{h['horizon_s']:9.0f} | {h['solves']:6d} | {h['median_ms']:9.2f} | "
            f"{h['p90_ms']:6.2f} | {h['max_ms']:6.2f}"
        )


@contextlib.contextmanager
def _stdout_to_stderr(active: bool):
    """Send file descriptor 1 (also what C libraries print) to stderr inside the block."""
    if not active:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def main(argv: list[str] | None = None) -> int:
    # do-mpc calls numpy on CasADi values (CasADi 3.8's one-time FutureWarning; results unchanged)
    warnings.filterwarnings(
        "ignore", message=r"\s*casadi: a numpy function", category=FutureWarning
    )
    # do-mpc's notes on its optional extras (ONNX, opcua, approximateMPC), unused here
    warnings.filterwarnings("ignore", message="The .* feature", category=UserWarning)
    ap = argparse.ArgumentParser(
        description="The anti-jerk MPC against do-mpc on the same QP, with and without code "
        "generation, and the energy MPC's solve times per horizon (docs/mpc_performance.md)."
    )
    ap.add_argument(
        "--solvers", default="daqp,qpoases", help="conic plugins of ours, first = default"
    )
    ap.add_argument("--tol", default="1e-8,1e-6", help="do-mpc's ipopt tolerances (one run each)")
    ap.add_argument("--warmup", type=int, default=10, help="untimed calls before each run")
    ap.add_argument("--repeat", type=int, default=5, help="closed loops of ours per variant")
    ap.add_argument(
        "--jerk-limit", type=float, default=None, help="m/s³; default: the one run_antijerk tunes"
    )
    ap.add_argument("--no-dompc", action="store_true")
    ap.add_argument(
        "--dompc-codegen",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="also do-mpc with its NLP code-generated (first --tol)",
    )
    ap.add_argument("--horizons", default="10,30,60", help="energy MPC horizons [s]")
    ap.add_argument("--no-energy", action="store_true")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    args.horizon_list = [int(h) for h in args.horizons.split(",") if h.strip()]
    args.tol_list = [float(t) for t in args.tol.split(",") if t.strip()]
    with _stdout_to_stderr(args.json):  # qpOASES prints its banner on stdout from C++
        out = measure(args)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print_report(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
