"""The headline EMS ratios of the BEVx, pinned: strategy fuel / DP fuel and the final SOC
deviation of every strategy on UDDS, HWFET and US06 (docs/ems.md, "Charge-sustaining tests").

All runs are in-process through the public API (``ems.strategies.run_strategy``), each cycle
with its Table 5.18 auxiliary load (300 W), from the CS level 6.5 %, DP at 2600 SOC points.
The default run solves 7 DPs (3-4 s CPU each at 2600 points on the issue-10 plant): about
25 s CPU warm; the other equal-final-SOC cases and the 5-cycle sequence (~50 s CPU) are
``slow``. A first run in a fresh checkout also compiles the numba kernels (1-2 min, once).

Re-pin after an intended change of the plant, a strategy or the shipped tuned parameters:
``PYTHONPATH=. python tests/ems/test_headline_ratios.py [--five-cycle]`` prints the tables
below as measured; paste them over the old ones and say in the commit why the figures moved.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

# ---- pinned values (re-pin: see the module docstring) -----------------------------------------
REL_TOL = 0.005  # on each ratio and on the DP fuel, relative
SOC_ABS_TOL_PCT = 0.0005  # on each final SOC deviation, percentage points (or 2 % of it)
# The shipped tuned parameters the pins were measured with (ems/data/tuned_parameters.json).
PINNED_TUNED = {
    "recms": {"r_chg": 1.0609, "r_dis": 5.7735, "d_ex": 0.7963, "d_min": 0.0},
    "ecms": {"s_chg": 3.2151, "s_dis": 3.8133},
    "rule": {},
}
# cycle: (DP fuel g, DP final SOC deviation %)
PINNED_DP = {
    "udds": (341.9586, -0.005625),
    "hwfet": (551.3507, -0.006308),
    "us06": (556.9075, -0.006849),
}
# (strategy, parameter set): {cycle: (fuel / DP fuel, final SOC deviation %)}
# Re-pinned in issue 11 (the plant's SOC window guarantee): the US06 runs and the rule on
# UDDS used to take the battery below its floor (8-23 window violations); they are now
# derated instead, and their fuel moved (docs/ems.md, "SOC window guarantee").
PINNED = {
    ("recms", "tuned"): {
        "udds": (1.081791, -0.002195),
        "hwfet": (1.035746, -0.006744),
        "us06": (1.019540, 0.027611),
    },
    ("recms", "thesis"): {
        "udds": (1.154802, 0.017990),
        "hwfet": (1.059886, 0.184932),
        "us06": (1.022053, 0.031908),
    },
    ("ecms", "tuned"): {
        "udds": (0.942160, -0.567410),
        "hwfet": (1.034600, 0.119689),
        "us06": (1.015185, -0.007010),
    },
    ("ecms", "thesis"): {
        "udds": (1.008155, -0.476389),
        "hwfet": (1.019697, -0.134615),
        "us06": (1.022663, -0.083461),
    },
    ("rule", "shipped"): {
        "udds": (0.872924, -0.943562),
        "hwfet": (1.068701, 0.345660),
        "us06": (1.050327, 0.138032),
    },
}
# (strategy, parameter set): {cycle: fuel / fuel of the DP solved to the strategy's own final
# SOC (ems.dp.reference.dp_at_final_soc: final SOC in [s, s + 1e-4])}; every one >= 1.
PINNED_EQUAL_SOC = {
    ("recms", "tuned"): {"udds": 1.080589, "hwfet": 1.035465, "us06": 1.016643},
    ("recms", "thesis"): {"udds": 1.149482, "hwfet": 1.039577, "us06": 1.018574},
    ("ecms", "tuned"): {"udds": 1.039454, "hwfet": 1.021403, "us06": 1.015210},
    ("ecms", "thesis"): {"udds": 1.093657, "hwfet": 1.032548, "us06": 1.029860},
    ("rule", "shipped"): {"udds": 1.034616, "hwfet": 1.031367, "us06": 1.036881},
}
# R-ECMS 5-cycle MPG / DP MPG (slow test; docs/ems.md "5-cycle test").
PINNED_FIVE_CYCLE = {"tuned": 0.948193, "thesis": 0.924019}
# The DP-is-a-lower-bound test over random parameter sets: tests/ems/test_dp_lower_bound.py.
# ---------------------------------------------------------------------------------------------

CYCLES = tuple(PINNED_DP)
CASES = [(s, p, c) for (s, p) in PINNED for c in CYCLES]
# Each equal-final-SOC case solves one more DP (3-4 s CPU at 2600 points): the R-ECMS goal
# cases run by default, the others are slow.
FAST_EQUAL_SOC = {("recms", p, c) for p in ("tuned", "thesis") for c in ("udds", "hwfet")}
EQUAL_SOC_CASES = [
    pytest.param(*case, marks=() if case in FAST_EQUAL_SOC else pytest.mark.slow) for case in CASES
]

if __name__ == "__main__":  # run as a script to re-pin: tests/_shared.py on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _shared import HAVE_SC03, SHARED_CYCLES  # noqa: E402
from drivelines.cycles import load_cycle  # noqa: E402
from drivelines.vehicle import get_vehicle  # noqa: E402
from ems.dp.reference import dp_at_final_soc  # noqa: E402
from ems.procedures.charge_sustaining import CYCLE_AUX_W, five_cycle  # noqa: E402
from ems.strategies import (  # noqa: E402
    THESIS_PARAMETERS,
    EnergyProblem,
    default_parameters,
    run_strategy,
)


def _params(strategy: str, pset: str) -> dict[str, float] | None:
    return dict(THESIS_PARAMETERS[strategy]) if pset == "thesis" else None


class Runs:
    """Problems and runs, each computed once per session."""

    def __init__(self, vehicle, cycles: dict) -> None:
        self.vehicle = vehicle
        self.cycles = cycles
        self._problems: dict = {}
        self._runs: dict = {}

    def problem(self, cycle: str) -> EnergyProblem:
        if cycle not in self._problems:
            cyc = self.cycles.get(cycle) or load_cycle(cycle)
            self._problems[cycle] = EnergyProblem(self.vehicle, cyc, aux_w=CYCLE_AUX_W[cycle])
        return self._problems[cycle]

    def summary(self, strategy: str, pset: str, cycle: str) -> dict:
        key = (strategy, pset, cycle)
        if key not in self._runs:
            res = run_strategy(self.problem(cycle), strategy, _params(strategy, pset))
            self._runs[key] = res.summary
        return self._runs[key]

    def dp(self, cycle: str) -> dict:
        return self.summary("dp", "-", cycle)

    def dp_to(self, cycle: str, soc_final: float) -> dict:
        """The DP solved to a given final SOC (the causal run's): ``dp_at_final_soc``."""
        key = ("dp_to", round(soc_final, 12), cycle)
        if key not in self._runs:
            self._runs[key] = dp_at_final_soc(self.problem(cycle), soc_final)
        return self._runs[key]


@pytest.fixture(scope="module")
def runs(bevx, udds, hwfet) -> Runs:
    return Runs(bevx, {"udds": udds, "hwfet": hwfet})


def _soc_close(new: float, pinned: float) -> bool:
    return abs(new - pinned) <= max(SOC_ABS_TOL_PCT, 0.02 * abs(pinned))


def test_the_pins_were_measured_with_the_shipped_tuned_parameters():
    for strategy, pinned in PINNED_TUNED.items():
        shipped = default_parameters(strategy)
        assert shipped.keys() == pinned.keys() and all(
            math.isclose(shipped[k], v, rel_tol=1e-4) for k, v in pinned.items()
        ), (
            f"the shipped {strategy} parameters {shipped} are not the pinned {pinned}: re-pin "
            "(python tests/ems/test_headline_ratios.py)"
        )


@pytest.mark.parametrize("cycle", CYCLES)
def test_dp_fuel_and_soc(runs, cycle):
    s = runs.dp(cycle)
    fuel, dev = PINNED_DP[cycle]
    assert math.isclose(s["fuel_g"], fuel, rel_tol=REL_TOL), (cycle, s["fuel_g"], fuel)
    assert _soc_close(s["soc_deviation_pct"], dev), (cycle, s["soc_deviation_pct"], dev)


@pytest.mark.parametrize("strategy, pset, cycle", CASES)
def test_ratio_to_dp_and_soc_deviation(runs, strategy, pset, cycle):
    s = runs.summary(strategy, pset, cycle)
    ratio = s["fuel_g"] / runs.dp(cycle)["fuel_g"]
    pin_ratio, pin_dev = PINNED[(strategy, pset)][cycle]
    assert math.isclose(ratio, pin_ratio, rel_tol=REL_TOL), (
        f"{strategy} ({pset}) {cycle}: fuel / DP fuel {ratio:.6f}, pinned {pin_ratio:.6f}"
    )
    assert _soc_close(s["soc_deviation_pct"], pin_dev), (
        f"{strategy} ({pset}) {cycle}: SOC deviation {s['soc_deviation_pct']:.6f} %, "
        f"pinned {pin_dev:.6f} %"
    )


@pytest.mark.parametrize("strategy, pset, cycle", EQUAL_SOC_CASES)
def test_ratio_to_the_dp_at_equal_final_soc(runs, strategy, pset, cycle):
    s = runs.summary(strategy, pset, cycle)
    dp = runs.dp_to(cycle, s["soc_final"])
    ratio = s["fuel_g"] / dp["fuel_g"]
    assert ratio >= 1.0 - 1e-3, f"{strategy} ({pset}) {cycle} beats the DP: {ratio:.6f}"
    pin = PINNED_EQUAL_SOC.get((strategy, pset), {}).get(cycle)
    assert pin is not None, f"not pinned yet: {strategy} ({pset}) {cycle} measures {ratio:.6f}"
    assert math.isclose(ratio, pin, rel_tol=REL_TOL), (strategy, pset, cycle, ratio, pin)


@pytest.mark.slow
@pytest.mark.skipif(not HAVE_SC03, reason=f"SC03 is not in {SHARED_CYCLES}")
def test_five_cycle_recms_mpg_ratio(bevx):
    """R-ECMS over the stitched 5-cycle sequence against its DP (one DP of 4703 steps)."""
    got = _five_cycle_ratios(bevx)
    for pset, pin in PINNED_FIVE_CYCLE.items():
        assert math.isclose(got[pset], pin, rel_tol=REL_TOL), (pset, got[pset], pin)


def _five_cycle_ratios(vehicle) -> dict[str, float]:
    """DP fuel / R-ECMS fuel over the 5-cycle sequence (= MPG ratio), tuned and thesis."""
    tuned = five_cycle(vehicle, "recms", SHARED_CYCLES)
    thesis = five_cycle(
        vehicle, "recms", SHARED_CYCLES, params=THESIS_PARAMETERS["recms"], dp_reference=False
    )
    dp_fuel = tuned["dp"]["total"]["fuel_g"]
    return {"tuned": tuned["dp"]["mpg_ratio"], "thesis": dp_fuel / thesis["total"]["fuel_g"]}


def _measure(five: bool) -> None:
    """Print the pinned tables as measured now (for re-pinning)."""
    r = Runs(get_vehicle("bevx"), {})
    tuned = {s: {k: round(v, 4) for k, v in default_parameters(s).items()} for s in PINNED_TUNED}
    print(f"PINNED_TUNED = {tuned!r}")
    print("PINNED_DP = {")
    for c in CYCLES:
        d = r.dp(c)
        print(f'    "{c}": ({d["fuel_g"]:.4f}, {d["soc_deviation_pct"]:.6f}),')
    print("}\nPINNED = {")
    for strategy, pset in PINNED:
        print(f'    ("{strategy}", "{pset}"): {{')
        for c in CYCLES:
            s = r.summary(strategy, pset, c)
            ratio = s["fuel_g"] / r.dp(c)["fuel_g"]
            print(f'        "{c}": ({ratio:.6f}, {s["soc_deviation_pct"]:.6f}),')
        print("    },")
    print("}")
    print("PINNED_EQUAL_SOC = {")
    for strategy, pset in PINNED:
        cells = []
        for c in CYCLES:
            s = r.summary(strategy, pset, c)
            cells.append(f'"{c}": {s["fuel_g"] / r.dp_to(c, s["soc_final"])["fuel_g"]:.6f}')
        print(f'    ("{strategy}", "{pset}"): {{{", ".join(cells)}}},')
    print("}")
    if five:
        got = _five_cycle_ratios(r.vehicle)
        print(f"PINNED_FIVE_CYCLE = { ({k: round(v, 6) for k, v in got.items()})!r}")


if __name__ == "__main__":
    _measure("--five-cycle" in sys.argv)
