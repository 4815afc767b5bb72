"""Checkpoints of a tuning run: written atomically after every generation, resumed from.

A checkpoint is data only (:mod:`drivelines.statefile`: an NPZ of numpy arrays plus JSON, read
without unpickling, so a crafted file cannot run code): the settings and their fingerprint,
the generation reached and, per cycle, the archive of every evaluated individual in
evaluation order, the population (X, F) and the state of the algorithm's random generator.
pymoo's NSGA-II state is rebuilt from the data: a fresh algorithm with the same seed is
replayed through the archived generations, each ``ask`` checked against the archived
individuals and ``tell`` given their archived objectives (no simulation is run), and the
rebuilt population and random state must equal the stored ones. A run resumes from it when it
was written with the same settings (generations may be raised to continue a finished run),
so a resumed run gives the uninterrupted result. The file is locked while a run uses it
(:class:`drivelines.statefile.StateLock`).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from drivelines.errors import InputFileError, ParameterError
from drivelines.statefile import load_state, save_state
from ems.tuning.archive import Archive

CHECKPOINT_FORMAT = "ems-tuning-checkpoint"
#: 1: the former pickle (refused: unpickling can run code); 2: data-only NPZ.
CHECKPOINT_VERSION = 2
_FIELDS = ("X", "fuel_g", "soc_deviation_pct", "engine_starts", "window_violations", "generation")

#: Settings that may differ on resume: more generations, and what only the selection or the
#: reporting uses (the simulation backends give the same results).
_RESUMABLE = ("gens", "soc_tol_pct", "kept_from", "check_cycles", "simulation_backend")


def fingerprint(settings: dict) -> str:
    """Hash of the settings that define the optimisation (all but :data:`_RESUMABLE`)."""
    core = {k: v for k, v in settings.items() if k not in _RESUMABLE}
    return hashlib.sha256(json.dumps(core, sort_keys=True, default=str).encode()).hexdigest()


def write_checkpoint(
    path, settings: dict, generation: int, algorithms: dict, archives: dict, elapsed: float
) -> None:
    """Write the state after ``generation`` (archives, populations, random states) atomically."""
    arrays, cycles = {}, []
    for i, (c, alg) in enumerate(algorithms.items()):
        ar = archives[c].as_arrays()
        for f in _FIELDS:
            arrays[f"c{i}_{f}"] = np.asarray(ar[f])
        arrays[f"c{i}_pop_X"] = np.asarray(alg.pop.get("X"), float)
        arrays[f"c{i}_pop_F"] = np.asarray(alg.pop.get("F"), float)
        cycles.append(
            {
                "name": c,
                "names": list(ar["names"]),
                "random_state": alg.random_state.bit_generator.state,
                "n_eval": int(alg.evaluator.n_eval),
                "n_iter": int(alg.n_iter),
            }
        )
    meta = {
        "settings": settings,
        "fingerprint": fingerprint(settings),
        "generation": int(generation),
        "elapsed_s": float(elapsed),
        "cycles": cycles,
    }
    save_state(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION, meta, arrays)


def _read(path) -> tuple[dict, dict]:
    meta, arrays = load_state(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION, "checkpoint")
    try:
        state: dict[str, Any] = {
            "settings": dict(meta["settings"]),
            "fingerprint": str(meta["fingerprint"]),
            "generation": int(meta["generation"]),
            "elapsed_s": float(meta.get("elapsed_s", 0.0)),
            "cycles": {},
        }
        for i, c in enumerate(meta["cycles"]):
            archive: dict[str, Any] = {"names": list(c["names"])}
            archive.update({f: arrays[f"c{i}_{f}"] for f in _FIELDS})
            n, X = len(archive["fuel_g"]), np.asarray(archive["X"])
            if (
                X.ndim != 2
                or X.shape != (n, len(archive["names"]))
                or any(np.shape(archive[f]) != (n,) for f in _FIELDS[1:])
            ):
                raise ValueError(f"cycle {i}: archive arrays of inconsistent shapes")
            state["cycles"][str(c["name"])] = {
                "archive": Archive.from_arrays(archive),
                "pop_X": arrays[f"c{i}_pop_X"],
                "pop_F": arrays[f"c{i}_pop_F"],
                "random_state": c["random_state"],
                "n_eval": int(c["n_eval"]),
                "n_iter": int(c["n_iter"]),
            }
    except (KeyError, TypeError, ValueError) as exc:
        raise InputFileError(f"checkpoint '{path}': incomplete ({exc!r} missing or bad)") from None
    if state["fingerprint"] != fingerprint(state["settings"]):
        raise InputFileError(f"checkpoint '{path}': its settings do not match its fingerprint")
    return meta, state


def load_checkpoint(path, settings: dict, gens: int):
    """The checkpoint state when ``path`` exists and matches ``settings``; else None."""
    path = Path(path)
    if not path.exists():
        return None
    _, state = _read(path)
    old = state["settings"]
    diffs = [
        f"{k} {old.get(k)!r} != {settings.get(k)!r}"
        for k in settings
        if k not in _RESUMABLE and old.get(k) != _jsonish(settings.get(k))
    ]
    if diffs or state["fingerprint"] != fingerprint(_jsonish(settings)):
        raise ParameterError(
            f"checkpoint '{path}' was written with other settings: "
            f"{'; '.join(diffs) or 'another problem'} (delete it or use another path)"
        )
    if state["generation"] > gens:
        raise ParameterError(
            f"checkpoint '{path}' is at generation {state['generation']}, "
            f"beyond the requested {gens} generations"
        )
    return state


def _jsonish(value):
    """``value`` as it reads back from JSON (tuples become lists)."""
    return json.loads(json.dumps(value, default=str))


class _ReplayBackend:
    """Stands in for the evaluation backend while a checkpoint is replayed: the archived
    results of the individuals asked for, which must be the archived ones, in order."""

    def __init__(self, path, cycle: str, archive: Archive):
        self.path, self.cycle, self.archive, self.at = path, cycle, archive, 0

    def submit(self, cycle: str, X) -> dict:
        X = np.atleast_2d(np.asarray(X, float))
        lo, hi = self.at, self.at + X.shape[0]
        ar = self.archive
        if hi > len(ar) or not np.array_equal(ar.X[lo:hi], X):
            raise InputFileError(
                f"checkpoint '{self.path}': cycle '{cycle}' does not replay (the archive does "
                "not match what the algorithm asks; another pymoo version or an edited "
                "file); delete it to start afresh"
            )
        self.at = hi
        return {
            "fuel_g": ar.fuel_g[lo:hi],
            "soc_deviation_pct": ar.soc_deviation_pct[lo:hi],
            "engine_starts": ar.engine_starts[lo:hi],
            "window_violations": ar.window_violations[lo:hi],
        }

    def result(self, handle: dict) -> dict:
        return handle


def replay(path, algorithms: dict, state: dict) -> dict:
    """Rebuild the algorithms (fresh, seeded, set up) from the checkpoint ``state``: every
    archived generation asked and told again; returns the archives."""
    archives = {}
    for c, alg in algorithms.items():
        saved = state["cycles"].get(c)
        if saved is None:
            raise InputFileError(f"checkpoint '{path}': no state of cycle '{c}'")
        ar = saved["archive"]
        alg.problem.attach(_ReplayBackend(path, c, ar))
        for _ in range(state["generation"]):
            infill = alg.ask()
            if infill is not None and len(infill):
                alg.evaluator.eval(alg.problem, infill, algorithm=alg)
            alg.problem.last = None
            alg.tell(infills=infill)
        same = (
            alg.problem.backend.at == len(ar)
            and alg.random_state.bit_generator.state == saved["random_state"]
            and int(alg.evaluator.n_eval) == saved["n_eval"]
            and np.array_equal(np.asarray(alg.pop.get("X"), float), saved["pop_X"])
            and np.array_equal(np.asarray(alg.pop.get("F"), float), saved["pop_F"])
        )
        if not same:
            raise InputFileError(
                f"checkpoint '{path}': replaying cycle '{c}' does not give its stored "
                "population and random state (another pymoo version?); delete it"
            )
        archives[c] = ar
    return archives


def read_checkpoint(path) -> dict:
    """Settings, generation and archive sizes of a checkpoint (for inspection)."""
    _, state = _read(path)
    return {
        "settings": state["settings"],
        "generation": state["generation"],
        "elapsed_s": state["elapsed_s"],
        "evaluations": {c: len(v["archive"]) for c, v in state["cycles"].items()},
    }


__all__ = [
    "CHECKPOINT_FORMAT",
    "CHECKPOINT_VERSION",
    "fingerprint",
    "write_checkpoint",
    "load_checkpoint",
    "replay",
    "read_checkpoint",
]
