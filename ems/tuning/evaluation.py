"""Evaluation of a population: one vectorised batch run per cycle, in-process or on an executor.

A population is evaluated in one :func:`ems.strategies.simulate` run per cycle (the strategies
take parameter arrays). With an ``executor`` (any :class:`concurrent.futures.Executor` or a
``dask.distributed.Client``) the population is split into chunks evaluated in parallel and
every cycle is in flight together; each chunk is still one batch run. Members are independent
in the batch loop, so chunking changes no result. :class:`make_executor` builds the executor
of ``ems tune --workers / --dask / --scheduler``.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from pymoo.core.problem import Problem

from drivelines.errors import ParameterError
from ems.tuning.settings import TUNABLE

if TYPE_CHECKING:
    from drivelines.cycles import Cycle


@dataclass(frozen=True)
class CycleSpec:
    """Everything a worker needs to evaluate parameter sets on one cycle (picklable).

    The vehicle travels by registry name and overridden parameters (the compiled vehicle holds
    generated functions that do not pickle); workers rebuild and cache the problem.
    """

    key: str
    vehicle_name: str
    vehicle_overrides: tuple
    cycle: Cycle
    strategy: str
    mdt_s: float
    backend: str = "auto"


_PROBLEMS: dict[str, Any] = {}
_PROBLEMS_LOCK = threading.Lock()


def _problem_for(spec: CycleSpec):
    """The :class:`EnergyProblem` of a spec, built once per process (thread-safe)."""
    problem = _PROBLEMS.get(spec.key)
    if problem is not None:
        return problem
    with _PROBLEMS_LOCK:
        problem = _PROBLEMS.get(spec.key)
        if problem is None:
            from drivelines.vehicle import get_vehicle
            from ems.strategies import EnergyProblem

            vehicle = get_vehicle(spec.vehicle_name, dict(spec.vehicle_overrides))
            problem = EnergyProblem(vehicle, spec.cycle)
            _PROBLEMS[spec.key] = problem
    return problem


def vehicle_identity(vehicle) -> tuple[str, tuple]:
    """``(source, overrides)`` that rebuild ``vehicle`` in a worker: its bundled name or vehicle
    file path, and its overridden parameters as sorted ``(name, value)`` pairs."""
    overrides = tuple(sorted((k, float(vehicle.parameters[k])) for k in vehicle.overridden))
    return getattr(vehicle, "source", "") or vehicle.name, overrides


#: The former private name (read by :mod:`ems.procedures`).
_vehicle_identity = vehicle_identity


def make_batch_strategy(strategy: str, X: np.ndarray):
    """The strategy object carrying one parameter set per row of ``X`` (batch evaluation)."""
    X = np.atleast_2d(np.asarray(X, float))
    names = TUNABLE[strategy]
    # the strategies take one value per batch member (arrays)
    params: dict[str, Any] = {n: X[:, i].copy() for i, n in enumerate(names)}
    if strategy == "recms":
        from ems.strategies import RECMS

        return RECMS(**params)
    from ems.strategies import ECMS

    return ECMS(**params)


def evaluate_population(
    problem, strategy: str, X: np.ndarray, mdt_s: float = 0.0, backend: str = "auto"
) -> dict:
    """Run every row of ``X`` in one vectorised batch simulation.

    ``backend`` is passed to :func:`ems.strategies.simulate` (``auto``: the compiled loop when
    numba is available, which gives the numpy reference loop's results).

    Returns
    -------
    dict of ndarray
        ``fuel_g``, ``soc_deviation_pct`` (signed, percentage points), ``engine_starts``,
        ``window_violations`` (steps outside the window plus the steps the plant's safety
        layer corrected: overrides and the run's own derate) — one value per row.
    """
    from ems.strategies import simulate

    X = np.atleast_2d(np.asarray(X, float))
    res = simulate(
        problem,
        make_batch_strategy(strategy, X),
        batch=X.shape[0],
        mdt_s=mdt_s,
        keep_series=False,
        backend=backend,
    )
    return {
        "fuel_g": np.asarray(res.fuel_g, float),
        "soc_deviation_pct": np.asarray(res.soc_deviation_pct, float),
        "engine_starts": np.asarray(res.engine_starts, np.int64),
        # a set the plant had to correct (the safety layer overrode it or derated the vehicle
        # beyond the plant's static derate, which the DP shares) counts as breaking the window:
        # the selection never takes it
        "window_violations": np.asarray(res.window_violations, np.int64) + res.interventions,
    }


def evaluate_chunk(spec: CycleSpec, X: np.ndarray) -> dict:
    """Worker entry point: :func:`evaluate_population` on the spec's (cached) problem."""
    return evaluate_population(_problem_for(spec), spec.strategy, X, spec.mdt_s, spec.backend)


def executor_slots(executor) -> int:
    """How many tasks an executor runs at once (dask: total threads of its workers)."""
    if executor is None:
        return 1
    nthreads = getattr(executor, "nthreads", None)  # dask.distributed.Client
    if callable(nthreads):
        try:
            return max(1, int(sum(nthreads().values())))
        except Exception:  # noqa: BLE001 - a client without workers yet
            return 1
    n = getattr(executor, "_max_workers", None)  # concurrent.futures pools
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
        return (
            "remote",
            [
                self.executor.submit(evaluate_chunk, self.specs[cycle], X[idx])
                for idx in pieces
                if idx.size
            ],
        )

    def result(self, handle) -> dict:
        if handle[0] == "local":
            _, cycle, X = handle
            spec = self.specs[cycle]
            return evaluate_population(
                self.problems[cycle], spec.strategy, X, spec.mdt_s, spec.backend
            )
        return _merge([f.result() for f in handle[1]])


class TuningProblem(Problem):
    """pymoo problem: the two objectives of a whole population in one batch run.

    ``_evaluate`` runs (or collects, when :meth:`prefetch` already submitted the same population
    to an executor) one vectorised simulation and keeps the per-member extras for the archive.
    """

    def __init__(self, cycle: str, names, lower, upper):
        super().__init__(
            n_var=len(names),
            n_obj=2,
            xl=np.asarray(lower, float),
            xu=np.asarray(upper, float),
            vtype=float,
        )
        self.cycle = cycle
        self.names = tuple(names)
        self.backend: Any = None  # the _Backend, attached per run (not pickled)
        self._pending: tuple | None = None
        self.last: tuple | None = None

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


def _limit_numba_threads(n: int) -> None:
    """Worker initialiser: the compiled loop's threads shared among the worker processes."""
    try:
        import numba

        limit = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]
        numba.set_num_threads(max(1, min(int(n), limit)))
    except Exception:  # noqa: BLE001 - numba missing or not parallel: nothing to limit
        pass


class make_executor:
    """Context manager: the executor for ``--workers`` / ``--dask`` / ``--scheduler``.

    ``workers`` None or 0 and no scheduler: None (in-process; the compiled loop already uses
    every core). ``workers >= 1``: a process pool (spawn start method: the parent's OpenMP
    threads do not survive a fork) or, with ``dask=True``, a local dask cluster of that many
    single-threaded worker processes. ``scheduler``: a ``dask.distributed.Client`` connected to
    that address.
    """

    def __init__(
        self, workers: int | None = None, dask: bool = False, scheduler: str | None = None
    ):
        if workers is not None and (int(workers) != workers or workers < 0):
            raise ParameterError(f"workers must be an integer >= 0, got {workers!r}")
        self.workers, self.dask, self.scheduler = workers or 0, dask, scheduler
        self._close: list[Any] = []

    def __enter__(self):
        per_worker = max(1, (os.cpu_count() or 1) // max(1, self.workers))
        if self.scheduler or self.dask:
            try:
                from dask.distributed import Client, LocalCluster
            except ImportError:
                raise ParameterError(
                    "--dask / --scheduler need dask[distributed] (the 'ems' extra)"
                ) from None
            if self.scheduler:
                try:
                    client = Client(self.scheduler, timeout=10)
                except OSError as exc:
                    raise ParameterError(
                        f"--scheduler '{self.scheduler}': cannot connect ({exc})"
                    ) from None
            else:
                cluster = LocalCluster(
                    n_workers=max(1, self.workers),
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                )
                self._close.append(cluster)
                client = Client(cluster)
                client.run(_limit_numba_threads, per_worker)
            self._close.insert(0, client)
            return client
        if self.workers >= 1:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            pool = ProcessPoolExecutor(
                self.workers,
                mp_context=mp.get_context("spawn"),
                initializer=_limit_numba_threads,
                initargs=(per_worker,),
            )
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
            except Exception:  # noqa: BLE001 - best effort on the way out
                pass
        return False


__all__ = [
    "CycleSpec",
    "vehicle_identity",
    "make_batch_strategy",
    "evaluate_population",
    "evaluate_chunk",
    "executor_slots",
    "TuningProblem",
    "make_executor",
]
