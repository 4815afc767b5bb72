"""Helpers shared by the tests.

* Where the tests find the workspace's shared drive cycles (SC03 is not bundled):
  ``$DRIVELINES_SHARED_CYCLES`` when set (``.ci/run`` sets it), else
  ``<repo>/../shared/data/cycles``.
* :func:`run_cli`: a command-line ``main`` run in-process, with its exit code and output.
* :func:`loopback_dask_client`: a dask ``Client`` on an in-process ``LocalCluster`` over TCP on
  127.0.0.1 (two threads), or a skip where dask or sockets are unavailable.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_CYCLES = Path(os.environ.get("DRIVELINES_SHARED_CYCLES")
                     or REPO.parent / "shared" / "data" / "cycles")
HAVE_SC03 = (SHARED_CYCLES / "sc03.csv").is_file()


@contextlib.contextmanager
def loopback_dask_client():
    """A ``dask.distributed.Client`` on a loopback ``LocalCluster`` (1 worker, 2 threads)."""
    distributed = pytest.importorskip("dask.distributed")
    try:
        cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                           protocol="tcp", host="127.0.0.1",
                                           dashboard_address=None)
    except Exception as exc:   # noqa: BLE001 - no sockets in this sandbox, etc.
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
