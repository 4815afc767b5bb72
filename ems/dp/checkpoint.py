"""An optional on-disk checkpoint of the DP's backward pass (``ems run ... --strategy dp
--checkpoint FILE``), so that a DP killed (``kill -9``, a crash, Ctrl-C) resumes where it
stopped and gives the identical solution.

Two files, both data only: ``FILE`` (:mod:`drivelines.statefile` NPZ: format and toolkit
version, the request's key and the solve's fingerprint, the first stage whose tables are
complete and the stage state the next stage starts from) and ``FILE.tables.npy``, the
float32 cost-to-go and level-set tables of every stage, memory-mapped: the backward pass
writes its tables straight into it, so checkpointing costs no copy, only a flush of the map
before ``FILE`` is replaced (every :data:`SAVE_INTERVAL_S` seconds). A resumed solve restores
the stage state and runs only the stages not yet done; the rest is the same computation from
the same state (as :class:`ems.dp.tables._SegmentedTables` recomputes), hence the same result.

Only a DP whose tables fit in memory is checkpointed (a larger one, solved segment by segment,
is not: it says so in the ``dp_checkpoint`` summary key). A command that solves several DPs
(the widening of the SOC grid) checkpoints the one in progress. ``FILE`` is locked while in
use (:class:`drivelines.statefile.StateLock`) and both files are removed when the command
ends without error.
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import json
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from drivelines.errors import InputFileError
from drivelines.statefile import StateLock, load_state, save_state

FORMAT = "ems-dp-checkpoint"
VERSION = 1
#: Seconds between two checkpoints of the backward pass (each flushes the table map);
#: ``$EMS_DP_CHECKPOINT_INTERVAL_S`` overrides it (0: after every stage).
SAVE_INTERVAL_S = 0.5


def _interval() -> float:
    text = os.environ.get("EMS_DP_CHECKPOINT_INTERVAL_S")
    if text is None:
        return SAVE_INTERVAL_S
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value >= 0:
        raise InputFileError(f"$EMS_DP_CHECKPOINT_INTERVAL_S: expected seconds >= 0, got {text!r}")
    return value


_ACTIVE: contextvars.ContextVar[DPCheckpoint | None] = contextvars.ContextVar(
    "ems_dp_checkpoint", default=None
)


def active() -> DPCheckpoint | None:
    """The checkpoint of the running command (:func:`dp_checkpoint`), if any."""
    return _ACTIVE.get()


class DPCheckpoint:
    """The checkpoint files of one request (``key``: what the command asked for)."""

    def __init__(self, path: Any, key: dict):
        self.path = Path(path)
        self.tables_path = Path(f"{path}.tables.npy")
        self.key = json.loads(json.dumps(key, default=str))
        self.status = "not used"
        self._map: Any = None
        self._last = 0.0
        self._fingerprint = ""

    def _meta(self) -> dict | None:
        if not self.path.exists():
            return None
        meta, arrays = load_state(self.path, FORMAT, VERSION, "checkpoint")
        if meta.get("key") != self.key:
            diffs = [
                f"{k} {meta.get('key', {}).get(k)!r} != {v!r}"
                for k, v in self.key.items()
                if meta.get("key", {}).get(k) != v
            ]
            raise InputFileError(
                f"checkpoint '{self.path}' belongs to another DP request "
                f"({'; '.join(diffs) or 'other key'}); delete it or use another path"
            )
        meta["arrays"] = arrays
        return meta

    def check(self) -> None:
        """Refuse a checkpoint that is not this request's, before any work."""
        self._meta()

    def attach(self, tables, stages, steps):
        """Called by the backward pass over stored tables: put the tables on disk, restore a
        resumed state; returns the steps still to run and the ``after(k)`` to call."""
        n_steps = tables.data.shape[1] - 1
        h = hashlib.sha256(json.dumps(self.key, sort_keys=True).encode())
        h.update(repr(tables.data.shape).encode())
        for g in stages.problem.state_grids:
            h.update(np.ascontiguousarray(g, float).tobytes())
        h.update(np.ascontiguousarray(tables.data[1, n_steps]).tobytes())
        fp = h.hexdigest()
        meta = self._meta()
        done = n_steps
        if meta is not None and meta.get("fingerprint") == fp:
            try:
                mm = np.lib.format.open_memmap(self.tables_path, mode="r+")
            except (OSError, ValueError) as exc:
                raise InputFileError(
                    f"checkpoint '{self.tables_path}': damaged ({exc}); delete '{self.path}'"
                ) from None
            if mm.shape != tables.data.shape or mm.dtype != np.float32:
                raise InputFileError(f"checkpoint '{self.tables_path}': not this DP's tables")
            if meta.get("complete"):
                done = 0
            else:
                done = self._resume_state(meta, stages, n_steps)
            self.status = f"resumed at stage {done} of {n_steps}"
            tables.data = mm.view(np.ndarray)
            self._map, self._fingerprint = mm, fp
        elif meta is None or meta.get("complete"):
            with contextlib.suppress(FileNotFoundError):  # a map of the old one stays valid
                os.unlink(self.tables_path)
            mm = self._new_map(tables.data.shape)
            mm[:, n_steps] = tables.data[:, n_steps]
            tables.data = mm.view(np.ndarray)
            self._map, self._fingerprint = mm, fp
            self._save(done, stages.state(), complete=False)
            self.status = "written"
        else:  # another solve of this command is in progress in the file: leave it
            return steps, None
        self._last = time.monotonic()
        interval = _interval()

        def after(k: int) -> None:
            if time.monotonic() - self._last >= interval:
                self._save(k, stages.state(), complete=False)
                self._last = time.monotonic()

        return (k for k in steps if k < done), after  # lazy: a progress bar counts the rest

    def _resume_state(self, meta: dict, stages, n_steps: int) -> int:
        """Restore the stage state of an unfinished pass; returns the first stage done."""
        now = stages.state()
        try:
            done = meta["next"]
            state = (meta["arrays"]["state_0"], meta["arrays"]["state_1"])
            ok = isinstance(done, int) and 0 <= done <= n_steps
            ok = ok and all(a.shape == b.shape and a.dtype == b.dtype for a, b in zip(state, now))
        except (KeyError, AttributeError):
            ok = False
        if not ok:
            raise InputFileError(f"checkpoint '{self.path}': damaged stage state; delete it")
        stages.restore(state)
        return int(done)

    def _new_map(self, shape) -> Any:
        """The table file, its blocks reserved: a full disk is an error here, not a SIGBUS
        when the map is written."""
        try:
            mm = np.lib.format.open_memmap(
                self.tables_path, mode="w+", dtype=np.float32, shape=shape
            )
            fd = os.open(self.tables_path, os.O_RDWR)
            try:
                if hasattr(os, "posix_fallocate"):
                    os.posix_fallocate(fd, 0, os.fstat(fd).st_size)
            finally:
                os.close(fd)
        except OSError as exc:
            with contextlib.suppress(OSError):
                os.unlink(self.tables_path)
            size = 4 * int(np.prod(shape)) / 2**20
            raise InputFileError(
                f"checkpoint '{self.tables_path}': cannot write the DP tables "
                f"({size:.0f} MiB): {exc.strerror or exc}"
            ) from None
        return mm

    def _save(self, next_stage: int, state, complete: bool) -> None:
        self._map.flush()  # the tables of stages >= next_stage on disk before FILE says so
        arrays = {} if complete else {"state_0": state[0], "state_1": state[1]}
        meta = {
            "key": self.key,
            "fingerprint": self._fingerprint,
            "next": int(next_stage),
            "complete": bool(complete),
        }
        save_state(self.path, FORMAT, VERSION, meta, arrays)

    def finish(self) -> None:
        """The backward pass is done: every table is on disk."""
        if self._map is not None:
            self._save(0, None, complete=True)

    def remove(self) -> None:
        self._map = None
        for p in (self.path, self.tables_path):
            with contextlib.suppress(FileNotFoundError):
                os.unlink(p)


def request_key(args, vehicle, cycle) -> dict:
    """What identifies an ``ems run --strategy dp`` request (``args``: its parsed arguments):
    a checkpoint of another request is refused."""
    h = hashlib.sha256()
    for a in (cycle.time_s, cycle.speed_mps, cycle.grade):
        h.update(np.ascontiguousarray(np.asarray(a, float)).tobytes())
    overrides = sorted((k, float(vehicle.parameters[k])) for k in vehicle.overridden)
    return {
        "vehicle": getattr(vehicle, "source", "") or vehicle.name,
        "vehicle_overrides": [list(p) for p in overrides],
        "vehicle_parameters": hashlib.sha256(
            repr(sorted(vehicle.parameters.items())).encode()
        ).hexdigest()[:16],
        "cycle": cycle.name,
        "cycle_fingerprint": h.hexdigest()[:16],
        "soc0": args.soc0,
        "target_soc": args.target_soc,
        "soc_grid": args.soc_grid,
        "dp_options": args.dp_options or "plant",
        "set": sorted(args.set),
    }


@contextlib.contextmanager
def dp_checkpoint(path: Any, key: dict) -> Iterator[DPCheckpoint | None]:
    """Checkpoint the DP solved inside the block to ``path`` (None: no checkpoint), locked;
    the files are removed when the block ends without error."""
    if path is None:
        yield None
        return
    with StateLock(path, "checkpoint"):
        ck = DPCheckpoint(path, key)
        ck.check()
        token = _ACTIVE.set(ck)
        try:
            yield ck
        finally:
            _ACTIVE.reset(token)
        ck.remove()


__all__ = [
    "FORMAT",
    "VERSION",
    "SAVE_INTERVAL_S",
    "DPCheckpoint",
    "active",
    "dp_checkpoint",
    "request_key",
]
