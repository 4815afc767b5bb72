"""The Table 5.18 5-cycle sequence as one stitched CS problem, and the BEVx label (Table 5.24).

:func:`five_cycle`
    UDDS, HWFET, US06, SC03 (A/C on, 1500 W), UDDS (300 W otherwise) as **one** stitched
    problem with a per-step auxiliary load, so the SOC carries over from one cycle to the next;
    per-segment and total fuel, MPG (total distance / total gallons), SOC deviation, J1711;
    optionally the DP optimum of the same stitched problem as the reference (thesis Table 5.19
    "compared to DP": DP fuel / strategy fuel = strategy MPG / DP MPG).
:func:`bevx_label`
    MPGe electric (the EPA 2-cycle label of the BEVx in charge depletion, from a full battery
    down to the CS level, :func:`ems.procedures.bev.label` with ``soc_end = soc_cs``), MPG
    gasoline (the 5-cycle CS result), electric range, the fuel tank sized so that the APU range
    does not exceed the electric range (requirement #04), and the total range.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from drivelines.cycles import stitch
from drivelines.errors import ParameterError
from drivelines.units import LITRES_PER_GALLON, M_PER_MI
from ems.dp.reference import dp_at_final_soc
from ems.procedures.cs_report import ProcedureReport
from ems.procedures.cs_test import (
    _D,
    AC_OFF_W,
    AC_ON_W,
    J1711_LIMIT,
    CSSettings,
    _want_progress,
    j1711,
    load_cs_cycle,
    procedure_aux_w,
    short_dwells,
)
from ems.strategies import EmsResult, EnergyProblem, run_strategy

#: Table 5.18: the 5-cycle sequence, (cycle, auxiliary load [W]).
FIVE_CYCLE_SEQUENCE = (
    ("udds", AC_OFF_W),
    ("hwfet", AC_OFF_W),
    ("us06", AC_OFF_W),
    ("sc03", AC_ON_W),
    ("udds", AC_OFF_W),
)
#: The thesis' label MPG (Table 5.24: R-ECMS, MDT 10 s, 5-cycle) and tank (§5.4.3).
THESIS_LABEL = {
    "mpge_electric": 108.0,
    "mpg_gasoline": 55.50,
    "electric_range_mi": 80.2,
    "total_range_mi": 160.0,
    "fuel_tank_l": 5.5,
}
#: Requirement #03 (thesis §5.2.2): electric range >= 80 mi.
MIN_ELECTRIC_RANGE_MI = 80.0
#: Dwell time of the label's 5-cycle run: the thesis' final configuration (R-ECMS, MDT 10 s).
LABEL_MDT_S = 10.0


def five_cycle_problem(
    vehicle, cycle_dir=None, sequence=FIVE_CYCLE_SEQUENCE
) -> tuple[EnergyProblem, list[dict]]:
    """The stitched Table 5.18 problem and its segments.

    Returns
    -------
    problem : EnergyProblem
        One problem over UDDS+HWFET+US06+SC03+UDDS from the CS level, with the auxiliary load
        of each segment per step.
    segments : list of dict
        ``cycle``, ``aux_w``, ``first_step``, ``end_step`` (exclusive) of each segment.
    """
    parts = [load_cs_cycle(name, cycle_dir) for name, _ in sequence]
    stitched = stitch(parts, name="five_cycle")
    # end time of each segment on the stitched time axis (stitch merges standstill joins)
    ends = [float(stitch(parts[: i + 1]).time_s[-1]) for i in range(len(parts))]
    t = np.asarray(stitched.time_s, float)
    seg_of_step = np.searchsorted(np.asarray(ends), t[1:] - 1e-9, side="left")
    aux_of = [procedure_aux_w(vehicle, w) for _, w in sequence]  # --param aux_w applies
    aux = np.array([aux_of[i] for i in seg_of_step])
    problem = EnergyProblem(vehicle, stitched, aux_w=aux)
    segments = []
    for i, ((name, _table_w), part) in enumerate(zip(sequence, parts)):
        steps = np.flatnonzero(seg_of_step == i)
        segments.append(
            {
                "cycle": part.name,
                "aux_w": aux_of[i],
                "first_step": int(steps[0]),
                "end_step": int(steps[-1]) + 1,
            }
        )
    return problem, segments


def _segment_rows(problem: EnergyProblem, res: EmsResult, segments: list[dict]) -> list[dict]:
    v = problem.speed_mps
    dist = 0.5 * (v[1:] + v[:-1]) * problem.dt_s
    on = np.asarray(res.speed_rpm) > 0
    start_flags = ~on[:-1] & on[1:]
    rows = []
    for seg in segments:
        a, b = seg["first_step"], seg["end_step"]
        fuel = float(res.fuel_g[a:b].sum())
        miles = float(dist[a:b].sum()) / M_PER_MI
        gallons = fuel / problem.fuel_density_g_per_l / LITRES_PER_GALLON
        soc0, soc1 = float(res.soc[a]), float(res.soc[b])
        nec_wh = (soc1 - soc0) * problem.battery_energy_per_soc_j / 3600.0
        fuel_wh = fuel * problem.q_lhv_j_per_g / 3600.0
        rows.append(
            {
                "cycle": seg["cycle"],
                "aux_w": seg["aux_w"],
                "start_s": float(res.time_s[a]),
                "end_s": float(res.time_s[b]),
                "fuel_g": fuel,
                "distance_mi": miles,
                "mpg": miles / gallons if gallons > 0 else math.inf,
                "soc_start": soc0,
                "soc_end": soc1,
                "soc_deviation_pct": (soc1 - soc0) * 100.0,
                "engine_starts": int(start_flags[a:b].sum()),
                "net_energy_change_wh": nec_wh,
                "j1711_ok": bool(fuel_wh > 0 and abs(nec_wh) <= J1711_LIMIT * fuel_wh),
            }
        )
    return rows


def _total(problem: EnergyProblem, res: EmsResult, mdt_s: float) -> dict:
    s = res.summary
    gallons = s["fuel_g"] / problem.fuel_density_g_per_l / LITRES_PER_GALLON
    return {
        "fuel_g": s["fuel_g"],
        "fuel_l": gallons * LITRES_PER_GALLON,
        "fuel_gal": gallons,
        "distance_mi": s["distance_mi"],
        "mpg": s["mpg"],
        "soc_initial": s["soc_initial"],
        "soc_final": s["soc_final"],
        "soc_deviation_pct": s["soc_deviation_pct"],
        "engine_starts": s["engine_starts"],
        "engine_on_s": s["engine_on_s"],
        "window_violations": s["window_violations"],
        "net_energy_change_wh": s["net_energy_change_wh"],
        "j1711": j1711(problem, s),
        "j1711_ok": bool(j1711(problem, s)["ok"]),
        "short_dwells": short_dwells(res, mdt_s) if mdt_s > 0 else 0,
        "runtime_s": s["runtime_s"],
    }


def five_cycle(
    vehicle,
    strategy: str = _D.strategy,
    cycle_dir=_D.cycle_dir,
    mdt_s: float = _D.mdt_s,
    *,
    params: Mapping[str, float] | None = _D.params,
    dp_reference: bool = True,
    soc_points: int | None = _D.soc_points,
    progress: bool | None = _D.progress,
    keep_results: bool = False,
) -> dict:
    """The Table 5.18 5-cycle sequence as one stitched CS problem.

    Parameters
    ----------
    vehicle : Vehicle
    strategy : str
        Strategy under test (``recms``, ``ecms``, ``rule`` or ``dp``).
    cycle_dir : path, optional
        Where ``sc03.csv`` is (default: the shared data folder).
    mdt_s : float
        Mean dwell time of the strategy under test [s] (the DP reference has none).
    params : dict, optional
        Strategy parameter overrides.
    dp_reference : bool
        Also solve the DP of the same stitched problem (``soc_points`` SOC nodes).
    soc_points : int, optional
        DP SOC grid (default the thesis' 2600).
    keep_results : bool
        Add ``"results"`` (the :class:`EmsResult` of the strategy and of DP; not JSON).

    Returns
    -------
    dict
        ``segments`` (per cycle: fuel, distance, MPG, SOC start/end/deviation, starts, NEC,
        J1711), ``total`` (fuel g/L/gal, distance, MPG = total miles / total gallons, SOC
        deviation, starts, J1711), and with ``dp_reference`` a ``dp`` block (its total and
        segments, ``equal_final_soc``: the DP solved to the strategy's final SOC
        (:func:`ems.dp.reference.dp_at_final_soc`), ``mpg_ratio`` = strategy MPG / that DP's
        MPG, and ``mpg_ratio_to_target_dp`` against the DP solved to the CS target).
    """
    s = CSSettings(strategy, mdt_s, params, soc_points, None, cycle_dir, progress)
    mdt = s.mdt_s
    problem, segments = five_cycle_problem(vehicle, cycle_dir)
    show = _want_progress(progress)
    params = dict(s.params) if s.params is not None else None
    res = run_strategy(problem, strategy, params, mdt_s=mdt, soc_points=soc_points, progress=show)
    out = {
        "procedure": "five-cycle",
        "vehicle": vehicle.name,
        "strategy": strategy,
        "mdt_s": mdt,
        "sequence": [
            {"cycle": c, "aux_w": procedure_aux_w(vehicle, a)} for c, a in FIVE_CYCLE_SEQUENCE
        ],
        "segments": _segment_rows(problem, res, segments),
        "total": _total(problem, res, mdt),
        "trace_note": problem.trace_note,
        "parameters": res.summary.get("parameters", {}),
    }
    results = {strategy: res}
    if dp_reference:
        dp = (
            res
            if strategy == "dp"
            else run_strategy(problem, "dp", soc_points=soc_points, progress=show)
        )
        results["dp"] = dp
        dp_total = _total(problem, dp, 0.0)
        dp_total["soc_points"] = dp.summary["dp_soc_points"]
        dp_total["solve_s"] = dp.summary["dp_solve_s"]
        equal = (
            None
            if strategy == "dp"
            else dp_at_final_soc(problem, res.summary["soc_final"], soc_points or 2600, show)
        )
        fuel = out["total"]["fuel_g"]
        reference = dp_total["fuel_g"] if equal is None else equal["fuel_g"]
        out["dp"] = {
            "total": dp_total,
            "segments": _segment_rows(problem, dp, segments),
            "equal_final_soc": equal,
            "mpg_ratio": reference / fuel if fuel > 0 else math.nan,
            "mpg_ratio_to_target_dp": dp_total["fuel_g"] / fuel if fuel > 0 else math.nan,
            "ratio_basis": "strategy MPG / DP MPG = DP fuel / strategy fuel (same distance), "
            "the DP solved to the strategy's own final SOC (equal_final_soc) on the same plant "
            "with the same options; mpg_ratio_to_target_dp: against the DP solved to the "
            "CS target",
        }
    if keep_results:
        out["results"] = results
        out["problem"] = problem
    return ProcedureReport(out)


def _without_calibration(cd: dict) -> dict:
    """The electric figures of the label without the coulombic-efficiency calibration."""
    free = cd["without_calibration"]
    return {
        "coulombic_eff": free["coulombic_eff"],
        "coulombic_eff_calibrated": cd["coulombic_eff"],
        "mpge_electric": free["mpge_combined_adj"],
        "mpge_city_adj": free["mpge_city_adj"],
        "mpge_highway_adj": free["mpge_highway_adj"],
        "electric_range_mi": free["range_mi_adj"],
        "change_pct": {
            "mpge_electric": free["change_pct"]["mpge_combined_adj"],
            "mpge_city_adj": free["change_pct"]["mpge_city_adj"],
            "mpge_highway_adj": free["change_pct"]["mpge_highway_adj"],
            "electric_range_mi": free["change_pct"]["range_mi_adj"],
        },
    }


# long: a 25-line docstring and the label's ~35 result fields written out flat, one per line
def bevx_label(
    vehicle,
    strategy: str = _D.strategy,
    *,
    mdt_s: float = LABEL_MDT_S,
    params: Mapping[str, float] | None = _D.params,
    cycle_dir=_D.cycle_dir,
    apu_adjustment: float | None = None,
    tank_step_l: float = 0.1,
    progress: bool | None = _D.progress,
    five: dict | None = None,
    keep_results: bool = False,
) -> dict:
    """The BEVx label (thesis Table 5.24) and the fuel tank of requirement #04.

    * **MPGe electric**: combined adjusted MPGe of the EPA 2-cycle label in charge depletion
      (:func:`ems.procedures.bev.label`: full-depletion UDDS and HWFET from a full battery down to
      the CS level ``soc_cs`` = 6.5 %, the BEVx behaving as a BEV with the engine off).
    * **MPG gasoline**: the 5-cycle CS result (:func:`five_cycle`, total miles / total gallons)
      of ``strategy`` with ``mdt_s`` (the thesis' final configuration: R-ECMS, MDT 10 s; it
      reports 55.50 MPG).
    * **Electric range**: the combined adjusted CD range (requirement #03: >= 80 mi).
    * **Fuel tank**: the largest tank (a multiple of ``tank_step_l``) whose APU range, tank x
      MPG x ``apu_adjustment`` (default: the same 0.7 factor as the electric range), does not
      exceed the electric range (requirement #04). The thesis sized its 5.5 L on the unadjusted
      MPG; that tank is reported too (``fuel_tank_l_unadjusted_basis``).
    * **Total range**: electric + APU range.

    Parameters
    ----------
    five : dict, optional
        A :func:`five_cycle` result to reuse (its strategy and MDT are then the label's).
    keep_results : bool
        Add ``"results"``: the 5-cycle run (not JSON).
    """
    from ems.procedures.bev import ADJUSTMENT_FACTOR, label

    mdt = CSSettings(strategy, mdt_s, params, None, None, cycle_dir, progress).mdt_s
    k = ADJUSTMENT_FACTOR if apu_adjustment is None else float(apu_adjustment)
    if not (math.isfinite(k) and 0 < k <= 1):
        raise ParameterError(f"apu_adjustment must lie in (0, 1], got {k:g}")
    if not (isinstance(tank_step_l, (int, float)) and tank_step_l > 0):
        raise ParameterError(f"tank_step_l must be > 0 L, got {tank_step_l!r}")
    soc_cs = float(vehicle.parameters["soc_cs"])
    cd = label(vehicle, soc_end=soc_cs)
    if five is None:
        five = five_cycle(
            vehicle,
            strategy,
            cycle_dir,
            mdt,
            params=params,
            dp_reference=False,
            progress=progress,
            keep_results=keep_results,
        )
    total = five["total"]
    mpg = float(total["mpg"])
    e_range = float(cd["range_mi_adj"])
    tank_l, tank_gal_max, apu_range = _fuel_tank(e_range, mpg * k, tank_step_l)
    tank_gal = tank_l / LITRES_PER_GALLON
    tank_l_unadj = _fuel_tank(e_range, mpg, tank_step_l)[0]
    out = {
        "procedure": "label",
        "vehicle": vehicle.name,
        "strategy": five["strategy"],
        "mdt_s": five["mdt_s"],
        "mpge_electric": cd["mpge_combined_adj"],
        "mpge_city_adj": cd["mpge_city_adj"],
        "mpge_highway_adj": cd["mpge_highway_adj"],
        "mpg_gasoline": mpg,
        "mpg_basis": (
            f"5-cycle CS sequence (UDDS, HWFET, US06, SC03 A/C on, UDDS; one stitched "
            f"run from SOC {100 * soc_cs:g} %), {five['strategy']} with MDT "
            f"{five['mdt_s']:g} s, total miles / total gallons, no further "
            f"adjustment"
        ),
        "mpg_j1711_ok": bool(total["j1711_ok"]),
        "electric_range_mi": e_range,
        "electric_range_city_mi": cd["range_city_mi_adj"],
        "electric_range_highway_mi": cd["range_highway_mi_adj"],
        "electric_range_basis": (
            f"combined adjusted (0.7) CD range, full battery "
            f"{cd['soc_start']:g} down to SOC {soc_cs:g}"
        ),
        "electric_range_requirement_mi": MIN_ELECTRIC_RANGE_MI,
        "electric_range_ok": bool(e_range >= MIN_ELECTRIC_RANGE_MI),
        "apu_adjustment": k,
        "fuel_tank_l": tank_l,
        "fuel_tank_gal": tank_gal,
        "fuel_tank_max_l": tank_gal_max * LITRES_PER_GALLON,
        "fuel_tank_l_unadjusted_basis": tank_l_unadj,
        "apu_range_mi": apu_range,
        "apu_range_ok": bool(apu_range <= e_range + 1e-9),
        "total_range_mi": e_range + apu_range,
        "thesis": dict(THESIS_LABEL),
        "without_calibration": _without_calibration(cd),
        "cd_label": {key: val for key, val in cd.items() if key != "tests"},
        "five_cycle_total": total,
    }
    if keep_results and "results" in five:
        out["results"] = five["results"]
    return ProcedureReport(out)


def _fuel_tank(e_range_mi: float, apu_mpg: float, step_l: float) -> tuple[float, float, float]:
    """Requirement #04: the largest tank [L] (a multiple of ``step_l``) whose APU range at
    ``apu_mpg`` does not exceed the electric range; also the exact limit [gal] and the range
    of that tank [mi]."""
    gal_max = e_range_mi / apu_mpg
    tank_l = math.floor(gal_max * LITRES_PER_GALLON / step_l + 1e-9) * step_l
    return tank_l, gal_max, tank_l / LITRES_PER_GALLON * apu_mpg


__all__ = [
    "FIVE_CYCLE_SEQUENCE",
    "THESIS_LABEL",
    "MIN_ELECTRIC_RANGE_MI",
    "LABEL_MDT_S",
    "five_cycle_problem",
    "five_cycle",
    "bevx_label",
]
