"""The DP solver (:mod:`ems.dp.grid`) on a problem written here: a parallel hybrid's power split.

``ems.dp.grid`` is a general tool in the spirit of ETH's ``dpm``: you give it state grids, control
grids, a horizon and a vectorised stage model, and it returns the optimal trajectories. This
example builds a problem that the library does not know about, to show the interface:

* **exogenous input**: the traction power of a 1500 kg car on the UDDS (a simple road-load
  model, 1 s steps), ``P_dem[k]``;
* **states**: battery SOC (continuous, 301 points over 40-60 %) and the engine state
  (discrete: 0 off, 1 on);
* **controls**: engine power {0, 5, ..., 40} kW (the battery covers the rest; the engine
  must be on to deliver power, and switching it on costs 1 g of fuel);
* **stage cost**: fuel [g] from a Willans line ``m_f = (P_e / 0.38 + 1.5 kW) / Q_LHV`` while on;
* **infeasible**: battery power beyond ±30 kW (infinite cost, as in ``dpm``);
* **final state**: SOC back at 50 ± 0.2 %, engine off (level-set method).

The model receives broadcastable arrays (the control axis first, then one axis per state) and
returns the next states, the stage cost and the infeasible flags. The script solves it with
the numba and numpy backends (the same solution), compares the optimum with a simple
thermostat on the same model, and prints the optimal trajectory's summary.

Run: ``python examples/dp_custom_problem.py [--soc-points 301] [--plot dp_split.png]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from drivelines.cycles.cycles import load_cycle
from ems.dp.grid import DPProblem, solve

MASS_KG, DT_S = 1500.0, 1.0
Q_LHV_J_PER_G = 43.0e3
CAPACITY_J = 1.5 * 3.6e6  # a 1.5 kWh hybrid battery
P_BATT_MAX_W = 30.0e3
ENGINE_POWERS_W = np.arange(0.0, 40.1e3, 5.0e3)
START_FUEL_G = 1.0


def traction_power_w() -> np.ndarray:
    """Power at the wheels + 300 W auxiliaries, per 1 s step of the UDDS [W] (losses in the
    drivetrain: 90 % efficient when driving, 60 % recovered when braking)."""
    cycle = load_cycle("udds")
    v = cycle.speed_mps
    v_mid, accel = 0.5 * (v[1:] + v[:-1]), np.diff(v) / np.diff(cycle.time_s)
    force = np.where(v_mid > 0, 110.0 + 4.0 * v_mid + 0.4 * v_mid**2, 0.0) + MASS_KG * accel
    p = force * v_mid
    return np.where(p > 0, p / 0.9, 0.6 * p) + 300.0


def fuel_g(p_engine_w: np.ndarray, on: np.ndarray) -> np.ndarray:
    """Fuel of one step [g]: a Willans line while the engine is on."""
    return np.where(on > 0, (p_engine_w / 0.38 + 1.5e3) * DT_S / Q_LHV_J_PER_G, 0.0)


def make_problem(soc_points: int) -> DPProblem:
    demand = traction_power_w()

    def model(x, u, k):
        soc, engine_on = x  # (1, n_soc, 1) and (1, 1, 2) on the grid
        (p_engine,) = u  # (n_controls, 1, 1)
        on_next = (p_engine > 0).astype(float) + 0 * engine_on
        p_batt = demand[k] - p_engine
        soc_next = soc - p_batt * DT_S / CAPACITY_J
        cost = fuel_g(p_engine, on_next) + START_FUEL_G * ((on_next > 0) & (engine_on == 0))
        infeasible = np.abs(p_batt) > P_BATT_MAX_W
        return (soc_next, on_next), cost, infeasible

    return DPProblem(
        [np.linspace(0.40, 0.60, soc_points), np.array([0.0, 1.0])],
        [ENGINE_POWERS_W],
        demand.size,
        model,
        final_bounds=[(0.498, 0.502), (0.0, 0.0)],
        discrete=[False, True],
        state_names=["soc", "engine_on"],
        control_names=["engine_power_w"],
    )


def thermostat(problem: DPProblem, soc_on: float = 0.48, soc_off: float = 0.52) -> dict:
    """A rule on the same model: the engine at 25 kW from below ``soc_on`` until above
    ``soc_off``, raised when the battery alone would exceed its power limit."""
    demand = traction_power_w()
    soc, on, fuel = 0.5, 0.0, 0.0
    for k in range(problem.n_steps):
        want = soc < soc_on or (on > 0 and soc <= soc_off)
        p_engine = 25.0e3 if want else 0.0
        p_engine = min(ENGINE_POWERS_W[-1], max(p_engine, demand[k] - P_BATT_MAX_W))
        (s_next, on_next), cost, _ = problem.model(
            (np.array([[[soc]]]), np.array([[[on]]])), (np.array([[[p_engine]]]),), k
        )
        soc, on = float(np.ravel(s_next)[0]), float(np.ravel(on_next)[0])
        fuel += float(np.ravel(cost)[0])
    return {"fuel_g": fuel, "soc_final": soc}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--soc-points", type=int, default=301)
    ap.add_argument(
        "--plot",
        default=None,
        metavar="PATH",
        help="save the SOC and engine power trajectories as a PNG",
    )
    args = ap.parse_args(argv)

    problem = make_problem(args.soc_points)
    print(
        f"parallel hybrid on UDDS: {problem.n_steps} steps, grid {problem.grid_shape} x "
        f"{problem.n_controls} controls"
    )
    solutions = {}
    for backend in ("numba", "numpy"):
        try:
            t0 = time.perf_counter()
            solutions[backend] = solve(problem, [0.5, 0.0], backend=backend)
            note = (
                " (the first numba call loads or compiles its kernels)"
                if backend == "numba"
                else ""
            )
            print(f"  {backend:5s} backend: {time.perf_counter() - t0:.2f} s{note}")
        except Exception as exc:  # noqa: BLE001 - numba not installed: say so, go on
            print(f"  {backend:5s} backend: not available ({exc})")
    sol = solutions.get("numba", solutions["numpy"])
    if len(solutions) == 2:
        same = np.array_equal(solutions["numba"].controls, solutions["numpy"].controls)
        print(f"  both backends choose the same controls: {same}")
    power = sol.controls[:, 0]
    starts = int(np.sum((sol.states[1:, 1] > 0) & (sol.states[:-1, 1] == 0)))
    print(
        f"DP optimum: fuel {sol.total_cost:.1f} g, final SOC {100 * sol.states[-1, 0]:.2f} %, "
        f"engine on {int(np.sum(power > 0))} s, {starts} starts, "
        f"mean engine power when on {power[power > 0].mean() / 1e3:.1f} kW"
    )
    rule = thermostat(problem)
    print(
        f"thermostat (25 kW between 48 and 52 %): fuel {rule['fuel_g']:.1f} g, final SOC "
        f"{100 * rule['soc_final']:.2f} %"
    )
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        t = np.arange(problem.n_steps + 1)
        fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(9, 5))
        ax1.plot(t, 100 * sol.states[:, 0])
        ax1.set_ylabel("SOC [%]")
        ax2.step(t[:-1], power / 1e3, where="post", label="engine")
        ax2.plot(t[:-1], traction_power_w() / 1e3, lw=0.6, label="demand")
        ax2.set_ylabel("power [kW]")
        ax2.set_xlabel("time [s]")
        ax2.legend()
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
        print(f"saved {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
