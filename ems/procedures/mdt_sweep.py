"""The mean-dwell-time sweep (thesis Table 5.20): final SOC deviation, fuel and engine starts
per cycle and minimum engine dwell time, in-process or on an executor."""

from __future__ import annotations

import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from drivelines.cycles import Cycle
from drivelines.errors import ParameterError
from ems.procedures.cs_report import ProcedureReport
from ems.procedures.cs_test import (
    _D,
    CSSettings,
    _aux_of,
    _bar,
    _check_mdt,
    j1711,
    load_cs_cycle,
    short_dwells,
)
from ems.strategies import EnergyProblem, run_strategy

#: Table 5.20: mean dwell times 0-60 s in steps of 10 s.
THESIS_MDTS_S = (0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0)


def mdt_sweep(
    vehicle,
    strategy: str = _D.strategy,
    cycles: Sequence[str] = ("udds", "hwfet"),
    mdts: Sequence[float] = THESIS_MDTS_S,
    *,
    params: Mapping[str, float] | None = _D.params,
    cycle_dir=_D.cycle_dir,
    progress: bool | None = _D.progress,
    executor=None,
) -> dict:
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
    CSSettings(strategy, params=params, cycle_dir=cycle_dir, progress=progress)  # checks them
    if strategy == "dp":
        raise ParameterError(
            "mdt_sweep: the dwell rule applies to the causal strategies "
            "(ecms, recms, rule), not to dp"
        )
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
        problems = {
            name: EnergyProblem(vehicle, cyc, aux_w=_aux_of(name, vehicle))
            for name, cyc in loaded.items()
        }
        for m, name in _bar(jobs, progress, f"MDT sweep ({strategy})"):
            by_mdt[m][name] = _sweep_case(problems[name], strategy, dict(params or {}) or None, m)
    else:
        from ems.tuning.evaluation import vehicle_identity

        vname, overrides = vehicle_identity(vehicle)
        futures = [
            (
                m,
                name,
                executor.submit(
                    _sweep_case_remote,
                    _SweepCase(
                        vname,
                        overrides,
                        loaded[name],
                        _aux_of(name, vehicle),
                        strategy,
                        tuple(sorted((params or {}).items())),
                        m,
                    ),
                ),
            )
            for m, name in jobs
        ]
        for m, name, future in _bar(futures, progress, f"MDT sweep ({strategy})"):
            by_mdt[m][name] = future.result()
    rows = [by_mdt[m] for m in mdt_values]
    return ProcedureReport(
        procedure="mdt",
        vehicle=vehicle.name,
        strategy=strategy,
        cycles=list(loaded),
        mdts_s=mdt_values,
        rows=rows,
    )


def _sweep_case(problem: EnergyProblem, strategy: str, params: dict | None, mdt_s: float) -> dict:
    """One (MDT, cycle) case of :func:`mdt_sweep`."""
    res = run_strategy(problem, strategy, params, mdt_s=mdt_s)
    s = res.summary
    return {
        "soc_deviation_pct": s["soc_deviation_pct"],
        "fuel_g": s["fuel_g"],
        "engine_starts": s["engine_starts"],
        "window_violations": s["window_violations"],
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
    key = (
        case.vehicle_name,
        case.vehicle_overrides,
        case.cycle.name,
        _cycle_key(case.cycle),
        case.aux_w,
    )
    with _SWEEP_LOCK:
        problem = _SWEEP_PROBLEMS.get(key)
        if problem is None:
            from drivelines.vehicle import get_vehicle

            vehicle = get_vehicle(case.vehicle_name, dict(case.vehicle_overrides))
            problem = _SWEEP_PROBLEMS[key] = EnergyProblem(vehicle, case.cycle, aux_w=case.aux_w)
    return _sweep_case(problem, case.strategy, dict(case.params) or None, case.mdt_s)


def _cycle_key(cycle: Cycle) -> int:
    return hash((cycle.time_s.tobytes(), cycle.speed_mps.tobytes()))


__all__ = ["THESIS_MDTS_S", "mdt_sweep"]
