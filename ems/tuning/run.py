"""The tuning run (thesis §5.3.5 and §5.3.6): NSGA-II on each cycle, one chosen set, re-runs.

Method:

1. for each tuning cycle (UDDS and HWFET by default) separately, NSGA-II (pymoo) with a
   population of 200 over 15 generations minimises two objectives: the fuel [g] and the
   absolute final SOC deviation ``|soc_final - soc_initial|`` [percentage points];
2. every evaluated individual of every generation is kept in an archive;
3. the single parameter set is chosen by the rule of :mod:`ems.tuning.selection`, the same for
   every strategy: the least total fuel over the tuning cycles among the evaluated sets (every
   archived set of every cycle, run on the other cycles too, and the thesis set) that are
   charge sustaining (``|ΔSOC| <= soc_tol_pct``, 0.01 % by default) without SOC-window
   violations on every tuning cycle;
4. every tuning cycle is run again with that set and with the thesis set (and US06, untuned,
   as a check).

Evaluation: :mod:`ems.tuning.evaluation`; checkpoints after every generation:
:mod:`ems.tuning.checkpoint`; settings and their defaults: :class:`ems.tuning.settings.TuneSettings`.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import time
import warnings
from collections.abc import Callable, Mapping
from contextlib import nullcontext
from dataclasses import dataclass
from typing import Any

import numpy as np

from drivelines.errors import ParameterError
from drivelines.statefile import StateLock
from ems.tuning import evaluation
from ems.tuning.archive import Archive
from ems.tuning.checkpoint import load_checkpoint, replay, write_checkpoint
from ems.tuning.evaluation import (
    _PROBLEMS,
    _PROBLEMS_LOCK,
    CycleSpec,
    TuningProblem,
    _Backend,
    executor_slots,
    vehicle_identity,
)
from ems.tuning.result import TuningResult
from ems.tuning.selection import select_parameters
from ems.tuning.settings import TUNABLE, TuneSettings, check_strategy
from ems.tuning.soc_value import dp_soc_value, soc_corrected_fuel


def _cycle_fingerprint(cycle) -> str:
    h = hashlib.sha1()
    for a in (cycle.time_s, cycle.speed_mps, cycle.grade):
        h.update(np.ascontiguousarray(np.asarray(a, float)).tobytes())
    return h.hexdigest()[:16]


def load_cycles(cycles, cycle_dir=None) -> dict:
    """Cycles by name (bundled names, CSV paths or :class:`Cycle` objects), keyed by name."""
    from drivelines.cycles import Cycle, load_cycle

    if isinstance(cycles, (str, Cycle)):
        cycles = (cycles,)
    out = {}
    for c in cycles:
        cyc = c if isinstance(c, Cycle) else load_cycle(c, cycle_dir)
        if cyc.name in out:
            raise ParameterError(f"cycle '{cyc.name}' is given twice")
        out[cyc.name] = cyc
    if not out:
        raise ParameterError("at least one tuning cycle is needed")
    return out


def _progress_bar(progress, total, initial, desc):
    if not progress:
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, initial=initial, desc=desc, unit="gen", leave=False)


@dataclass
class _Run:
    """What a tuning run works on: the checked inputs, the problems, the evaluation runner."""

    strategy: str
    vehicle: Any
    settings: TuneSettings
    record: dict  # the settings as stored in the result and the checkpoint
    names: tuple
    bounds: dict
    cycles: dict  # tuning cycles by name
    extra: dict  # check cycles by name
    problems: dict
    runner: _Backend


def _prepare(vehicle, strategy: str, s: TuneSettings, executor) -> _Run:
    if isinstance(vehicle, str):
        from drivelines.vehicle import get_vehicle

        vehicle = get_vehicle(vehicle)
    if getattr(vehicle, "apu", None) is None:
        raise ParameterError(
            f"vehicle '{getattr(vehicle, 'name', vehicle)}' has no APU; "
            "tuning needs a range extender such as 'bevx'"
        )
    bnds = s.resolved_bounds(strategy)
    tuning_cycles = load_cycles(s.cycles, s.cycle_dir)
    extra = {} if not s.check_cycles else load_cycles(s.check_cycles, s.cycle_dir)
    extra = {k: c for k, c in extra.items() if k not in tuning_cycles}
    vname, overrides = vehicle_identity(vehicle)
    record = {
        "strategy": strategy,
        "vehicle": vname,
        "vehicle_overrides": dict(overrides),
        "cycles": list(tuning_cycles),
        "cycle_fingerprints": {k: _cycle_fingerprint(c) for k, c in tuning_cycles.items()},
        "pop": s.pop,
        "gens": s.gens,
        "seed": s.seed,
        "bounds": {k: list(v) for k, v in bnds.items()},
        "mdt_s": float(s.mdt_s),
        "algorithm": "pymoo NSGA-II (SBX crossover, polynomial mutation, defaults)",
        "objectives": ["fuel_g", "|soc_deviation_pct|"],
        "soc_tol_pct": float(s.soc_tol_pct),
        "kept_from": s.kept_from,
        "check_cycles": list(extra),
        "simulation_backend": s.backend,
    }
    from ems.strategies import EnergyProblem

    problems, specs = {}, {}
    for name, cyc in tuning_cycles.items():
        problems[name] = EnergyProblem(vehicle, cyc)
        key = "|".join([vname, repr(overrides), name, _cycle_fingerprint(cyc), ""])
        specs[name] = CycleSpec(key, vname, overrides, cyc, strategy, float(s.mdt_s), s.backend)
        with _PROBLEMS_LOCK:  # same-process workers (threads, dask in-process) reuse it
            _PROBLEMS.setdefault(key, problems[name])
    chunks = s.chunks
    if chunks is None:
        chunks = max(1, executor_slots(executor) // len(tuning_cycles))
    return _Run(
        strategy,
        vehicle,
        s,
        record,
        TUNABLE[strategy],
        bnds,
        tuning_cycles,
        extra,
        problems,
        _Backend(specs, problems, executor, int(chunks)),
    )


def _algorithms(run: _Run) -> tuple[dict, dict, int]:
    """The NSGA-II algorithm and archive of every cycle, fresh or from the checkpoint, and the
    generations already done."""
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.termination import NoTermination

    s = run.settings
    state = load_checkpoint(s.checkpoint, run.record, s.gens) if s.checkpoint is not None else None
    lower = [run.bounds[n][0] for n in run.names]
    upper = [run.bounds[n][1] for n in run.names]
    algorithms, archives, done = {}, {}, 0
    for c in run.cycles:
        alg = NSGA2(pop_size=s.pop, eliminate_duplicates=True)
        alg.setup(
            TuningProblem(c, run.names, lower, upper),
            termination=NoTermination(),
            seed=s.seed,
            verbose=False,
        )
        algorithms[c] = alg
        archives[c] = Archive.empty(run.names)
    if state is not None:  # the data-only checkpoint replayed (no simulation)
        archives = replay(s.checkpoint, algorithms, state)
        done = int(state["generation"])
    for alg in algorithms.values():
        alg.problem.attach(run.runner)
    return algorithms, archives, done


def _generation(run: _Run, generation: int, algorithms: dict, archives: dict) -> int:
    """Ask every cycle's algorithm, submit all populations, then collect, archive and tell;
    returns the number of evaluations."""
    infills, evaluations = {}, 0
    for c, alg in algorithms.items():
        infills[c] = alg.ask()
        if run.runner.executor is not None and infills[c] is not None and len(infills[c]):
            alg.problem.prefetch(infills[c].get("X"))
    for c, alg in algorithms.items():
        if infills[c] is not None and len(infills[c]):
            alg.evaluator.eval(alg.problem, infills[c], algorithm=alg)
        if alg.problem.last is not None:
            X, res = alg.problem.last
            alg.problem.last = None
            archives[c].add(X, res, generation)
            evaluations += X.shape[0]
        alg.tell(infills=infills[c])
    return evaluations


def _optimise(run: _Run, callback, t_start: float) -> tuple[dict, int, int, float]:
    """The generations still to run: archives, generations resumed from, evaluations, time."""
    s = run.settings
    algorithms, archives, done = _algorithms(run)
    bar = _progress_bar(s.progress, s.gens, done, f"tune {run.strategy}")
    t_opt = time.perf_counter()
    evaluations = 0
    try:
        for generation in range(done + 1, s.gens + 1):
            evaluations += _generation(run, generation, algorithms, archives)
            if s.checkpoint is not None:
                write_checkpoint(
                    s.checkpoint,
                    run.record,
                    generation,
                    algorithms,
                    archives,
                    time.perf_counter() - t_start,
                )
            if bar is not None:
                best = []
                for c, ar in archives.items():
                    ok = np.abs(ar.soc_deviation_pct) <= s.soc_tol_pct
                    best.append(f"{c} {ar.fuel_g[ok].min():.1f} g" if ok.any() else f"{c} -")
                bar.set_postfix_str(", ".join(best))
                bar.update(1)
            if callback is not None:
                callback(generation, {"archives": archives, "algorithms": algorithms})
    finally:
        if bar is not None:
            bar.close()
    return archives, done, evaluations, time.perf_counter() - t_opt


def _rerun(problem, strategy, X, mdt_s, backend, soc_tol_pct, tuned) -> list[dict]:
    """One summary per row of ``X`` (the chosen set, the thesis set) on one cycle."""
    res = evaluation.evaluate_population(problem, strategy, X, mdt_s, backend)
    out = []
    for i in range(np.atleast_2d(X).shape[0]):
        fuel = float(res["fuel_g"][i])
        dev = float(res["soc_deviation_pct"][i])
        r = {
            "fuel_g": fuel,
            "mpg": problem.mpg(fuel),
            "soc_deviation_pct": dev,
            "engine_starts": int(res["engine_starts"][i]),
            "window_violations": int(res["window_violations"][i]),
            "within_tolerance": bool(abs(dev) <= soc_tol_pct),
            "tuned": bool(tuned),
        }
        if problem.trace_note:
            r["trace_note"] = problem.trace_note
        out.append(r)
    return out


#: Sets per batch run when the selection evaluates the candidates on the other cycles.
_SELECTION_BATCH = 500


def _evaluator(run: _Run):
    """``evaluate(cycle, X)`` for the selection: batches of :data:`_SELECTION_BATCH` sets, all
    submitted before any is collected (in flight together on an executor)."""

    def evaluate(cycle: str, X: np.ndarray) -> dict:
        handles = [
            run.runner.submit(cycle, X[i : i + _SELECTION_BATCH])
            for i in range(0, X.shape[0], _SELECTION_BATCH)
        ]
        parts = [run.runner.result(h) for h in handles]
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    return evaluate


def _thesis_set(run: _Run) -> tuple[np.ndarray, bool]:
    """The thesis parameters (registry) as a vector, and whether they lie inside the bounds."""
    from ems.strategies.registry import THESIS_PARAMETERS

    values = THESIS_PARAMETERS[run.strategy]
    x = np.array([values[n] for n in run.names], float)
    inside = all(run.bounds[n][0] <= v <= run.bounds[n][1] for n, v in zip(run.names, x))
    return x, inside


def _select_and_rerun(run: _Run, archives: dict):
    """The selection over all archives, the re-runs of the chosen and the thesis set on every
    cycle (tuning and check cycles), and the notes."""
    s = run.settings
    thesis, inside = _thesis_set(run)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        selection = select_parameters(
            archives,
            s.soc_tol_pct,
            s.kept_from,
            evaluate=_evaluator(run),
            extra={"thesis": thesis} if inside else None,
            soc_value=lambda: {
                c: dp_soc_value(p)["soc_value_g_per_pct"] for c, p in run.problems.items()
            },
        )
    X = np.array([[selection.parameters[n] for n in run.names], thesis])
    results, thesis_results = {}, {}
    problems = dict(run.problems)
    if run.extra:
        from ems.strategies import EnergyProblem

        problems.update({c: EnergyProblem(run.vehicle, cyc) for c, cyc in run.extra.items()})
    for c, problem in problems.items():
        tuned = c in run.cycles
        results[c], thesis_results[c] = _rerun(
            problem, run.strategy, X, s.mdt_s, s.backend, s.soc_tol_pct, tuned
        )
        if tuned:
            b = archives[c].fuel_g[selection.best[c]]
            results[c]["best_fuel_g"] = float(b)
            results[c]["fuel_increase_from_best_pct"] = (
                100.0 * (results[c]["fuel_g"] / b - 1.0) if b > 0 else None
            )
    thesis_entry = {
        "parameters": dict(zip(run.names, map(float, thesis))),
        "inside_bounds": inside,
        "results": thesis_results,
    }
    return selection, results, thesis_entry, _notes(run, selection, results, thesis_entry)


def _notes(run: _Run, selection, results: dict, thesis: dict) -> list:
    s = run.settings
    notes = list(selection.notes)
    for c, r in results.items():
        if r["tuned"] and not r["within_tolerance"]:
            notes.append(
                f"{c}: the chosen set ends {r['soc_deviation_pct']:+.4g} % from the "
                f"initial SOC, outside the {s.soc_tol_pct:g} % tolerance"
            )
    if not thesis["inside_bounds"]:
        notes.append("the thesis set lies outside the search bounds and was not a candidate")
    tr = [thesis["results"][c] for c in run.cycles]
    if all(r["within_tolerance"] and r["window_violations"] == 0 for r in tr):
        tuned_total = sum(results[c]["fuel_g"] for c in run.cycles)
        thesis_total = sum(r["fuel_g"] for r in tr)
        if tuned_total > thesis_total:
            notes.append(
                f"the chosen set burns {tuned_total:.1f} g on the tuning cycles, more than the "
                f"charge-sustaining thesis set ({thesis_total:.1f} g)"
            )
    return notes


def _arguments(vehicle, strategy, settings, overrides: dict):
    """``(vehicle, strategy, settings)`` from today's and the former call forms.

    The former signature was ``tune(strategy_name, vehicle, cycles, ...)``: a first argument
    that names a tunable strategy (no vehicle is called 'recms' or 'ecms') is the strategy,
    ``strategy_name=`` is ``strategy=``, and a third positional argument that is not a
    :class:`TuneSettings` is the cycles.
    """
    if "strategy_name" in overrides:
        if strategy is not None:
            raise ParameterError("tune: give the strategy once (strategy or strategy_name)")
        strategy = overrides.pop("strategy_name")
    if (
        isinstance(vehicle, str)
        and vehicle in TUNABLE
        and not (isinstance(strategy, str) and strategy in TUNABLE)
    ):
        vehicle, strategy = strategy, vehicle
    if settings is not None and not isinstance(settings, TuneSettings):
        if "cycles" in overrides:
            raise ParameterError("tune: cycles given twice (positionally and by keyword)")
        overrides["cycles"], settings = settings, None
    if vehicle is None:
        raise ParameterError("tune: a vehicle is needed (e.g. 'bevx')")
    return vehicle, check_strategy(strategy), TuneSettings.from_overrides(settings, overrides)


def tune(
    vehicle=None,
    strategy: str | None = None,
    settings: TuneSettings | None = None,
    *,
    executor=None,
    callback: Callable[[int, dict], Any] | None = None,
    **overrides: Any,
) -> TuningResult:
    """Tune a strategy's parameters with NSGA-II on each cycle and pick one set (module doc).

    Parameters
    ----------
    vehicle : Vehicle or str
        A vehicle with an APU (``get_vehicle("bevx")``) or its name / vehicle file.
    strategy : {"recms", "ecms"}
    settings : TuneSettings, optional
        Every setting with its default (cycles, pop, gens, bounds, seed, soc_tol_pct, mdt_s,
        check_cycles, kept_from, chunks, cycle_dir, backend, checkpoint, progress).
    executor : concurrent.futures.Executor or dask.distributed.Client, optional
        Evaluate population chunks in parallel (all cycles in flight together).
    callback : callable, optional
        Called as ``callback(generation, state)`` after each generation's checkpoint, with
        ``state`` a dict (``archives``, ``algorithms``); an exception it raises (e.g.
        ``KeyboardInterrupt``) stops the run, the checkpoint being already written.
    **overrides
        Settings by keyword (``pop=50``), applied over ``settings``; an unknown name is a
        ParameterError naming the closest setting. ``tune("recms", vehicle, ...)`` (the
        former argument order) is still accepted.

    Returns
    -------
    TuningResult
    """
    t_start = time.perf_counter()
    vehicle, strategy, s = _arguments(vehicle, strategy, settings, overrides)
    run = _prepare(vehicle, strategy, s, executor)
    lock = StateLock(s.checkpoint, "checkpoint") if s.checkpoint is not None else nullcontext()
    with lock:  # a second run on the same checkpoint is refused
        archives, done, evaluations, optimisation_s = _optimise(run, callback, t_start)
    selection, results, thesis, notes = _select_and_rerun(run, archives)
    for note in notes:
        warnings.warn(note, RuntimeWarning, stacklevel=2)
    return TuningResult(
        strategy=strategy,
        vehicle=run.record["vehicle"],
        parameters=selection.parameters,
        archives=archives,
        selection=selection,
        results=results,
        thesis=thesis,
        settings=run.record,
        runtime_s=time.perf_counter() - t_start,
        optimisation_s=optimisation_s,
        evaluations=evaluations,
        resumed_from=done,
        date=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        notes=notes,
    )


def dp_reference(
    vehicle, cycles=("udds", "hwfet"), soc_points: int | None = None, cycle_dir=None
) -> dict:
    """DP fuel per cycle (the global optimum the tuned strategy is compared with) and its
    marginal fuel per SOC point (:func:`ems.tuning.soc_value.dp_soc_value`)."""
    from ems.strategies import EnergyProblem

    return {
        name: dp_soc_value(EnergyProblem(vehicle, cyc), soc_points)
        for name, cyc in load_cycles(cycles, cycle_dir).items()
    }


def attach_dp(result: TuningResult, dp: Mapping[str, dict]) -> None:
    """Add the DP fuel, the fuel ratios to DP and the SOC-corrected fuel (at the DP's price of
    the final SOC) to ``result.results`` and to the thesis set's results (in place)."""
    thesis = (result.thesis or {}).get("results", {})
    for cycle, ref in dp.items():
        for r in (result.results.get(cycle), thesis.get(cycle)):
            if r is None:
                continue
            r["dp_fuel_g"] = ref["fuel_g"]
            r["fuel_ratio_to_dp"] = r["fuel_g"] / ref["fuel_g"] if ref["fuel_g"] > 0 else None
            if "best_fuel_g" in r:
                r["best_fuel_ratio_to_dp"] = (
                    r["best_fuel_g"] / ref["fuel_g"] if ref["fuel_g"] > 0 else None
                )
            price = ref.get("soc_value_g_per_pct")
            if price is not None:
                r["soc_value_g_per_pct"] = price
                r["soc_corrected_fuel_g"] = soc_corrected_fuel(
                    r["fuel_g"], r["soc_deviation_pct"], price
                )


def attach_dp_at_final_soc(
    result: TuningResult, vehicle, cycles, soc_points: int | None = None, cycle_dir=None
) -> None:
    """Add the DP solved to each run's own final SOC (:func:`ems.dp.reference.dp_at_final_soc`)
    to the chosen and the thesis set's results (in place): ``dp_at_final_soc_g`` and
    ``fuel_ratio_to_dp_at_final_soc``, the comparison at equal final SOC that needs no price."""
    from drivelines.errors import InfeasibleError
    from ems.dp.reference import dp_at_final_soc
    from ems.dp.strategy import THESIS_SOC_POINTS
    from ems.strategies import EnergyProblem

    thesis = (result.thesis or {}).get("results", {})
    for name, cyc in load_cycles(cycles, cycle_dir).items():
        problem = EnergyProblem(vehicle, cyc)
        for r in (result.results.get(name), thesis.get(name)):
            if r is None:
                continue
            soc_final = problem.soc_initial + r["soc_deviation_pct"] / 100.0
            try:
                dp = dp_at_final_soc(problem, soc_final, soc_points or THESIS_SOC_POINTS)
            except InfeasibleError as exc:
                result.notes.append(f"{name}: no DP to the final SOC {soc_final:.6f} ({exc})")
                continue
            r["dp_at_final_soc_g"] = dp["fuel_g"]
            r["dp_at_final_soc"] = dp["soc_final"]
            r["fuel_ratio_to_dp_at_final_soc"] = r["fuel_g"] / dp["fuel_g"]


def attach_dp_references(
    result: TuningResult, vehicle, cycles, soc_points: int | None = None, cycle_dir=None
) -> None:
    """Both DP references (what ``ems tune --dp`` adds): :func:`dp_reference` with
    :func:`attach_dp`, then :func:`attach_dp_at_final_soc`."""
    attach_dp(result, dp_reference(vehicle, cycles, soc_points, cycle_dir))
    attach_dp_at_final_soc(result, vehicle, cycles, soc_points, cycle_dir)


__all__ = [
    "load_cycles",
    "tune",
    "dp_reference",
    "attach_dp",
    "attach_dp_at_final_soc",
    "attach_dp_references",
]
