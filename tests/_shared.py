"""Helpers shared by the tests.

* Where the tests find ``sc03.csv`` and other cycle files: ``$DRIVELINES_SHARED_CYCLES`` when
  set (an override, e.g. another copy of the shared data), else the package's bundled cycles
  ``drivelines/data/cycles`` (SC03 is bundled, so the SC03 tests run on a fresh clone).
* :func:`run_cli`: a command-line ``main`` run in-process, with its exit code and output.
* :func:`run_example`: a script of ``examples/`` run as a subprocess; its stdout (exit 0 asserted).
* :func:`loopback_dask_client`: a dask ``Client`` on an in-process ``LocalCluster`` over TCP on
  127.0.0.1 (two threads), or a skip where dask or sockets are unavailable.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BUNDLED_CYCLES = REPO / "drivelines" / "data" / "cycles"
SHARED_CYCLES = Path(os.environ.get("DRIVELINES_SHARED_CYCLES") or BUNDLED_CYCLES)
HAVE_SC03 = (SHARED_CYCLES / "sc03.csv").is_file()


@contextlib.contextmanager
def loopback_dask_client():
    """A ``dask.distributed.Client`` on a loopback ``LocalCluster`` (1 worker, 2 threads)."""
    distributed = pytest.importorskip("dask.distributed")
    try:
        cluster = distributed.LocalCluster(
            n_workers=1,
            threads_per_worker=2,
            processes=False,
            protocol="tcp",
            host="127.0.0.1",
            dashboard_address=None,
        )
    except Exception as exc:  # noqa: BLE001 - no sockets in this sandbox, etc.
        pytest.skip(f"dask LocalCluster cannot start on loopback: {exc}")
    try:
        with distributed.Client(cluster) as client:
            yield client
    finally:
        cluster.close()


def run_cli(capsys, *argv, main):
    """Run a CLI ``main(argv)`` in-process; argparse usage errors (SystemExit) count as an exit
    code. Returns ``(code, stdout, stderr)``."""
    try:
        code = main(list(argv))
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def run_example(script: str, *args: str, cwd: Path | None = None, timeout: float = 300) -> str:
    """Run ``examples/<script>`` with this interpreter; assert exit 0 and return its stdout."""
    proc = subprocess.run(
        [sys.executable, str(REPO / "examples" / script), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout
