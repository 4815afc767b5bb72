"""The energy MPC against DP, ECMS, R-ECMS and the thermostat: the tables of docs/mpc_energy.md.

Every run is the closed loop of ``ems run bevx CYCLE --strategy S`` (same plant, same options)
compared with the DP solved to the run's own final SOC (``--vs-dp``, :mod:`ems.dp.reference`).

Sections (each prints one markdown table; ``--json FILE`` also writes every figure):

* ``--goals``: the MPC at 30 s with the perfect and the noisy preview on UDDS, HWFET, US06
  (fuel, final SOC deviation, starts, fuel / DP at equal final SOC, solve time median / max,
  fallbacks), with the goal verdicts (within 3 % of DP on UDDS and HWFET, |ΔSOC| <= 0.01 %,
  median solve <= 20 ms);
* ``--horizons``: fuel / DP at equal final SOC (ΔSOC) per horizon (5, 10, 20, 30, 60 s), both
  previews, and the other strategies' rows on the same cycles;
* ``--discrete``: the discrete-decision solver inside the horizon, DP against the enumeration of
  switching patterns (:mod:`ems.strategies.horizon_enum`) on a sample of UDDS decisions (the
  same states, exact roll-out cost and time) and closed loop;
* ``--ablation``: each terminal-cost setting changed alone (a sensitivity, not a tuning);
* ``--calibration``: the ``soc_weight`` sweep on UDDS and HWFET that chose its default;
* ``--settings K=V ...``: MPC settings for every MPC run (a calibration is run as one setting
  for every cycle, e.g. ``--settings soc_weight=40``).

Usage::

    python benchmarks/mpc_energy_compare.py [--goals] [--horizons] [--discrete]
        [--cycles udds,hwfet,us06] [--settings K=V ...] [--json FILE]

With no section flag, all three. Takes about 10 minutes on the 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

CYCLES = ("udds", "hwfet", "us06")
HORIZONS = (5, 10, 20, 30, 60)
BASELINES = ("ecms", "recms", "rule")


def _problem(cycle: str):
    from drivelines.vehicle.vehicle import get_vehicle
    from ems.strategies.problem import EnergyProblem

    return EnergyProblem(get_vehicle("bevx"), cycle)


def _run(cycle: str, strategy: str, params: dict | None = None) -> dict:
    """One closed-loop run and its fuel ratio to the DP at the run's final SOC."""
    from ems.dp.reference import compare_with_dp
    from ems.strategies.registry import run_strategy

    problem = _problem(cycle)
    s = dict(run_strategy(problem, strategy, params).summary)
    vs = compare_with_dp(problem, s)
    keys = (
        "fuel_g",
        "soc_deviation_pct",
        "engine_starts",
        "window_violations",
        "overrides",
        "solve_time_ms_median",
        "solve_time_ms_p90",
        "solve_time_ms_max",
        "mpc_fallbacks",
        "runtime_s",
    )
    out = {k: s[k] for k in keys if k in s}
    out["dp_fuel_g"] = vs["dp"]["fuel_g"]
    out["ratio"] = vs["fuel_ratio"]
    return out


def goals(cycles, settings: dict) -> dict:
    rows = {}
    for preview in ("perfect", "noisy"):
        for c in cycles:
            rows[f"{preview}/{c}"] = _run(
                c, "mpc", {**settings, "horizon_s": 30.0, "preview": preview}
            )
    print(
        "\n| preview | cycle | fuel g | ΔSOC % | starts | / DP at equal final SOC | "
        "solve ms median / max | fallbacks |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for key, r in rows.items():
        preview, c = key.split("/")
        print(
            f"| {preview} | {c.upper()} | {r['fuel_g']:.1f} | {r['soc_deviation_pct']:+.4f} | "
            f"{r['engine_starts']} | {r['ratio']:.3f} | {r['solve_time_ms_median']:.1f} / "
            f"{r['solve_time_ms_max']:.1f} | {r['mpc_fallbacks']} |"
        )
    for c in ("udds", "hwfet"):
        r = rows.get(f"perfect/{c}")
        if r is None:
            continue
        fuel_ok = r["ratio"] <= 1.03
        soc_ok = abs(r["soc_deviation_pct"]) <= 0.01
        time_ok = r["solve_time_ms_median"] <= 20.0
        print(
            f"goal {c.upper()} 30 s perfect: fuel ratio {r['ratio']:.3f} <= 1.03 "
            f"{'met' if fuel_ok else 'MISSED'}; |ΔSOC| {abs(r['soc_deviation_pct']):.4f} <= 0.01 "
            f"{'met' if soc_ok else 'MISSED'}; median solve {r['solve_time_ms_median']:.1f} ms "
            f"<= 20 {'met' if time_ok else 'MISSED'}"
        )
    return rows


def horizons(cycles, settings: dict) -> dict:
    rows: dict = {}
    for preview in ("perfect", "noisy"):
        for h in HORIZONS:
            name = f"MPC {h:g} s, {preview}"
            params = {**settings, "horizon_s": float(h), "preview": preview}
            rows[name] = {c: _run(c, "mpc", params) for c in cycles}
    for b in BASELINES:
        rows[{"ecms": "ECMS, tuned", "recms": "R-ECMS, tuned", "rule": "thermostat"}[b]] = {
            c: _run(c, b) for c in cycles
        }
    print("\n| strategy | " + " | ".join(c.upper() for c in cycles) + " |")
    print("|---|" + "---|" * len(cycles))
    for name, per in rows.items():
        cells = [f"{per[c]['ratio']:.3f} ({per[c]['soc_deviation_pct']:+.4f} %)" for c in cycles]
        print(f"| {name} | " + " | ".join(cells) + " |")
    return rows


#: The terminal cost's terms one at a time (30 s, perfect preview): sensitivity, not tuning.
ABLATION = (
    ("defaults", {}),
    ("soc_weight 0", {"soc_weight": 0.0}),
    ("soc_weight 5", {"soc_weight": 5.0}),
    ("soc_weight 80", {"soc_weight": 80.0}),
    ("lambda_scale 0.9", {"lambda_scale": 0.9}),
    ("lambda_scale 1.1", {"lambda_scale": 1.1}),
    ("regen_credit 0", {"regen_credit": 0.0}),
    ("end_weight 5", {"end_weight": 5.0}),
    ("noise 0.3 (noisy)", {"preview": "noisy", "noise": 0.3}),
)


def ablation(cycles, settings: dict) -> dict:
    """Each terminal-cost setting changed alone (30 s, perfect preview unless named)."""
    rows = {
        name: {c: _run(c, "mpc", {**settings, "horizon_s": 30.0, **change}) for c in cycles}
        for name, change in ABLATION
    }
    print("\n| MPC 30 s, one setting changed | " + " | ".join(c.upper() for c in cycles) + " |")
    print("|---|" + "---|" * len(cycles))
    for name, per in rows.items():
        cells = [f"{per[c]['ratio']:.3f} ({per[c]['soc_deviation_pct']:+.4f} %)" for c in cycles]
        print(f"| {name} | " + " | ".join(cells) + " |")
    return rows


#: The calibration of ``soc_weight`` (g per percentage point² of SOC): one value for every cycle,
#: chosen by the mean fuel ratio on UDDS and HWFET with |ΔSOC| <= 0.01 % on both.
CALIBRATION_WEIGHTS = (0.0, 2.0, 5.0, 10.0, 20.0, 80.0)


def calibration(settings: dict) -> dict:
    """Fuel / DP at equal final SOC on UDDS and HWFET per ``soc_weight`` (30 s, perfect)."""
    cycles = ("udds", "hwfet")
    rows = {}
    for w in CALIBRATION_WEIGHTS:
        params = {**settings, "horizon_s": 30.0, "soc_weight": w}
        rows[f"{w:g}"] = {c: _run(c, "mpc", params) for c in cycles}
    print("\n| soc_weight g/(%)² | UDDS | HWFET | mean ratio | charge sustaining (≤ 0.01 %) |")
    print("|---|---|---|---|---|")
    best, best_mean = None, float("inf")
    for w, per in rows.items():
        mean = float(np.mean([per[c]["ratio"] for c in cycles]))
        cs = all(abs(per[c]["soc_deviation_pct"]) <= 0.01 for c in cycles)
        cells = [f"{per[c]['ratio']:.3f} ({per[c]['soc_deviation_pct']:+.4f} %)" for c in cycles]
        print(f"| {w} | " + " | ".join(cells) + f" | {mean:.4f} | {'yes' if cs else 'no'} |")
        if cs and mean < best_mean:
            best, best_mean = w, mean
    print(f"chosen soc_weight = {best} (mean ratio {best_mean:.4f})")
    return {"rows": rows, "chosen": best}


def discrete(settings: dict, every: int = 10) -> dict:
    """DP inside the horizon against pattern enumeration on sampled UDDS decisions."""
    from ems.strategies.horizon_enum import EnumerationSolver, evaluate
    from ems.strategies.loop import simulate
    from ems.strategies.mpc import EnergyMPC

    problem = _problem("udds")
    mpc = EnergyMPC(**{**settings, "horizon_s": 30.0})
    enum = None
    samples: list = []

    def both(k, soc, index, cand, ok, dt, demand, terminal):
        nonlocal enum
        t0 = time.perf_counter()
        plan = mpc.dp.solve(k, soc, index, cand, ok, dt, demand, terminal)
        t_dp = time.perf_counter() - t0
        if k % every == 0 and plan.feasible:
            enum = enum or EnumerationSolver(problem)
            t0 = time.perf_counter()
            alt = enum(k, soc, index, cand, ok, dt, demand, terminal)
            t_en = time.perf_counter() - t0
            exact = [
                float(evaluate(problem, k, soc, index, p.nodes[None], dt, demand, terminal)[0])
                for p in (plan, alt)
            ]
            samples.append((k, exact[0], exact[1], t_dp, t_en))
        return plan

    mpc.solver_hook = both
    simulate(problem, mpc)
    arr = np.array([s[1:] for s in samples])
    finite = np.isfinite(arr[:, 0]) & np.isfinite(arr[:, 1])
    gap = (arr[:, 1] - arr[:, 0])[finite]  # enumeration minus DP, g over the horizon
    out = {
        "samples": len(samples),
        "dp_rollout_infeasible": int(np.sum(~np.isfinite(arr[:, 0]))),
        "enum_infeasible": int(np.sum(~np.isfinite(arr[:, 1]))),
        "dp_better": int(np.sum(gap > 1e-9)),
        "enum_better": int(np.sum(gap < -1e-9)),
        "gap_g_median": float(np.median(gap)),
        "gap_g_max": float(np.max(gap)),
        "gap_g_min": float(np.min(gap)),
        "dp_ms_median": 1e3 * float(np.median(arr[:, 2])),
        "enum_ms_median": 1e3 * float(np.median(arr[:, 3])),
    }
    closed = {}
    for name in ("dp", "enumeration"):
        from ems.dp.reference import compare_with_dp

        m = EnergyMPC(**{**settings, "horizon_s": 30.0})
        if name == "enumeration":
            solver = EnumerationSolver(problem)
            m.solver_hook = lambda *a, solver=solver: solver(*a)
        res = simulate(problem, m)
        s = dict(res.summary) | m.report()
        closed[name] = {
            "fuel_g": s["fuel_g"],
            "soc_deviation_pct": s["soc_deviation_pct"],
            "ratio": compare_with_dp(problem, s)["fuel_ratio"],
            "solve_time_ms_median": s["solve_time_ms_median"],
            "solve_time_ms_max": s["solve_time_ms_max"],
        }
    out["closed_loop"] = closed
    print(
        f"\nsampled UDDS decisions (every {every}th, 30 s horizon, the MPC's own states): "
        f"{out['samples']} (the DP's nearest-node roll-out infeasible in "
        f"{out['dp_rollout_infeasible']}, "
        f"no feasible pattern in {out['enum_infeasible']}; compared on the rest); "
        f"exact horizon cost, enumeration - DP: median {out['gap_g_median']:+.3f} g, "
        f"min {out['gap_g_min']:+.3f}, max {out['gap_g_max']:+.3f}; DP cheaper in "
        f"{out['dp_better']}, enumeration cheaper in {out['enum_better']}; solve time median "
        f"DP {out['dp_ms_median']:.1f} ms, enumeration {out['enum_ms_median']:.1f} ms"
    )
    print(
        "\n| solver inside the horizon | UDDS fuel g | ΔSOC % | / DP at equal final SOC | "
        "solve ms median / max |"
    )
    print("|---|---|---|---|---|")
    for name, r in closed.items():
        print(
            f"| {name} | {r['fuel_g']:.1f} | {r['soc_deviation_pct']:+.4f} | {r['ratio']:.3f} | "
            f"{r['solve_time_ms_median']:.1f} / {r['solve_time_ms_max']:.1f} |"
        )
    return out


def _value(text: str):
    try:
        return float(text)
    except ValueError:
        return text


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--goals", action="store_true")
    ap.add_argument("--horizons", action="store_true")
    ap.add_argument("--discrete", action="store_true")
    ap.add_argument("--ablation", action="store_true", help="terminal-cost sensitivity")
    ap.add_argument("--calibration", action="store_true", help="the soc_weight sweep")
    ap.add_argument("--cycles", default=",".join(CYCLES))
    ap.add_argument("--settings", nargs="*", default=[], metavar="K=V")
    ap.add_argument("--json", default=None, metavar="FILE")
    args = ap.parse_args(argv)
    cycles = [c for c in args.cycles.split(",") if c]
    settings = {k: _value(v) for k, v in (s.split("=", 1) for s in args.settings)}
    every = not (args.goals or args.horizons or args.discrete or args.ablation or args.calibration)
    out: dict = {"settings": settings, "cycles": cycles}
    t0 = time.perf_counter()
    if args.goals or every:
        out["goals"] = goals(cycles, settings)
    if args.horizons or every:
        out["horizons"] = horizons(cycles, settings)
    if args.discrete or every:
        out["discrete"] = discrete(settings)
    if args.ablation:
        out["ablation"] = ablation(cycles, settings)
    if args.calibration:
        out["calibration"] = calibration(settings)
    out["elapsed_s"] = time.perf_counter() - t0
    print(
        f"\n(command: python benchmarks/mpc_energy_compare.py {' '.join(sys.argv[1:])}; "
        f"{out['elapsed_s']:.0f} s)"
    )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
