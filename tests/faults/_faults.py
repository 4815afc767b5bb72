"""Helpers of the fault-injection tests: short cycle files, CLI subprocesses, state files."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
#: Keys of a run's JSON that differ between two runs of the same problem.
VOLATILE = {
    "runtime_s",
    "dp_solve_s",
    "dp_checkpoint",
    "date",
    "optimisation_s",
    "evaluations_per_s",
    "resumed_from_generation",
    "evaluations",
}


def short_cycle(folder: Path, seconds: int, name: str | None = None) -> Path:
    """The first ``seconds`` of the UDDS as a CSV file in ``folder``."""
    from drivelines.cycles import load_cycle

    c = load_cycle("udds")
    path = folder / f"{name or f'udds{seconds}'}.csv"
    rows = np.column_stack([c.time_s[: seconds + 1], c.speed_mps[: seconds + 1]])
    np.savetxt(path, rows, delimiter=",", header="time_s,speed_mps", comments="")
    return path


def env() -> dict:
    e = dict(os.environ)
    e["PYTHONPATH"] = str(REPO) + os.pathsep + e.get("PYTHONPATH", "")
    e["EMS_DP_CHECKPOINT_INTERVAL_S"] = "0.02"  # many checkpoints even on an idle machine
    return e


def start(*argv: str, cwd: Path) -> subprocess.Popen:
    """``python -m ems ARGV`` in the background (stdout, stderr piped)."""
    return subprocess.Popen(
        [sys.executable, "-m", "ems", *argv],
        cwd=cwd,
        env=env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def run(*argv: str, cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ems", *argv],
        cwd=cwd,
        env=env(),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def meta(path: Path) -> dict | None:
    """The JSON head of a state file, or None while it does not exist (or is being renamed)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return json.loads(bytes(z["meta"]).decode())
    except (OSError, ValueError, KeyError):
        return None


def wait_for(predicate, proc: subprocess.Popen, timeout: float = 300.0) -> None:
    """Poll ``predicate()`` until true; fails if ``proc`` ends first or time runs out."""
    t0 = time.monotonic()
    while not predicate():
        if proc.poll() is not None:
            out, err = proc.communicate()
            raise AssertionError(f"the run ended before the fault (exit {proc.returncode}): {err}")
        if time.monotonic() - t0 > timeout:
            proc.kill()
            raise AssertionError("timed out waiting for the run to checkpoint")
        time.sleep(0.01)


def kill9(proc: subprocess.Popen) -> None:
    proc.kill()  # SIGKILL
    proc.communicate()
    assert proc.returncode == -9


def stable(d):
    """A run's JSON without the keys that differ between runs (timings, resume markers)."""
    if isinstance(d, dict):
        return {k: stable(v) for k, v in d.items() if k not in VOLATILE}
    if isinstance(d, list):
        return [stable(v) for v in d]
    return d


def hold_lock(path: Path) -> subprocess.Popen:
    """A process holding the checkpoint lock of ``path`` (prints 'locked' once it holds it)."""
    code = (
        "import sys, time\n"
        "from drivelines.statefile import StateLock\n"
        "StateLock(sys.argv[1], 'checkpoint').__enter__()\n"
        "print('locked', flush=True)\n"
        "time.sleep(120)\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code, str(path)], env=env(), stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"
    return proc
