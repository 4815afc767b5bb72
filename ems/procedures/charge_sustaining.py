"""Charge-sustaining procedures of the BEVx (thesis §5.4.3-§5.5.3): CS tests, the 5-cycle
sequence, the mean-dwell-time sweep and the final label.

Every procedure runs the strategies through :func:`ems.strategies.registry.run_strategy` on an
:class:`~ems.strategies.problem.EnergyProblem`, so fuel, SOC and the SAE J1711 check are accounted exactly as
for a single ``ems run``.

:func:`charge_sustaining_test`
    One cycle from the CS level (6.5 %) with one strategy; the summary adds the **SAE J1711**
    net-energy-change check: the test is valid when ``|NEC| <= 1 %`` of the fuel energy
    (``NEC = ΔSOC · Q · V_oc``, fuel energy = fuel mass · Q_LHV).
:func:`cs_cycles`
    The CS test on UDDS, HWFET, US06 and SC03 (the default ``ems cs`` procedure); each cycle
    with its Table 5.18 auxiliary load (A/C on, 1500 W, on SC03; 300 W otherwise).
:func:`five_cycle`
    Table 5.18: UDDS, HWFET, US06, SC03 (A/C on, 1500 W), UDDS (300 W otherwise) as **one**
    stitched problem with a per-step auxiliary load, so the SOC carries over from one cycle to
    the next; per-segment and total fuel, MPG (total distance / total gallons), SOC deviation,
    J1711; optionally the DP optimum of the same stitched problem as the reference (thesis
    Table 5.19 "compared to DP": DP fuel / strategy fuel = strategy MPG / DP MPG).
:func:`mdt_sweep`
    Table 5.20: final SOC deviation, fuel and engine starts per cycle and mean dwell time.
:func:`bevx_label`
    Table 5.24: MPGe electric (the EPA 2-cycle label of the BEVx in charge depletion, from a full
    battery down to the CS level, :func:`ems.procedures.bev.label` with ``soc_end = soc_cs``), MPG
    gasoline (the 5-cycle CS result), electric range, the fuel tank sized so that the APU range
    does not exceed the electric range (requirement #04), and the total range.

SC03 is not bundled with the package; it is read from a user directory (``cycle_dir=``, the
``DRIVELINES_CYCLE_DIR`` variable) or, by default, from the workspace's shared data folder
``<repo>/../shared/data/cycles`` when that exists (:func:`default_cycle_dir`).
"""

from __future__ import annotations

import math
import sys
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drivelines.cycles.cycles import Cycle, load_cycle, stitch
from drivelines.errors import InputFileError, ParameterError
from ems.strategies.loop import EmsResult
from ems.strategies.problem import LITRES_PER_GALLON, METRES_PER_MILE, EnergyProblem
from ems.strategies.registry import check_name, run_strategy

__all__ = [
    "AC_OFF_W",
    "AC_ON_W",
    "CS_CYCLES",
    "FIVE_CYCLE_SEQUENCE",
    "J1711_LIMIT",
    "THESIS_MDTS_S",
    "apu_best_efficiency",
    "bevx_label",
    "charge_sustaining_test",
    "corrected_fuel_g",
    "cs_cycles",
    "cs_run",
    "default_cycle_dir",
    "dwell_episodes",
    "five_cycle",
    "five_cycle_problem",
    "j1711",
    "load_cs_cycle",
    "mdt_sweep",
    "short_dwells",
]

#: SAE J1711: a charge-sustaining test is valid when |NEC| <= 1 % of the fuel energy.
J1711_LIMIT = 0.01
#: Auxiliary loads of Table 5.18 [W].
AC_OFF_W = 300.0
AC_ON_W = 1500.0
#: The cycles of the CS tests (and of the 5-cycle sequence).
CS_CYCLES = ("udds", "hwfet", "us06", "sc03")
#: Table 5.18: the 5-cycle sequence, (cycle, auxiliary load [W]).
FIVE_CYCLE_SEQUENCE = (("udds", AC_OFF_W), ("hwfet", AC_OFF_W), ("us06", AC_OFF_W),
                       ("sc03", AC_ON_W), ("udds", AC_OFF_W))
#: Table 5.20: mean dwell times 0-60 s in steps of 10 s.
THESIS_MDTS_S = (0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0)
#: Auxiliary load of each cycle in the CS tests (Table 5.18).
CYCLE_AUX_W = {"udds": AC_OFF_W, "hwfet": AC_OFF_W, "us06": AC_OFF_W, "sc03": AC_ON_W}
#: The thesis' label MPG (Table 5.24: R-ECMS, MDT 10 s, 5-cycle) and tank (§5.4.3).
THESIS_LABEL = {"mpge_electric": 108.0, "mpg_gasoline": 55.50, "electric_range_mi": 80.2,
                "total_range_mi": 160.0, "fuel_tank_l": 5.5}
#: Requirement #03 (thesis §5.2.2): electric range >= 80 mi.
MIN_ELECTRIC_RANGE_MI = 80.0


# --------------------------------------------------------------------------------------------
# cycles
# --------------------------------------------------------------------------------------------
def default_cycle_dir() -> Path | None:
    """The workspace's shared cycle folder (``<repo>/../shared/data/cycles``) when it exists."""
    folder = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "cycles"
    return folder if folder.is_dir() else None


def load_cs_cycle(name: str | Cycle, cycle_dir=None) -> Cycle:
    """A cycle by name: bundled (udds, hwfet, us06, ftp75), else ``<name>.csv`` in
    ``cycle_dir``, ``$DRIVELINES_CYCLE_DIR`` or :func:`default_cycle_dir`.

    Raises
    ------
    InputFileError
        The cycle is in none of those places (the message names them and the ``--cycle-dir``
        option).
    """
    if isinstance(name, Cycle):
        return name
    if cycle_dir is not None and not Path(cycle_dir).is_dir():
        raise InputFileError(f"cycle directory '{cycle_dir}' does not exist")
    try:
        return load_cycle(name, cycle_dir)
    except InputFileError:
        fallback = default_cycle_dir()
        if cycle_dir is not None or fallback is None:
            raise
    try:
        return load_cycle(name, fallback)
    except InputFileError as exc:
        raise InputFileError(f"{exc}; the shared folder '{fallback}' does not have it either "
                             f"(give --cycle-dir DIR / cycle_dir=)") from None


def _aux_of(name: str, vehicle) -> float:
    """Table 5.18 auxiliary load of a named cycle (the vehicle's own for other cycles)."""
    return CYCLE_AUX_W.get(str(name).lower(), float(vehicle.parameters["aux_w"]))


# --------------------------------------------------------------------------------------------
# accounting helpers
# --------------------------------------------------------------------------------------------
def apu_best_efficiency(problem: EnergyProblem) -> float:
    """Best APU efficiency on the problem's speed grid: electrical output / fuel power [-]."""
    apu = problem.apu
    fuel_w = apu.fuel_g_per_s * problem.q_lhv_j_per_g
    eff = np.where(fuel_w > 0, apu.power_w / np.where(fuel_w > 0, fuel_w, 1.0), 0.0)
    return float(eff.max())


def corrected_fuel_g(problem: EnergyProblem, summary: dict, soc_final_ref: float) -> float:
    """Fuel of a run corrected to a reference final SOC.

    ``fuel + (soc_final_ref - soc_final) · Q · V_oc / (η_APU,best · Q_LHV)``: a run that ends
    below the reference is charged the fuel the APU needs at its best efficiency to make up the
    difference (the least it could cost); one that ends above is credited the same amount.
    Battery charging losses are ignored, which keeps the correction on the small side.
    """
    d_soc = float(soc_final_ref) - float(summary["soc_final"])
    energy_j = d_soc * problem.battery_energy_per_soc_j
    return float(summary["fuel_g"]) + energy_j / (apu_best_efficiency(problem)
                                                  * problem.q_lhv_j_per_g)


def j1711(problem: EnergyProblem, summary: dict) -> dict:
    """SAE J1711 net-energy-change check of a CS run: ``|NEC| <= 1 %`` of the fuel energy."""
    nec_wh = float(summary["net_energy_change_wh"])
    fuel_wh = float(summary["fuel_g"]) * problem.q_lhv_j_per_g / 3600.0
    ratio = abs(nec_wh) / fuel_wh if fuel_wh > 0 else math.inf
    return {"nec_wh": nec_wh, "fuel_energy_wh": fuel_wh, "nec_ratio": ratio,
            "limit": J1711_LIMIT, "ok": bool(ratio <= J1711_LIMIT)}


def dwell_episodes(res: EmsResult) -> list[dict]:
    """Engine on/off episodes of a run: ``state`` ('on'/'off'), ``start_s``, ``duration_s``,
    ``complete`` (False for the first and the last episode, cut by the cycle's ends).

    The state of step ``k`` is the engine state at its end (``speed_rpm[k + 1] > 0``, a start
    step counts as on), the duration the sum of the step lengths.
    """
    on = np.asarray(res.speed_rpm[1:]) > 0
    dt = np.diff(np.asarray(res.time_s, float))
    if on.size == 0:
        return []
    edges = np.flatnonzero(np.diff(on.astype(np.int8))) + 1
    starts = np.concatenate(([0], edges))
    ends = np.concatenate((edges, [on.size]))
    out = []
    for i, (a, b) in enumerate(zip(starts, ends)):
        out.append({"state": "on" if on[a] else "off", "start_s": float(res.time_s[a]),
                    "duration_s": float(dt[a:b].sum()),
                    "complete": bool(0 < i < starts.size - 1)})
    return out


def short_dwells(res: EmsResult, mdt_s: float) -> int:
    """Complete engine episodes shorter than ``mdt_s``: each one is a safety release of the
    dwell rule (the loop lets the engine switch early only when nothing else keeps the SOC
    window and the battery limits)."""
    return sum(1 for e in dwell_episodes(res)
               if e["complete"] and e["duration_s"] < float(mdt_s) - 1e-9)


def _want_progress(progress: bool | None) -> bool:
    return bool(progress) if progress is not None else bool(getattr(sys.stderr, "isatty",
                                                                    lambda: False)())


def _bar(items, progress: bool | None, desc: str):
    if not _want_progress(progress):
        return items
    try:
        from tqdm import tqdm
    except ImportError:       # the 'ems' extra is not installed: no bar
        return items
    return tqdm(items, desc=desc, leave=False)


def _check_mdt(mdt_s) -> float:
    try:
        x = float(mdt_s)
    except (TypeError, ValueError):
        raise ParameterError(f"mdt must be a number of seconds, got {mdt_s!r}") from None
    if not (math.isfinite(x) and x >= 0):
        raise ParameterError(f"mdt must be a finite number of seconds >= 0, got {x:g}")
    return x


# --------------------------------------------------------------------------------------------
# charge-sustaining test of one cycle
# --------------------------------------------------------------------------------------------
def cs_run(vehicle, cycle, strategy: str = "recms", *, aux_w=None, mdt_s: float = 0.0,
           params: dict | None = None, soc_points: int | None = None,
           soc_initial: float | None = None, cycle_dir=None, progress: bool = False
           ) -> tuple[EnergyProblem, EmsResult]:
    """The problem and the run behind :func:`charge_sustaining_test` (for plots and series)."""
    check_name(strategy)
    mdt = _check_mdt(mdt_s)
    cyc = load_cs_cycle(cycle, cycle_dir)
    problem = EnergyProblem(vehicle, cyc, soc_initial=soc_initial, aux_w=aux_w)
    res = run_strategy(problem, strategy, params, mdt_s=mdt, soc_points=soc_points,
                       progress=progress)
    return problem, res


def charge_sustaining_test(vehicle, cycle, strategy: str = "recms", aux_w=None,
                           mdt_s: float = 0.0, *, params: dict | None = None,
                           soc_points: int | None = None, soc_initial: float | None = None,
                           cycle_dir=None, progress: bool = False) -> dict:
    """One charge-sustaining test: the cycle from the CS level with one strategy.

    Parameters
    ----------
    vehicle : Vehicle
        A vehicle with an APU (``get_vehicle("bevx")``).
    cycle : str or Cycle
        Cycle name (bundled, or a CSV in ``cycle_dir``; ``sc03`` from the shared folder) or a
        :class:`~drivelines.cycles.cycles.Cycle`.
    strategy : str
        ``dp``, ``ecms``, ``recms`` or ``rule``.
    aux_w : float or array, optional
        Auxiliary load [W] (default: the vehicle's, 300 W).
    mdt_s : float
        Minimum engine on/off dwell time [s] (causal strategies).
    params : dict, optional
        Strategy parameter overrides.
    soc_points : int, optional
        DP SOC grid (default 2600).
    soc_initial : float, optional
        Initial SOC (default the CS level 0.065).
    cycle_dir : path, optional
        Directory of user cycle CSV files.

    Returns
    -------
    dict
        The run summary (:func:`ems.strategies.loop.summarize`: ``fuel_g``, ``mpg``,
        ``soc_deviation_pct``, ``engine_starts``, ``window_violations``,
        ``net_energy_change_wh``, ``j1711_ok``, ...) plus ``j1711`` (NEC, fuel energy, ratio,
        limit, ok), ``aux_w`` (mean), ``fuel_l``, ``short_dwells`` (episodes shorter than
        ``mdt_s``: safety releases) and ``trace_note``.
    """
    problem, res = cs_run(vehicle, cycle, strategy, aux_w=aux_w, mdt_s=mdt_s, params=params,
                          soc_points=soc_points, soc_initial=soc_initial, cycle_dir=cycle_dir,
                          progress=progress)
    return _cs_summary(problem, res, mdt_s)


def _cs_summary(problem: EnergyProblem, res: EmsResult, mdt_s: float) -> dict:
    s = dict(res.summary)
    s["j1711"] = j1711(problem, s)
    s["aux_w"] = float(np.mean(problem.aux_w))
    s["fuel_l"] = s["fuel_g"] / problem.fuel_density_g_per_l
    s["short_dwells"] = short_dwells(res, mdt_s) if mdt_s > 0 else 0
    s["trace_note"] = problem.trace_note
    return s


def cs_cycles(vehicle, strategy: str = "recms", *, cycles: Sequence[str] = CS_CYCLES,
              mdt_s: float = 0.0, params: dict | None = None, soc_points: int | None = None,
              cycle_dir=None, progress: bool | None = False, keep_results: bool = False
              ) -> dict:
    """CS tests on each cycle (default UDDS, HWFET, US06, SC03), each with its Table 5.18
    auxiliary load (SC03 A/C on, 1500 W; 300 W otherwise).

    Returns
    -------
    dict
        ``{"strategy", "mdt_s", "cycles": {name: summary}}``; with ``keep_results`` also
        ``"results"``: the :class:`EmsResult` of each cycle (not JSON-serialisable).
    """
    if not cycles:
        raise ParameterError("cs_cycles: no cycles given")
    out, results = {}, {}
    for name in _bar(list(cycles), progress, f"CS tests ({strategy})"):
        cyc = load_cs_cycle(name, cycle_dir)
        problem, res = cs_run(vehicle, cyc, strategy, aux_w=_aux_of(cyc.name, vehicle),
                              mdt_s=mdt_s, params=params, soc_points=soc_points)
        out[cyc.name] = _cs_summary(problem, res, mdt_s)
        results[cyc.name] = res
    report = {"procedure": "cycles", "vehicle": vehicle.name, "strategy": strategy,
              "mdt_s": float(mdt_s), "cycles": out}
    if keep_results:
        report["results"] = results
    return report


# --------------------------------------------------------------------------------------------
# the 5-cycle sequence
# --------------------------------------------------------------------------------------------
def five_cycle_problem(vehicle, cycle_dir=None, sequence=FIVE_CYCLE_SEQUENCE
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
    ends = [float(stitch(parts[:i + 1]).time_s[-1]) for i in range(len(parts))]
    t = np.asarray(stitched.time_s, float)
    seg_of_step = np.searchsorted(np.asarray(ends), t[1:] - 1e-9, side="left")
    aux = np.array([float(sequence[i][1]) for i in seg_of_step])
    problem = EnergyProblem(vehicle, stitched, aux_w=aux)
    segments = []
    for i, ((name, aux_w), part) in enumerate(zip(sequence, parts)):
        steps = np.flatnonzero(seg_of_step == i)
        segments.append({"cycle": part.name, "aux_w": float(aux_w),
                         "first_step": int(steps[0]), "end_step": int(steps[-1]) + 1})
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
        miles = float(dist[a:b].sum()) / METRES_PER_MILE
        gallons = fuel / problem.fuel_density_g_per_l / LITRES_PER_GALLON
        soc0, soc1 = float(res.soc[a]), float(res.soc[b])
        nec_wh = (soc1 - soc0) * problem.battery_energy_per_soc_j / 3600.0
        fuel_wh = fuel * problem.q_lhv_j_per_g / 3600.0
        rows.append({
            "cycle": seg["cycle"], "aux_w": seg["aux_w"],
            "start_s": float(res.time_s[a]), "end_s": float(res.time_s[b]),
            "fuel_g": fuel, "distance_mi": miles,
            "mpg": miles / gallons if gallons > 0 else math.inf,
            "soc_start": soc0, "soc_end": soc1, "soc_deviation_pct": (soc1 - soc0) * 100.0,
            "engine_starts": int(start_flags[a:b].sum()),
            "net_energy_change_wh": nec_wh,
            "j1711_ok": bool(fuel_wh > 0 and abs(nec_wh) <= J1711_LIMIT * fuel_wh),
        })
    return rows


def _total(problem: EnergyProblem, res: EmsResult, mdt_s: float) -> dict:
    s = res.summary
    gallons = s["fuel_g"] / problem.fuel_density_g_per_l / LITRES_PER_GALLON
    return {
        "fuel_g": s["fuel_g"], "fuel_l": gallons * LITRES_PER_GALLON, "fuel_gal": gallons,
        "distance_mi": s["distance_mi"], "mpg": s["mpg"],
        "soc_initial": s["soc_initial"], "soc_final": s["soc_final"],
        "soc_deviation_pct": s["soc_deviation_pct"], "engine_starts": s["engine_starts"],
        "engine_on_s": s["engine_on_s"], "window_violations": s["window_violations"],
        "net_energy_change_wh": s["net_energy_change_wh"], "j1711": j1711(problem, s),
        "j1711_ok": bool(j1711(problem, s)["ok"]),
        "short_dwells": short_dwells(res, mdt_s) if mdt_s > 0 else 0,
        "runtime_s": s["runtime_s"],
    }


def five_cycle(vehicle, strategy: str = "recms", cycle_dir=None, mdt_s: float = 0.0, *,
               params: dict | None = None, dp_reference: bool = True,
               soc_points: int | None = None, progress: bool | None = False,
               keep_results: bool = False) -> dict:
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
        segments, ``mpg_ratio`` = strategy MPG / DP MPG, ``mpg_ratio_corrected`` with the
        strategy's fuel corrected to the DP's final SOC by :func:`corrected_fuel_g`).
    """
    check_name(strategy)
    mdt = _check_mdt(mdt_s)
    problem, segments = five_cycle_problem(vehicle, cycle_dir)
    show = _want_progress(progress)
    res = run_strategy(problem, strategy, params, mdt_s=mdt, soc_points=soc_points,
                       progress=show)
    out = {"procedure": "five-cycle", "vehicle": vehicle.name, "strategy": strategy,
           "mdt_s": mdt, "sequence": [{"cycle": c, "aux_w": a} for c, a in
                                      FIVE_CYCLE_SEQUENCE],
           "segments": _segment_rows(problem, res, segments),
           "total": _total(problem, res, mdt), "trace_note": problem.trace_note,
           "parameters": res.summary.get("parameters", {})}
    results = {strategy: res}
    if dp_reference:
        dp = res if strategy == "dp" else run_strategy(problem, "dp", soc_points=soc_points,
                                                       progress=show)
        results["dp"] = dp
        dp_total = _total(problem, dp, 0.0)
        dp_total["soc_points"] = dp.summary["dp_soc_points"]
        dp_total["solve_s"] = dp.summary["dp_solve_s"]
        corrected = corrected_fuel_g(problem, res.summary, dp.summary["soc_final"])
        out["dp"] = {
            "total": dp_total, "segments": _segment_rows(problem, dp, segments),
            "mpg_ratio": dp_total["fuel_g"] / out["total"]["fuel_g"]
            if out["total"]["fuel_g"] > 0 else math.nan,
            "fuel_corrected_g": corrected,
            "mpg_ratio_corrected": dp_total["fuel_g"] / corrected if corrected > 0 else math.nan,
            "ratio_basis": "strategy MPG / DP MPG = DP fuel / strategy fuel (same distance); "
                           "corrected: strategy fuel moved to the DP's final SOC at the APU's "
                           "best efficiency",
        }
    if keep_results:
        out["results"] = results
        out["problem"] = problem
    return out


# --------------------------------------------------------------------------------------------
# mean dwell time sweep (Table 5.20)
# --------------------------------------------------------------------------------------------
def mdt_sweep(vehicle, strategy: str = "recms", cycles: Sequence[str] = ("udds", "hwfet"),
              mdts: Sequence[float] = THESIS_MDTS_S, *, params: dict | None = None,
              cycle_dir=None, progress: bool | None = False, executor=None) -> dict:
    """Final SOC deviation, fuel and engine starts per cycle and mean dwell time (Table 5.20).

    Parameters
    ----------
    executor : concurrent.futures.Executor or dask.distributed.Client, optional
        Run the (MDT, cycle) cases on it (``submit``/``result``); each worker rebuilds the
        vehicle from its registry name and overrides once. Same results as in-process.

    Returns
    -------
    dict
        ``rows``: one per MDT, ``{"mdt_s": x, "<cycle>": {"soc_deviation_pct", "fuel_g",
        "engine_starts", "window_violations", "short_dwells", "j1711_ok"}, ...}``.
    """
    check_name(strategy)
    if strategy == "dp":
        raise ParameterError("mdt_sweep: the dwell rule applies to the causal strategies "
                             "(ecms, recms, rule), not to dp")
    if not cycles:
        raise ParameterError("mdt_sweep: no cycles given")
    mdt_values = [_check_mdt(m) for m in mdts]
    if not mdt_values:
        raise ParameterError("mdt_sweep: no dwell times given")
    loaded = {}
    for name in cycles:
        cyc = load_cs_cycle(name, cycle_dir)
        loaded[cyc.name] = cyc
    jobs = [(m, name) for m in mdt_values for name in loaded]
    by_mdt: dict[float, dict] = {m: {"mdt_s": m} for m in mdt_values}
    if executor is None:
        problems = {name: EnergyProblem(vehicle, cyc, aux_w=_aux_of(name, vehicle))
                    for name, cyc in loaded.items()}
        for m, name in _bar(jobs, progress, f"MDT sweep ({strategy})"):
            by_mdt[m][name] = _sweep_case(problems[name], strategy, params, m)
    else:
        from ems.tuning.nsga import _vehicle_identity

        vname, overrides = _vehicle_identity(vehicle)
        futures = [(m, name, executor.submit(
            _sweep_case_remote, _SweepCase(vname, overrides, loaded[name],
                                           _aux_of(name, vehicle), strategy,
                                           tuple(sorted((params or {}).items())), m)))
                   for m, name in jobs]
        for m, name, future in _bar(futures, progress, f"MDT sweep ({strategy})"):
            by_mdt[m][name] = future.result()
    rows = [by_mdt[m] for m in mdt_values]
    return {"procedure": "mdt", "vehicle": vehicle.name, "strategy": strategy,
            "cycles": list(loaded), "mdts_s": mdt_values, "rows": rows}


def _sweep_case(problem: EnergyProblem, strategy: str, params: dict | None, mdt_s: float
                ) -> dict:
    """One (MDT, cycle) case of :func:`mdt_sweep`."""
    res = run_strategy(problem, strategy, params, mdt_s=mdt_s)
    s = res.summary
    return {
        "soc_deviation_pct": s["soc_deviation_pct"], "fuel_g": s["fuel_g"],
        "engine_starts": s["engine_starts"], "window_violations": s["window_violations"],
        "short_dwells": short_dwells(res, mdt_s) if mdt_s > 0 else 0,
        "j1711_ok": bool(j1711(problem, s)["ok"]),
    }


@dataclass(frozen=True)
class _SweepCase:
    """A picklable (MDT, cycle) case: the vehicle travels by registry name and overrides."""

    vehicle_name: str
    vehicle_overrides: tuple
    cycle: Cycle
    aux_w: float
    strategy: str
    params: tuple
    mdt_s: float


_SWEEP_PROBLEMS: dict = {}
_SWEEP_LOCK = threading.Lock()


def _sweep_case_remote(case: _SweepCase) -> dict:
    """Worker entry point of :func:`mdt_sweep` (the problem is built once per process)."""
    key = (case.vehicle_name, case.vehicle_overrides, case.cycle.name,
           _cycle_key(case.cycle), case.aux_w)
    with _SWEEP_LOCK:
        problem = _SWEEP_PROBLEMS.get(key)
        if problem is None:
            from drivelines.vehicle.vehicle import get_vehicle

            vehicle = get_vehicle(case.vehicle_name, dict(case.vehicle_overrides))
            problem = _SWEEP_PROBLEMS[key] = EnergyProblem(vehicle, case.cycle,
                                                           aux_w=case.aux_w)
    return _sweep_case(problem, case.strategy, dict(case.params) or None, case.mdt_s)


def _cycle_key(cycle: Cycle) -> int:
    return hash((cycle.time_s.tobytes(), cycle.speed_mps.tobytes()))


# --------------------------------------------------------------------------------------------
# the label (Table 5.24)
# --------------------------------------------------------------------------------------------
def bevx_label(vehicle, strategy: str = "recms", *, mdt_s: float = 10.0,
               params: dict | None = None, cycle_dir=None, apu_adjustment: float | None = None,
               tank_step_l: float = 0.1, progress: bool | None = False,
               five: dict | None = None, keep_results: bool = False) -> dict:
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

    check_name(strategy)
    mdt = _check_mdt(mdt_s)
    k = ADJUSTMENT_FACTOR if apu_adjustment is None else float(apu_adjustment)
    if not (math.isfinite(k) and 0 < k <= 1):
        raise ParameterError(f"apu_adjustment must lie in (0, 1], got {k:g}")
    if not (isinstance(tank_step_l, (int, float)) and tank_step_l > 0):
        raise ParameterError(f"tank_step_l must be > 0 L, got {tank_step_l!r}")
    soc_cs = float(vehicle.parameters["soc_cs"])
    cd = label(vehicle, soc_end=soc_cs)
    if five is None:
        five = five_cycle(vehicle, strategy, cycle_dir, mdt, params=params, dp_reference=False,
                          progress=progress, keep_results=keep_results)
    total = five["total"]
    mpg = float(total["mpg"])
    e_range = float(cd["range_mi_adj"])
    apu_mpg = mpg * k
    tank_gal_max = e_range / apu_mpg
    tank_l = math.floor(tank_gal_max * LITRES_PER_GALLON / tank_step_l + 1e-9) * tank_step_l
    tank_gal = tank_l / LITRES_PER_GALLON
    apu_range = tank_gal * apu_mpg
    tank_l_unadj = math.floor(e_range / mpg * LITRES_PER_GALLON / tank_step_l + 1e-9) \
        * tank_step_l
    out = {
        "procedure": "label", "vehicle": vehicle.name, "strategy": five["strategy"],
        "mdt_s": five["mdt_s"],
        "mpge_electric": cd["mpge_combined_adj"],
        "mpge_city_adj": cd["mpge_city_adj"], "mpge_highway_adj": cd["mpge_highway_adj"],
        "mpg_gasoline": mpg,
        "mpg_basis": (f"5-cycle CS sequence (UDDS, HWFET, US06, SC03 A/C on, UDDS; one stitched "
                      f"run from SOC {100 * soc_cs:g} %), {five['strategy']} with MDT "
                      f"{five['mdt_s']:g} s, total miles / total gallons, no further "
                      f"adjustment"),
        "mpg_j1711_ok": bool(total["j1711_ok"]),
        "electric_range_mi": e_range,
        "electric_range_city_mi": cd["range_city_mi_adj"],
        "electric_range_highway_mi": cd["range_highway_mi_adj"],
        "electric_range_basis": (f"combined adjusted (0.7) CD range, full battery "
                                 f"{cd['soc_start']:g} down to SOC {soc_cs:g}"),
        "electric_range_requirement_mi": MIN_ELECTRIC_RANGE_MI,
        "electric_range_ok": bool(e_range >= MIN_ELECTRIC_RANGE_MI),
        "apu_adjustment": k,
        "fuel_tank_l": tank_l, "fuel_tank_gal": tank_gal,
        "fuel_tank_max_l": tank_gal_max * LITRES_PER_GALLON,
        "fuel_tank_l_unadjusted_basis": tank_l_unadj,
        "apu_range_mi": apu_range,
        "apu_range_ok": bool(apu_range <= e_range + 1e-9),
        "total_range_mi": e_range + apu_range,
        "thesis": dict(THESIS_LABEL),
        "cd_label": {key: val for key, val in cd.items() if key != "tests"},
        "five_cycle_total": total,
    }
    if keep_results and "results" in five:
        out["results"] = five["results"]
    return out


# --------------------------------------------------------------------------------------------
# text and figures
# --------------------------------------------------------------------------------------------
def format_report(report: dict) -> str:
    """Plain-text table of a procedure report (``cycles``, ``five-cycle``, ``mdt``, ``label``)."""
    proc = report["procedure"]
    lines = []
    if proc == "cycles":
        lines.append(f"Charge-sustaining tests, {report['vehicle']}, {report['strategy']}, "
                     f"MDT {report['mdt_s']:g} s (from SOC 6.5 %)")
        lines.append(f"  {'cycle':8s} {'aux W':>6s} {'fuel g':>9s} {'mpg':>7s} "
                     f"{'ΔSOC %':>9s} {'starts':>6s} {'viol':>5s} {'NEC/fuel':>9s} J1711")
        for name, s in report["cycles"].items():
            lines.append(f"  {name:8s} {s['aux_w']:6.0f} {s['fuel_g']:9.1f} {s['mpg']:7.1f} "
                         f"{s['soc_deviation_pct']:+9.4f} {s['engine_starts']:6d} "
                         f"{s['window_violations']:5d} {s['j1711']['nec_ratio']:9.2e} "
                         f"{'ok' if s['j1711']['ok'] else 'FAIL'}")
    elif proc == "five-cycle":
        lines.append(f"5-cycle test (Table 5.18) as one stitched run, {report['vehicle']}, "
                     f"{report['strategy']}, MDT {report['mdt_s']:g} s")
        lines.append(f"  {'segment':8s} {'aux W':>6s} {'fuel g':>9s} {'miles':>7s} {'mpg':>7s} "
                     f"{'ΔSOC %':>9s} {'starts':>6s}")
        for s in report["segments"]:
            lines.append(f"  {s['cycle']:8s} {s['aux_w']:6.0f} {s['fuel_g']:9.1f} "
                         f"{s['distance_mi']:7.2f} {s['mpg']:7.1f} {s['soc_deviation_pct']:+9.4f} "
                         f"{s['engine_starts']:6d}")
        t = report["total"]
        lines.append(f"  {'total':8s} {'':6s} {t['fuel_g']:9.1f} {t['distance_mi']:7.2f} "
                     f"{t['mpg']:7.2f} {t['soc_deviation_pct']:+9.4f} {t['engine_starts']:6d}"
                     f"   ({t['fuel_l']:.2f} L; J1711 {'ok' if t['j1711_ok'] else 'FAIL'}, "
                     f"NEC/fuel {t['j1711']['nec_ratio']:.1e})")
        if "dp" in report:
            d = report["dp"]
            lines.append(f"  DP ({d['total']['soc_points']} SOC points): {d['total']['fuel_g']:.1f}"
                         f" g, {d['total']['mpg']:.2f} mpg, ΔSOC "
                         f"{d['total']['soc_deviation_pct']:+.4f} %; {report['strategy']} / DP "
                         f"= {100 * d['mpg_ratio']:.1f} % (SOC-corrected "
                         f"{100 * d['mpg_ratio_corrected']:.1f} %)")
    elif proc == "mdt":
        cycles = report["cycles"]
        lines.append(f"Mean dwell time sweep (Table 5.20), {report['vehicle']}, "
                     f"{report['strategy']}: final SOC deviation [%], fuel [g], starts")
        lines.append("  " + f"{'MDT s':>6s}" + "".join(f" {c:>28s}" for c in cycles))
        for row in report["rows"]:
            cells = "".join(f" {row[c]['soc_deviation_pct']:+9.4f} {row[c]['fuel_g']:8.1f} "
                            f"{row[c]['engine_starts']:4d} r{row[c]['short_dwells']:<3d}"
                            for c in cycles)
            lines.append(f"  {row['mdt_s']:6.0f}{cells}")
        lines.append("  (rN: episodes shorter than the MDT, i.e. safety releases)")
    elif proc == "label":
        r = report
        lines.append(f"BEVx label (Table 5.24), {r['vehicle']}, {r['strategy']} with MDT "
                     f"{r['mdt_s']:g} s")
        lines.append(f"  MPGe electric  {r['mpge_electric']:7.1f}  (city {r['mpge_city_adj']:.1f},"
                     f" highway {r['mpge_highway_adj']:.1f}; thesis 108.0)")
        lines.append(f"  MPG gasoline   {r['mpg_gasoline']:7.2f}  (5-cycle CS; thesis 55.50)")
        lines.append(f"  electric range {r['electric_range_mi']:7.1f} mi (requirement >= "
                     f"{r['electric_range_requirement_mi']:g} mi: "
                     f"{'met' if r['electric_range_ok'] else 'NOT met'}; thesis 80.2)")
        lines.append(f"  fuel tank      {r['fuel_tank_l']:7.1f} L = {r['fuel_tank_gal']:.2f} gal "
                     f"(APU range x{r['apu_adjustment']:g}; on the unadjusted MPG "
                     f"{r['fuel_tank_l_unadjusted_basis']:.1f} L; thesis 5.5 L)")
        lines.append(f"  APU range      {r['apu_range_mi']:7.1f} mi "
                     f"({'<=' if r['apu_range_ok'] else '>'} electric range)")
        lines.append(f"  total range    {r['total_range_mi']:7.1f} mi (thesis 160)")
    else:
        raise ParameterError(f"format_report: unknown procedure '{proc}'")
    return "\n".join(lines)


def plot_report(report: dict, vehicle, path) -> None:
    """PNG of a procedure report made with ``keep_results=True`` (five-cycle and label: SOC,
    engine speed and operating points via :func:`ems.plots.plot_runs`; cycles: SOC and engine
    speed per cycle; mdt: final SOC deviation against MDT)."""
    proc = report["procedure"]
    if proc in ("five-cycle", "label"):
        from ems.plots import plot_runs

        results = report.get("results")
        if not results:
            raise ParameterError("plot_report: the report has no runs (keep_results=True)")
        plot_runs(list(results.values()), vehicle, path)
        return
    try:
        import matplotlib
    except ImportError:
        raise ParameterError("--plot needs matplotlib (the 'plot' extra)") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drivelines.fileio import write_atomic

    if proc == "cycles":
        results = report.get("results")
        if not results:
            raise ParameterError("plot_report: the report has no runs (keep_results=True)")
        n = len(results)
        fig, axes = plt.subplots(2, n, figsize=(3.6 * n, 5.5), squeeze=False)
        for j, (name, r) in enumerate(results.items()):
            s = report["cycles"][name]
            axes[0, j].plot(r.time_s, 100 * r.soc, "g-", lw=1.0)
            axes[0, j].set_title(f"{name}: {s['fuel_g']:.0f} g, ΔSOC "
                                 f"{s['soc_deviation_pct']:+.3f} %", fontsize=9)
            axes[1, j].plot(r.time_s, r.speed_rpm, "b-", lw=0.6)
            axes[1, j].set_xlabel("time [s]")
        axes[0, 0].set_ylabel("SOC [%]")
        axes[1, 0].set_ylabel("engine speed [rpm]")
        fig.suptitle(f"{report['vehicle']}: charge-sustaining tests, {report['strategy']}")
    elif proc == "mdt":
        fig, ax = plt.subplots(figsize=(6.5, 4.2))
        for c in report["cycles"]:
            ax.plot([row["mdt_s"] for row in report["rows"]],
                    [row[c]["soc_deviation_pct"] for row in report["rows"]], "o-", label=c)
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.set_xlabel("mean dwell time [s]")
        ax.set_ylabel("final SOC deviation [%]")
        ax.set_title(f"{report['vehicle']}, {report['strategy']}: Table 5.20")
        ax.legend()
    else:
        raise ParameterError(f"plot_report: unknown procedure '{proc}'")
    fig.tight_layout()
    try:
        write_atomic(path, lambda fh: fig.savefig(fh, format="png", dpi=100), binary=True)
    finally:
        plt.close(fig)
