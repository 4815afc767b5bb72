"""Multi-objective tuning of the ECMS / R-ECMS parameters (thesis §5.3.5 and §5.3.6).

Method (as in the thesis):

1. for each tuning cycle (UDDS and HWFET by default) separately, NSGA-II (pymoo) with a
   population of 200 over 15 generations minimises two objectives: the fuel [g] and the
   absolute final SOC deviation ``|soc_final - soc_initial|`` [percentage points];
2. every evaluated individual of every generation is kept in an archive; the archived solutions
   within the charge-sustaining tolerance ``soc_tol_pct`` (0.01 %, i.e. ``|ΔSOC| <= 1e-4`` as a
   fraction) and without SOC-window violations are *kept* (``kept_from="front"`` keeps only the
   archive's non-dominated ones, see :func:`select_parameters` and ``docs/tuning.md``);
3. the single parameter set is the per-parameter **median** of the kept solutions of all
   cycles together (thesis Tables 5.1 and 5.3);
4. every tuning cycle is run again with that set (and US06, untuned, as a check).

A population is evaluated in one vectorised :func:`ems.strategies.loop.simulate` run per cycle (the
strategies take parameter arrays). With an ``executor`` (any :class:`concurrent.futures.Executor`
or a ``dask.distributed.Client``) the population is split into chunks evaluated in parallel and
both cycles are in flight together; each chunk is still one batch run. Members are independent
in the batch loop, so chunking changes no result.

After every generation a checkpoint is written atomically (pickle: the pymoo algorithm of each
cycle, with its random generator, plus the archive); ``tune(..., checkpoint=path)`` resumes from
it when it exists and was written with the same settings (generations may be raised to continue
a finished run).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
import os
import pickle
import threading
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pymoo.core.problem import Problem

from drivelines.errors import ParameterError, suggest
from drivelines.results import jsonable

#: Strategies that can be tuned and their parameter names, in the order of the GA variables.
TUNABLE = {"recms": ("r_chg", "r_dis", "d_ex"), "ecms": ("s_chg", "s_dis")}
#: Default search bounds. They bracket the thesis medians (Tables 5.1 / 5.3: r_chg 1.56,
#: r_dis 5.98, d_ex 0.41; s_chg 0.94, s_dis 5.70) and their box-plot ranges by a wide margin:
#: equivalence factors from "battery almost free" (0.05-0.1) to three times the fuel-to-battery
#: chain efficiency ratio (10-15); the deceleration expectation from 5 % to 150 % of the
#: drive-off acceleration.
DEFAULT_BOUNDS = {
    "recms": {"r_chg": (0.1, 10.0), "r_dis": (0.1, 15.0), "d_ex": (0.05, 1.5)},
    "ecms": {"s_chg": (0.05, 10.0), "s_dis": (0.1, 15.0)},
}
#: Cycles run again with the chosen set without having been tuned on.
DEFAULT_CHECK_CYCLES = ("us06",)
CHECKPOINT_FORMAT = "ems-tuning-checkpoint"
CHECKPOINT_VERSION = 1


# =============================================================================================
# Evaluation of a population (in-process or on an executor)
# =============================================================================================
@dataclass(frozen=True)
class CycleSpec:
    """Everything a worker needs to evaluate parameter sets on one cycle (picklable).

    The vehicle travels by registry name and overridden parameters (the compiled vehicle holds
    generated functions that do not pickle); workers rebuild and cache the problem.
    """

    key: str
    vehicle_name: str
    vehicle_overrides: tuple
    cycle: object
    strategy: str
    mdt_s: float
    backend: str = "auto"


_PROBLEMS: dict[str, object] = {}
_PROBLEMS_LOCK = threading.Lock()


def _problem_for(spec: CycleSpec):
    """The :class:`EnergyProblem` of a spec, built once per process (thread-safe)."""
    problem = _PROBLEMS.get(spec.key)
    if problem is not None:
        return problem
    with _PROBLEMS_LOCK:
        problem = _PROBLEMS.get(spec.key)
        if problem is None:
            from drivelines.vehicle.vehicle import get_vehicle
            from ems.strategies.problem import EnergyProblem

            vehicle = get_vehicle(spec.vehicle_name, dict(spec.vehicle_overrides))
            problem = EnergyProblem(vehicle, spec.cycle)
            _PROBLEMS[spec.key] = problem
    return problem


def make_batch_strategy(strategy: str, X: np.ndarray):
    """The strategy object carrying one parameter set per row of ``X`` (batch evaluation)."""
    X = np.atleast_2d(np.asarray(X, float))
    names = TUNABLE[strategy]
    params = {n: X[:, i].copy() for i, n in enumerate(names)}
    if strategy == "recms":
        from ems.strategies.recms import RECMS

        return RECMS(**params)
    from ems.strategies.ecms import ECMS

    return ECMS(**params)


def evaluate_population(problem, strategy: str, X: np.ndarray, mdt_s: float = 0.0,
                        backend: str = "auto") -> dict:
    """Run every row of ``X`` in one vectorised batch simulation.

    ``backend`` is passed to :func:`ems.strategies.loop.simulate` (``auto``: the compiled loop when
    numba is available, which gives the numpy reference loop's results).

    Returns
    -------
    dict of ndarray
        ``fuel_g``, ``soc_deviation_pct`` (signed, percentage points), ``engine_starts``,
        ``window_violations`` — one value per row.
    """
    from ems.strategies.loop import simulate

    X = np.atleast_2d(np.asarray(X, float))
    res = simulate(problem, make_batch_strategy(strategy, X), batch=X.shape[0], mdt_s=mdt_s,
                   keep_series=False, backend=backend)
    return {"fuel_g": np.asarray(res.fuel_g, float),
            "soc_deviation_pct": np.asarray(res.soc_deviation_pct, float),
            "engine_starts": np.asarray(res.engine_starts, np.int64),
            "window_violations": np.asarray(res.window_violations, np.int64)}


def evaluate_chunk(spec: CycleSpec, X: np.ndarray) -> dict:
    """Worker entry point: :func:`evaluate_population` on the spec's (cached) problem."""
    return evaluate_population(_problem_for(spec), spec.strategy, X, spec.mdt_s, spec.backend)


def executor_slots(executor) -> int:
    """How many tasks an executor runs at once (dask: total threads of its workers)."""
    if executor is None:
        return 1
    nthreads = getattr(executor, "nthreads", None)      # dask.distributed.Client
    if callable(nthreads):
        try:
            return max(1, int(sum(nthreads().values())))
        except Exception:   # noqa: BLE001 - a client without workers yet
            return 1
    n = getattr(executor, "_max_workers", None)         # concurrent.futures pools
    return max(1, int(n)) if n else max(1, os.cpu_count() or 1)


def _merge(parts: list[dict]) -> dict:
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


class _Backend:
    """Submits population evaluations in-process or to an executor, chunked."""

    def __init__(self, specs: dict[str, CycleSpec], problems: dict, executor, chunks: int):
        self.specs, self.problems, self.executor, self.chunks = specs, problems, executor, chunks

    def submit(self, cycle: str, X: np.ndarray):
        X = np.asarray(X, float)
        if self.executor is None:
            return ("local", cycle, X)
        n = min(self.chunks, X.shape[0])
        pieces = np.array_split(np.arange(X.shape[0]), n)
        return ("remote", [self.executor.submit(evaluate_chunk, self.specs[cycle], X[idx])
                           for idx in pieces if idx.size])

    def result(self, handle) -> dict:
        if handle[0] == "local":
            _, cycle, X = handle
            spec = self.specs[cycle]
            return evaluate_population(self.problems[cycle], spec.strategy, X, spec.mdt_s,
                                       spec.backend)
        return _merge([f.result() for f in handle[1]])


class TuningProblem(Problem):
    """pymoo problem: the two objectives of a whole population in one batch run.

    ``_evaluate`` runs (or collects, when :meth:`prefetch` already submitted the same population
    to an executor) one vectorised simulation and keeps the per-member extras for the archive.
    """

    def __init__(self, cycle: str, names, lower, upper):
        super().__init__(n_var=len(names), n_obj=2, xl=np.asarray(lower, float),
                         xu=np.asarray(upper, float), vtype=float)
        self.cycle = cycle
        self.names = tuple(names)
        self.backend = None
        self._pending = None
        self.last = None

    def attach(self, backend) -> None:
        self.backend, self._pending, self.last = backend, None, None

    def prefetch(self, X) -> None:
        X = np.array(X, float)
        self._pending = (X, self.backend.submit(self.cycle, X))

    def _evaluate(self, X, out, *args, **kwargs):
        pending, self._pending = self._pending, None
        if pending is not None and pending[0].shape == X.shape and np.array_equal(pending[0], X):
            res = self.backend.result(pending[1])
        else:
            res = self.backend.result(self.backend.submit(self.cycle, X))
        out["F"] = np.column_stack([res["fuel_g"], np.abs(res["soc_deviation_pct"])])
        self.last = (np.array(X, float), res)

    def __getstate__(self):
        state = self.__dict__.copy()
        state.update(backend=None, _pending=None, last=None)
        return state


# =============================================================================================
# Archive and selection
# =============================================================================================
@dataclass
class Archive:
    """Every individual evaluated on one cycle (all generations)."""

    names: tuple
    X: np.ndarray
    fuel_g: np.ndarray
    soc_deviation_pct: np.ndarray
    engine_starts: np.ndarray
    window_violations: np.ndarray
    generation: np.ndarray

    @classmethod
    def empty(cls, names) -> Archive:
        return cls(tuple(names), np.empty((0, len(names))), np.empty(0), np.empty(0),
                   np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0, np.int64))

    def add(self, X, res: dict, generation: int) -> None:
        X = np.atleast_2d(np.asarray(X, float))
        self.X = np.vstack([self.X, X])
        self.fuel_g = np.concatenate([self.fuel_g, res["fuel_g"]])
        self.soc_deviation_pct = np.concatenate([self.soc_deviation_pct,
                                                 res["soc_deviation_pct"]])
        self.engine_starts = np.concatenate([self.engine_starts, res["engine_starts"]])
        self.window_violations = np.concatenate([self.window_violations,
                                                 res["window_violations"]])
        self.generation = np.concatenate([self.generation,
                                          np.full(X.shape[0], generation, np.int64)])

    def __len__(self) -> int:
        return self.fuel_g.size

    @property
    def objectives(self) -> np.ndarray:
        return np.column_stack([self.fuel_g, np.abs(self.soc_deviation_pct)])

    def front(self) -> np.ndarray:
        """Boolean mask of the non-dominated individuals (fuel, |ΔSOC|), duplicates kept."""
        return pareto_mask(self.objectives)

    def as_arrays(self) -> dict:
        return {"names": list(self.names), "X": self.X, "fuel_g": self.fuel_g,
                "soc_deviation_pct": self.soc_deviation_pct,
                "engine_starts": self.engine_starts,
                "window_violations": self.window_violations, "generation": self.generation}

    @classmethod
    def from_arrays(cls, d: dict) -> Archive:
        return cls(tuple(d["names"]), np.asarray(d["X"], float), np.asarray(d["fuel_g"], float),
                   np.asarray(d["soc_deviation_pct"], float),
                   np.asarray(d["engine_starts"], np.int64),
                   np.asarray(d["window_violations"], np.int64),
                   np.asarray(d["generation"], np.int64))


def pareto_mask(F: np.ndarray) -> np.ndarray:
    """Non-dominated rows of an objective matrix (minimisation); equal rows are all kept."""
    F = np.asarray(F, float)
    n = F.shape[0]
    mask = np.ones(n, bool)
    order = np.lexsort(F.T[::-1])         # by first objective, then the second ...
    Fs = F[order]
    for start in range(0, n, 512):        # blocks keep memory at 512 x n
        block = Fs[start:start + 512]
        le = np.all(Fs[None, :, :] <= block[:, None, :], axis=2)
        lt = np.any(Fs[None, :, :] < block[:, None, :], axis=2)
        mask[order[start:start + 512]] = ~np.any(le & lt, axis=1)
    return mask


def box_statistics(values: np.ndarray) -> dict:
    """The box-plot figures of thesis Tables 5.1 / 5.3 for one parameter."""
    v = np.sort(np.asarray(values, float))
    if v.size == 0:
        return {"n": 0}
    q1, med, q3 = (float(x) for x in np.percentile(v, [25, 50, 75]))
    iqr = q3 - q1
    upper = v[v <= q3 + 1.5 * iqr]
    lower = v[v >= q1 - 1.5 * iqr]
    return {"n": int(v.size), "median": med, "q75": q3, "q25": q1,
            "upper_adjacent": float(upper.max()), "lower_adjacent": float(lower.min()),
            "min": float(v[0]), "max": float(v[-1])}


@dataclass
class Selection:
    """Outcome of the selection rule over the archives of all cycles."""

    parameters: dict
    kept: dict            # cycle -> indices into the archive
    fallback: dict        # cycle -> bool
    best: dict            # cycle -> index of the lowest-fuel kept solution
    statistics: dict      # parameter -> box statistics
    notes: list


def select_parameters(archives: dict[str, Archive], soc_tol_pct: float = 0.01,
                      kept_from: str = "all", fallback_count: int = 5) -> Selection:
    """Apply the thesis selection rule.

    Parameters
    ----------
    archives : dict of Archive
        One archive per tuning cycle.
    soc_tol_pct : float
        Charge-sustaining tolerance on ``|ΔSOC|`` [percentage points].
    kept_from : {"all", "front"}
        ``all`` (default): every archived solution within the tolerance; ``front``: only the
        archive's non-dominated solutions within it (closer to the thesis' filtered Pareto
        fronts, but on this model the front inside 0.01 % holds one or two points sitting at
        the edge where the SOC collapses, and their median does not sustain the charge; see
        ``docs/tuning.md``). Solutions with SOC-window violations are never kept.
    fallback_count : int
        When a cycle keeps nothing: its ``fallback_count`` front solutions closest to the
        tolerance are used instead, and a note says so.

    Returns
    -------
    Selection
    """
    if kept_from not in ("front", "all"):
        raise ParameterError(f"kept_from must be 'front' or 'all', got {kept_from!r}")
    kept, fallback, best, notes = {}, {}, {}, []
    names = None
    for cycle, ar in archives.items():
        names = ar.names if names is None else names
        if ar.names != names:
            raise ParameterError(f"archive of '{cycle}' has parameters {ar.names}, "
                                 f"expected {names}")
        if len(ar) == 0:
            raise ParameterError(f"archive of '{cycle}' is empty")
        clean = ar.window_violations == 0
        front = np.zeros(len(ar), bool)           # the front of the clean solutions
        if clean.any():
            front[np.flatnonzero(clean)[pareto_mask(ar.objectives[clean])]] = True
        pool = front if kept_from == "front" else clean
        within = np.abs(ar.soc_deviation_pct) <= soc_tol_pct
        idx = np.flatnonzero(pool & within)
        fallback[cycle] = idx.size == 0
        if idx.size == 0:
            cand = np.flatnonzero(front)
            if cand.size == 0:
                cand = np.arange(len(ar))
            cand = cand[np.argsort(np.abs(ar.soc_deviation_pct[cand]), kind="stable")]
            idx = np.sort(cand[:fallback_count])
            worst = float(np.max(np.abs(ar.soc_deviation_pct[idx])))
            note = (f"{cycle}: no solution within |ΔSOC| <= {soc_tol_pct:g} %; falling back to "
                    f"the {idx.size} front solutions closest to it (|ΔSOC| up to {worst:.4g} %)")
            notes.append(note)
            warnings.warn(note, RuntimeWarning, stacklevel=2)
        kept[cycle] = idx
        best[cycle] = int(idx[np.lexsort((np.abs(ar.soc_deviation_pct[idx]),
                                          ar.fuel_g[idx]))[0]])
    pooled = np.vstack([archives[c].X[kept[c]] for c in archives])
    stats = {n: box_statistics(pooled[:, i]) for i, n in enumerate(names)}
    params = {n: stats[n]["median"] for n in names}
    return Selection(params, kept, fallback, best, stats, notes)


# =============================================================================================
# Result
# =============================================================================================
@dataclass
class TuningResult:
    """Outcome of :func:`tune`.

    Attributes
    ----------
    strategy : str
    vehicle : str
    parameters : dict
        The chosen single parameter set (median of the kept solutions).
    archives : dict of Archive
        Every evaluated individual per tuning cycle.
    selection : Selection
    results : dict
        Cycle -> summary of the re-run with the chosen set (tuning cycles and check cycles).
    settings : dict
    runtime_s : float
        Wall time of the whole call (optimisation, selection and re-runs).
    optimisation_s : float
        Wall time of the GA generations run in this call.
    evaluations : int
    resumed_from : int
        Generations already done in the checkpoint this run resumed from (0: fresh run).
    """

    strategy: str
    vehicle: str
    parameters: dict
    archives: dict
    selection: Selection
    results: dict
    settings: dict
    runtime_s: float
    optimisation_s: float
    evaluations: int
    resumed_from: int = 0
    date: str = ""
    notes: list = field(default_factory=list)

    def cycle_summary(self, cycle: str, front_points: bool = True,
                      kept_solutions: bool = False) -> dict:
        ar = self.archives[cycle]
        sel = self.selection
        front = ar.front()
        kept = sel.kept[cycle]
        b = sel.best[cycle]
        out = {
            "evaluations": len(ar),
            "front_size": int(front.sum()),
            "within_tolerance": int(np.sum(np.abs(ar.soc_deviation_pct)
                                           <= self.settings["soc_tol_pct"])),
            "kept": int(kept.size),
            "fallback": bool(sel.fallback[cycle]),
            "best": {"parameters": dict(zip(ar.names, map(float, ar.X[b]))),
                     "fuel_g": float(ar.fuel_g[b]),
                     "soc_deviation_pct": float(ar.soc_deviation_pct[b]),
                     "engine_starts": int(ar.engine_starts[b])},
        }
        if kept_solutions:
            out["kept_solutions"] = [
                dict(zip(ar.names, map(float, ar.X[i])), fuel_g=float(ar.fuel_g[i]),
                     soc_deviation_pct=float(ar.soc_deviation_pct[i])) for i in kept]
        if front_points:
            fi = np.flatnonzero(front)
            fi = fi[np.argsort(ar.fuel_g[fi], kind="stable")]
            out["front"] = [dict(zip(ar.names, map(float, ar.X[i])), fuel_g=float(ar.fuel_g[i]),
                                 soc_deviation_pct=float(ar.soc_deviation_pct[i]))
                            for i in fi]
        return out

    def to_dict(self, front_points: bool = True, kept_solutions: bool = False) -> dict:
        """JSON-ready summary.

        Parameters
        ----------
        front_points : bool
            Include every point of each cycle's Pareto front (parameters, fuel, ΔSOC).
        kept_solutions : bool
            Include every kept solution (with ``kept_from="all"``: about half the archive).
        """
        return {
            "strategy": self.strategy,
            "vehicle": self.vehicle,
            "parameters": dict(self.parameters),
            "selection": {
                "rule": "per-parameter median of the kept solutions of all tuning cycles",
                "kept_from": self.settings["kept_from"],
                "soc_tol_pct": self.settings["soc_tol_pct"],
                "kept_counts": {c: int(k.size) for c, k in self.selection.kept.items()},
                "fallback": dict(self.selection.fallback),
                "statistics": self.selection.statistics,
            },
            "cycles": {c: self.cycle_summary(c, front_points, kept_solutions)
                       for c in self.archives},
            "results": self.results,
            "settings": self.settings,
            "runtime_s": self.runtime_s,
            "optimisation_s": self.optimisation_s,
            "evaluations": self.evaluations,
            "evaluations_per_s": (self.evaluations / self.optimisation_s
                                  if self.optimisation_s > 0 else None),
            "resumed_from_generation": self.resumed_from,
            "date": self.date,
            "notes": list(self.notes),
        }

    def parameters_entry(self) -> dict:
        """The entry of this strategy in ``tuned_parameters.json``."""
        d = self.to_dict(front_points=False)
        return {"parameters": d["parameters"], "date": d["date"], "vehicle": d["vehicle"],
                "settings": d["settings"], "selection": d["selection"],
                "per_cycle_best": {c: v["best"] for c, v in d["cycles"].items()},
                "tuning": {c: {k: v[k] for k in ("evaluations", "front_size",
                                                 "within_tolerance", "kept", "fallback")}
                           for c, v in d["cycles"].items()},
                "results": d["results"], "runtime_s": d["runtime_s"],
                "evaluations": d["evaluations"], "notes": d["notes"]}

    def save_parameters(self, path, extra: dict | None = None) -> Path:
        """Write (or update this strategy's entry of) a ``tuned_parameters.json`` file.

        The format read by :func:`ems.strategies.registry.default_parameters`:
        ``{"recms": {"parameters": {...}, ...}, "ecms": {...}}``; other strategies' entries in
        an existing file are kept. Written atomically.
        """
        path = Path(path)
        data = {}
        if path.exists():
            try:
                data = json.loads(path.read_text())
            except ValueError as exc:
                raise ParameterError(f"{path}: existing file is not JSON ({exc})") from None
            if not isinstance(data, dict):
                raise ParameterError(f"{path}: existing file is not a JSON object")
        entry = self.parameters_entry()
        if extra:
            entry.update(extra)
        data[self.strategy] = entry
        text = json.dumps(jsonable(data), indent=2, sort_keys=False) + "\n"
        _write_atomic(path, text.encode())
        return path


def _write_atomic(path: Path, data: bytes) -> None:
    from drivelines.fileio import write_atomic

    write_atomic(path, lambda fh: fh.write(data), binary=True)


# =============================================================================================
# Tuning
# =============================================================================================
def _resolve_bounds(strategy: str, bounds) -> dict:
    names = TUNABLE[strategy]
    out = dict(DEFAULT_BOUNDS[strategy])
    for key, value in (bounds or {}).items():
        if key not in names:
            raise ParameterError(f"bounds: '{strategy}' has no parameter '{key}' "
                                 f"({suggest(key, names)})")
        try:
            lo, hi = (float(v) for v in value)
        except (TypeError, ValueError):
            raise ParameterError(f"bounds: '{key}' must be a pair (low, high), got "
                                 f"{value!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
            raise ParameterError(f"bounds: '{key}' needs 0 <= low < high, got ({lo:g}, {hi:g})")
        out[key] = (lo, hi)
    return {n: out[n] for n in names}


def _cycle_fingerprint(cycle) -> str:
    h = hashlib.sha1()
    for a in (cycle.time_s, cycle.speed_mps, cycle.grade):
        h.update(np.ascontiguousarray(np.asarray(a, float)).tobytes())
    return h.hexdigest()[:16]


def load_cycles(cycles, cycle_dir=None) -> dict:
    """Cycles by name (bundled names, CSV paths or :class:`Cycle` objects), keyed by name."""
    from drivelines.cycles.cycles import Cycle, load_cycle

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


def _vehicle_identity(vehicle) -> tuple[str, tuple]:
    overrides = tuple(sorted((k, float(vehicle.parameters[k])) for k in vehicle.overridden))
    # the source (bundled name or vehicle file path) rebuilds the vehicle in a worker
    return getattr(vehicle, "source", "") or vehicle.name, overrides


def _progress_bar(progress, total, initial, desc):
    if not progress:
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, initial=initial, desc=desc, unit="gen", leave=False)


def check_request(strategy_name, pop, gens) -> None:
    """Validate the strategy name, population size (>= 4) and generations (>= 1)."""
    if strategy_name not in TUNABLE:
        raise ParameterError(f"cannot tune strategy '{strategy_name}' "
                             f"({suggest(str(strategy_name), TUNABLE)})")
    for label, value, low in (("pop", pop, 4), ("gens", gens, 1)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            raise ParameterError(f"{label} must be an integer >= {low}, got {value!r}")


def tune(strategy_name: str, vehicle, cycles=("udds", "hwfet"), pop: int = 200, gens: int = 15,
         bounds: dict | None = None, seed: int = 0, executor=None, checkpoint=None,
         progress: bool = True, soc_tol_pct: float = 0.01, mdt_s: float = 0.0, *,
         check_cycles=DEFAULT_CHECK_CYCLES, kept_from: str = "all", chunks: int | None = None,
         callback=None, cycle_dir=None, backend: str = "auto") -> TuningResult:
    """Tune a strategy's parameters with NSGA-II on each cycle and pick one set (module doc).

    Parameters
    ----------
    strategy_name : {"recms", "ecms"}
    vehicle : Vehicle or str
        The BEVx (``get_vehicle("bevx")``) or its registry name.
    cycles : sequence of str or Cycle
        Tuning cycles (default UDDS and HWFET), each optimised separately.
    pop, gens : int
        NSGA-II population size and number of generations (the initial population is
        generation 1; ``pop * gens`` evaluations per cycle). Thesis: 200 and 15.
    bounds : dict, optional
        ``{name: (low, high)}`` overriding :data:`DEFAULT_BOUNDS`.
    seed : int
        Seed of the GA's random generator (one per cycle, the same seed each).
    executor : concurrent.futures.Executor or dask.distributed.Client, optional
        Evaluate population chunks in parallel (both cycles in flight together).
    checkpoint : path, optional
        Checkpoint file written after every generation; resumed from when it exists.
    progress : bool
        Show a progress bar over generations.
    soc_tol_pct : float
        Charge-sustaining tolerance on ``|ΔSOC|`` in percentage points (0.01 = 1e-4 as a
        fraction).
    mdt_s : float
        Minimum engine dwell time used in every evaluation [s].
    check_cycles : sequence
        Extra cycles run with the chosen set but not tuned on (default US06).
    kept_from : {"all", "front"}
        Which archived solutions within the tolerance are kept (:func:`select_parameters`).
    chunks : int, optional
        Chunks per cycle and generation with an executor (default: the executor's slots
        divided among the cycles, at least 1).
    callback : callable, optional
        Called as ``callback(generation, state)`` after each generation's checkpoint, with
        ``state`` a dict (``archives``, ``algorithms``); an exception it raises (e.g.
        ``KeyboardInterrupt``) stops the run, the checkpoint being already written.
    cycle_dir : path, optional
        Directory of user cycle CSV files.
    backend : {"auto", "numba", "numpy"}
        Simulation loop (:func:`ems.strategies.loop.simulate`); both give the same results.

    Returns
    -------
    TuningResult
    """
    t_start = time.perf_counter()
    check_request(strategy_name, pop, gens)
    pop, gens = int(pop), int(gens)
    if not (isinstance(soc_tol_pct, (int, float)) and math.isfinite(soc_tol_pct)
            and soc_tol_pct > 0):
        raise ParameterError(f"soc_tol_pct must be > 0, got {soc_tol_pct!r}")
    if not (math.isfinite(mdt_s) and mdt_s >= 0):
        raise ParameterError(f"mdt_s must be >= 0 s, got {mdt_s!r}")
    if chunks is not None and (int(chunks) != chunks or chunks < 1):
        raise ParameterError(f"chunks must be an integer >= 1, got {chunks!r}")
    if kept_from not in ("front", "all"):
        raise ParameterError(f"kept_from must be 'front' or 'all', got {kept_from!r}")
    if backend not in ("auto", "numba", "numpy"):
        raise ParameterError(f"backend must be auto, numba or numpy, got {backend!r}")
    seed = int(seed)
    if isinstance(vehicle, str):
        from drivelines.vehicle.vehicle import get_vehicle

        vehicle = get_vehicle(vehicle)
    if getattr(vehicle, "apu", None) is None:
        raise ParameterError(f"vehicle '{getattr(vehicle, 'name', vehicle)}' has no APU; "
                             "tuning needs a range extender such as 'bevx'")
    bnds = _resolve_bounds(strategy_name, bounds)
    names = TUNABLE[strategy_name]
    tuning_cycles = load_cycles(cycles, cycle_dir)
    extra = {} if not check_cycles else load_cycles(check_cycles, cycle_dir)
    extra = {k: c for k, c in extra.items() if k not in tuning_cycles}

    from ems.strategies.problem import EnergyProblem

    vname, overrides = _vehicle_identity(vehicle)
    settings = {
        "strategy": strategy_name, "vehicle": vname, "vehicle_overrides": dict(overrides),
        "cycles": list(tuning_cycles),
        "cycle_fingerprints": {k: _cycle_fingerprint(c) for k, c in tuning_cycles.items()},
        "pop": pop, "gens": gens, "seed": seed,
        "bounds": {k: list(v) for k, v in bnds.items()}, "mdt_s": float(mdt_s),
        "algorithm": "pymoo NSGA-II (SBX crossover, polynomial mutation, defaults)",
        "objectives": ["fuel_g", "|soc_deviation_pct|"],
        "soc_tol_pct": float(soc_tol_pct), "kept_from": kept_from,
        "check_cycles": list(extra), "simulation_backend": backend,
    }
    problems, specs = {}, {}
    for name, cyc in tuning_cycles.items():
        problems[name] = EnergyProblem(vehicle, cyc)
        key = "|".join([vname, repr(overrides), name, _cycle_fingerprint(cyc), ""])
        specs[name] = CycleSpec(key, vname, overrides, cyc, strategy_name, float(mdt_s),
                                backend)
        with _PROBLEMS_LOCK:        # same-process workers (threads, dask in-process) reuse it
            _PROBLEMS.setdefault(key, problems[name])
    if chunks is None:
        chunks = max(1, executor_slots(executor) // len(tuning_cycles))
    runner = _Backend(specs, problems, executor, int(chunks))

    # --- the algorithms: fresh or from the checkpoint -----------------------------------
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.termination import NoTermination

    lower = [bnds[n][0] for n in names]
    upper = [bnds[n][1] for n in names]
    done = 0
    state = _load_checkpoint(checkpoint, settings, gens) if checkpoint is not None else None
    if state is not None:
        algorithms = {c: pickle.loads(state["cycles"][c]["algorithm"]) for c in tuning_cycles}
        archives = {c: Archive.from_arrays(state["cycles"][c]["archive"])
                    for c in tuning_cycles}
        done = int(state["generation"])
    else:
        algorithms, archives = {}, {}
        for c in tuning_cycles:
            alg = NSGA2(pop_size=pop, eliminate_duplicates=True)
            alg.setup(TuningProblem(c, names, lower, upper), termination=NoTermination(),
                      seed=seed, verbose=False)
            algorithms[c] = alg
            archives[c] = Archive.empty(names)
    for alg in algorithms.values():
        alg.problem.attach(runner)

    bar = _progress_bar(progress, gens, done, f"tune {strategy_name}")
    t_opt = time.perf_counter()
    evaluations = 0
    try:
        for generation in range(done + 1, gens + 1):
            infills = {}
            for c, alg in algorithms.items():            # ask every cycle, submit all
                infills[c] = alg.ask()
                if executor is not None and infills[c] is not None and len(infills[c]):
                    alg.problem.prefetch(infills[c].get("X"))
            for c, alg in algorithms.items():            # collect, evaluate, tell
                if infills[c] is not None and len(infills[c]):
                    alg.evaluator.eval(alg.problem, infills[c], algorithm=alg)
                if alg.problem.last is not None:
                    X, res = alg.problem.last
                    alg.problem.last = None
                    archives[c].add(X, res, generation)
                    evaluations += X.shape[0]
                alg.tell(infills=infills[c])
            if checkpoint is not None:
                _write_checkpoint(checkpoint, settings, generation, algorithms, archives,
                                  time.perf_counter() - t_start)
            if bar is not None:
                best = []
                for c, ar in archives.items():
                    ok = np.abs(ar.soc_deviation_pct) <= soc_tol_pct
                    best.append(f"{c} {ar.fuel_g[ok].min():.1f} g" if ok.any() else f"{c} -")
                bar.set_postfix_str(", ".join(best))
                bar.update(1)
            if callback is not None:
                callback(generation, {"archives": archives, "algorithms": algorithms})
    finally:
        if bar is not None:
            bar.close()
    optimisation_s = time.perf_counter() - t_opt

    # --- selection and the re-runs --------------------------------------------------------
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        selection = select_parameters(archives, soc_tol_pct, kept_from)
    results = {}
    chosen = np.array([[selection.parameters[n] for n in names]])
    for c in tuning_cycles:
        results[c] = _rerun(problems[c], strategy_name, chosen, mdt_s, backend, soc_tol_pct,
                            tuned=True, best_fuel=float(archives[c].fuel_g[selection.best[c]]))
    for c, cyc in extra.items():
        results[c] = _rerun(EnergyProblem(vehicle, cyc), strategy_name, chosen, mdt_s, backend,
                            soc_tol_pct, tuned=False)
    notes = list(selection.notes)
    for c, r in results.items():
        if r["tuned"] and not r["within_tolerance"]:
            notes.append(f"{c}: the chosen set ends {r['soc_deviation_pct']:+.4g} % from the "
                         f"initial SOC, outside the {soc_tol_pct:g} % tolerance")
    for note in notes:
        warnings.warn(note, RuntimeWarning, stacklevel=2)
    return TuningResult(
        strategy=strategy_name, vehicle=vname, parameters=selection.parameters,
        archives=archives, selection=selection, results=results, settings=settings,
        runtime_s=time.perf_counter() - t_start, optimisation_s=optimisation_s,
        evaluations=evaluations, resumed_from=done,
        date=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"), notes=notes)


def _rerun(problem, strategy, chosen, mdt_s, backend, soc_tol_pct, tuned, best_fuel=None
           ) -> dict:
    res = evaluate_population(problem, strategy, chosen, mdt_s, backend)
    fuel = float(res["fuel_g"][0])
    dev = float(res["soc_deviation_pct"][0])
    out = {"fuel_g": fuel, "mpg": problem.mpg(fuel), "soc_deviation_pct": dev,
           "engine_starts": int(res["engine_starts"][0]),
           "window_violations": int(res["window_violations"][0]),
           "within_tolerance": bool(abs(dev) <= soc_tol_pct), "tuned": bool(tuned)}
    if best_fuel is not None:
        out["best_fuel_g"] = best_fuel
        out["fuel_increase_from_best_pct"] = (100.0 * (fuel / best_fuel - 1.0)
                                              if best_fuel > 0 else None)
    if problem.trace_note:
        out["trace_note"] = problem.trace_note
    return out


# =============================================================================================
# Checkpoints
# =============================================================================================
def _write_checkpoint(path, settings, generation, algorithms, archives, elapsed) -> None:
    state = {
        "format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "settings": settings,
        "generation": int(generation), "elapsed_s": float(elapsed),
        "cycles": {c: {"algorithm": pickle.dumps(algorithms[c], protocol=4),
                       "archive": archives[c].as_arrays()} for c in algorithms},
    }
    _write_atomic(Path(path), pickle.dumps(state, protocol=4))


#: Settings that may differ on resume: more generations, and what only the selection or the
#: reporting uses (the simulation backends give the same results).
_RESUMABLE = ("gens", "soc_tol_pct", "kept_from", "check_cycles", "simulation_backend")


def _load_checkpoint(path, settings: dict, gens: int):
    """The checkpoint state when ``path`` exists and matches ``settings``; else None."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        with path.open("rb") as fh:
            state = pickle.load(fh)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is the same error
        raise ParameterError(f"checkpoint '{path}': not readable ({exc})") from None
    if not (isinstance(state, dict) and state.get("format") == CHECKPOINT_FORMAT):
        raise ParameterError(f"checkpoint '{path}': not a tuning checkpoint")
    if state.get("version") != CHECKPOINT_VERSION:
        raise ParameterError(f"checkpoint '{path}': version {state.get('version')}, "
                             f"expected {CHECKPOINT_VERSION}")
    old = state["settings"]
    diffs = [f"{k} {old.get(k)!r} != {settings.get(k)!r}" for k in settings
             if k not in _RESUMABLE and old.get(k) != settings.get(k)]
    if diffs:
        raise ParameterError(f"checkpoint '{path}' was written with other settings: "
                             f"{'; '.join(diffs)} (delete it or use another path)")
    if int(state["generation"]) > gens:
        raise ParameterError(f"checkpoint '{path}' is at generation {state['generation']}, "
                             f"beyond the requested {gens} generations")
    return state


def read_checkpoint(path) -> dict:
    """Settings, generation and archive sizes of a checkpoint (for inspection)."""
    with Path(path).open("rb") as fh:
        state = pickle.load(fh)
    return {"settings": state["settings"], "generation": state["generation"],
            "elapsed_s": state.get("elapsed_s"),
            "evaluations": {c: len(v["archive"]["fuel_g"]) for c, v in state["cycles"].items()}}


# =============================================================================================
# DP reference
# =============================================================================================
def dp_reference(vehicle, cycles=("udds", "hwfet"), soc_points: int | None = None,
                 cycle_dir=None) -> dict:
    """DP fuel per cycle (the global optimum the tuned strategy is compared with)."""
    from ems.dp.strategy import THESIS_SOC_POINTS, run_dp
    from ems.strategies.problem import EnergyProblem

    out = {}
    for name, cyc in load_cycles(cycles, cycle_dir).items():
        res = run_dp(EnergyProblem(vehicle, cyc), soc_points or THESIS_SOC_POINTS)
        out[name] = {"fuel_g": float(res.summary["fuel_g"]),
                     "soc_deviation_pct": float(res.summary["soc_deviation_pct"]),
                     "engine_starts": int(res.summary["engine_starts"]),
                     "runtime_s": float(res.summary["runtime_s"])}
    return out


def attach_dp(result: TuningResult, dp: dict) -> None:
    """Add the DP fuel and the fuel ratios to DP to ``result.results`` (in place)."""
    for cycle, ref in dp.items():
        r = result.results.get(cycle)
        if r is None:
            continue
        r["dp_fuel_g"] = ref["fuel_g"]
        r["fuel_ratio_to_dp"] = r["fuel_g"] / ref["fuel_g"] if ref["fuel_g"] > 0 else None
        if "best_fuel_g" in r:
            r["best_fuel_ratio_to_dp"] = (r["best_fuel_g"] / ref["fuel_g"]
                                          if ref["fuel_g"] > 0 else None)


# =============================================================================================
# Command-line helpers (``ems tune``)
# =============================================================================================
def _limit_numba_threads(n: int) -> None:
    """Worker initialiser: the compiled loop's threads shared among the worker processes."""
    try:
        import numba

        numba.set_num_threads(max(1, min(int(n), numba.config.NUMBA_NUM_THREADS)))
    except Exception:   # noqa: BLE001 - numba missing or not parallel: nothing to limit
        pass


class make_executor:
    """Context manager: the executor for ``--workers`` / ``--dask`` / ``--scheduler``.

    ``workers`` None or 0 and no scheduler: None (in-process; the compiled loop already uses
    every core). ``workers >= 1``: a process pool (spawn start method: the parent's OpenMP
    threads do not survive a fork) or, with ``dask=True``, a local dask cluster of that many
    single-threaded worker processes. ``scheduler``: a ``dask.distributed.Client`` connected to
    that address.
    """

    def __init__(self, workers: int | None = None, dask: bool = False,
                 scheduler: str | None = None):
        if workers is not None and (int(workers) != workers or workers < 0):
            raise ParameterError(f"workers must be an integer >= 0, got {workers!r}")
        self.workers, self.dask, self.scheduler = workers or 0, dask, scheduler
        self._close = []

    def __enter__(self):
        per_worker = max(1, (os.cpu_count() or 1) // max(1, self.workers))
        if self.scheduler or self.dask:
            try:
                from dask.distributed import Client, LocalCluster
            except ImportError:
                raise ParameterError("--dask / --scheduler need dask[distributed] (the 'ems' "
                                     "extra)") from None
            if self.scheduler:
                try:
                    client = Client(self.scheduler, timeout=10)
                except OSError as exc:
                    raise ParameterError(f"--scheduler '{self.scheduler}': cannot connect "
                                         f"({exc})") from None
            else:
                cluster = LocalCluster(n_workers=max(1, self.workers), threads_per_worker=1,
                                       processes=True, dashboard_address=None)
                self._close.append(cluster)
                client = Client(cluster)
                client.run(_limit_numba_threads, per_worker)
            self._close.insert(0, client)
            return client
        if self.workers >= 1:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            pool = ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn"),
                                       initializer=_limit_numba_threads,
                                       initargs=(per_worker,))
            self._close.append(pool)
            return pool
        return None

    def __exit__(self, *exc):
        for obj in self._close:
            try:
                if hasattr(obj, "shutdown") and not hasattr(obj, "scheduler_info"):
                    obj.shutdown(cancel_futures=True)
                else:
                    obj.close()
            except Exception:   # noqa: BLE001 - best effort on the way out
                pass
        return False


def plot_fronts(result: TuningResult, prefix) -> list[Path]:
    """``PREFIX_<cycle>_pareto.png`` per tuning cycle: the archive, kept solutions in red."""
    from ems.plots import plot_pareto

    paths = []
    tol = result.settings["soc_tol_pct"]
    for cycle, ar in result.archives.items():
        kept = np.zeros(len(ar), bool)
        kept[result.selection.kept[cycle]] = True
        path = Path(f"{prefix}_{cycle}_pareto.png")
        plot_pareto(ar.fuel_g, ar.soc_deviation_pct, kept, path,
                    title=f"{result.strategy} on {cycle}: {len(ar)} evaluations, "
                          f"{int(kept.sum())} kept (|ΔSOC| <= {tol:g} %)")
        paths.append(path)
    return paths


def format_report(d: dict) -> str:
    """Plain-text report of :meth:`TuningResult.to_dict`."""
    s = d["settings"]
    lines = [f"{d['strategy']} tuned for {d['vehicle']} on {', '.join(s['cycles'])}: NSGA-II "
             f"pop {s['pop']} x {s['gens']} generations, seed {s['seed']} "
             f"({d['evaluations']} evaluations in {d['optimisation_s']:.1f} s, total "
             f"{d['runtime_s']:.1f} s)"]
    sel = d["selection"]
    lines.append("  chosen (median of kept): " + ", ".join(
        f"{k} = {v:.4f}" for k, v in d["parameters"].items()))
    lines.append("  kept within {:g} %: ".format(sel["soc_tol_pct"]) + ", ".join(
        f"{c} {n}" + (" (FALLBACK)" if sel["fallback"][c] else "")
        for c, n in sel["kept_counts"].items()))
    for c, v in d["cycles"].items():
        b = v["best"]
        lines.append(f"  best on {c}: {b['fuel_g']:.1f} g, ΔSOC {b['soc_deviation_pct']:+.4f} % "
                     f"with " + ", ".join(f"{k} = {x:.4f}" for k, x in b["parameters"].items()))
    for c, r in d["results"].items():
        extra = ""
        if r.get("fuel_increase_from_best_pct") is not None:
            extra += f", {r['fuel_increase_from_best_pct']:+.2f} % vs best"
        if r.get("fuel_ratio_to_dp") is not None:
            extra += f", {r['fuel_ratio_to_dp']:.3f} x DP ({r['dp_fuel_g']:.1f} g)"
        lines.append(f"  {c:6s}{'' if r['tuned'] else ' (untuned)'}: {r['fuel_g']:.1f} g, "
                     f"ΔSOC {r['soc_deviation_pct']:+.4f} %, {r['engine_starts']} starts, "
                     f"{r['window_violations']} window violations{extra}")
    return "\n".join(lines)


__all__ = [
    "TUNABLE",
    "DEFAULT_BOUNDS",
    "DEFAULT_CHECK_CYCLES",
    "CHECKPOINT_FORMAT",
    "CHECKPOINT_VERSION",
    "CycleSpec",
    "make_batch_strategy",
    "evaluate_population",
    "evaluate_chunk",
    "executor_slots",
    "TuningProblem",
    "Archive",
    "pareto_mask",
    "box_statistics",
    "Selection",
    "select_parameters",
    "TuningResult",
    "load_cycles",
    "check_request",
    "tune",
    "read_checkpoint",
    "dp_reference",
    "attach_dp",
    "make_executor",
    "plot_fronts",
    "format_report",
]
