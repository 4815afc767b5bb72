"""Checkpoints of a tuning run: written atomically after every generation, resumed from.

A checkpoint is a pickle of the pymoo algorithm of each cycle (with its random generator) and
the archives; a run resumes from it when it was written with the same settings (generations
may be raised to continue a finished run), so a resumed run gives the uninterrupted result.
"""

from __future__ import annotations

import pickle
from pathlib import Path

from drivelines.errors import ParameterError
from drivelines.fileio import write_atomic

CHECKPOINT_FORMAT = "ems-tuning-checkpoint"
CHECKPOINT_VERSION = 1


def write_checkpoint(
    path, settings: dict, generation: int, algorithms: dict, archives: dict, elapsed: float
) -> None:
    """Write the state after ``generation`` (algorithms, archives, settings) atomically."""
    state = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "settings": settings,
        "generation": int(generation),
        "elapsed_s": float(elapsed),
        "cycles": {
            c: {
                "algorithm": pickle.dumps(algorithms[c], protocol=4),
                "archive": archives[c].as_arrays(),
            }
            for c in algorithms
        },
    }
    data = pickle.dumps(state, protocol=4)
    write_atomic(Path(path), lambda fh: fh.write(data), binary=True)


#: Settings that may differ on resume: more generations, and what only the selection or the
#: reporting uses (the simulation backends give the same results).
_RESUMABLE = ("gens", "soc_tol_pct", "kept_from", "check_cycles", "simulation_backend")


def load_checkpoint(path, settings: dict, gens: int):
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
        raise ParameterError(
            f"checkpoint '{path}': version {state.get('version')}, expected {CHECKPOINT_VERSION}"
        )
    old = state["settings"]
    diffs = [
        f"{k} {old.get(k)!r} != {settings.get(k)!r}"
        for k in settings
        if k not in _RESUMABLE and old.get(k) != settings.get(k)
    ]
    if diffs:
        raise ParameterError(
            f"checkpoint '{path}' was written with other settings: "
            f"{'; '.join(diffs)} (delete it or use another path)"
        )
    if int(state["generation"]) > gens:
        raise ParameterError(
            f"checkpoint '{path}' is at generation {state['generation']}, "
            f"beyond the requested {gens} generations"
        )
    return state


def read_checkpoint(path) -> dict:
    """Settings, generation and archive sizes of a checkpoint (for inspection)."""
    with Path(path).open("rb") as fh:
        state = pickle.load(fh)
    return {
        "settings": state["settings"],
        "generation": state["generation"],
        "elapsed_s": state.get("elapsed_s"),
        "evaluations": {c: len(v["archive"]["fuel_g"]) for c, v in state["cycles"].items()},
    }


__all__ = [
    "CHECKPOINT_FORMAT",
    "CHECKPOINT_VERSION",
    "write_checkpoint",
    "load_checkpoint",
    "read_checkpoint",
]
