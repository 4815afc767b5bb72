"""Fixtures shared by the test packages (one vehicle or cycle object per test session).

Vehicles and cycles are immutable (``with_params`` / ``segment`` return new objects), so one
instance per session is safe to share; the compiled drivelines are cached behind them anyway.
"""

from __future__ import annotations

import os
import tempfile

import pytest

from drivelines.cycles import load_cycle
from drivelines.vehicle import get_vehicle

# Compiled models are cached on disk (drivelines.model.compile_cache); the tests use a cache of
# their own (also inherited by the CLI subprocesses) unless one is given.
os.environ.setdefault("DRIVELINES_CACHE_DIR", tempfile.mkdtemp(prefix="drivelines-test-cache-"))


@pytest.fixture(scope="session")
def spark():
    """The bundled 2015 Chevrolet Spark EV (``drivelines/data/vehicles/spark_ev.toml``)."""
    return get_vehicle("spark_ev")


@pytest.fixture(scope="session")
def bevx():
    """The bundled BEVx: the Spark EV with the range-extending APU."""
    return get_vehicle("bevx")


@pytest.fixture(scope="session")
def udds():
    """The bundled UDDS schedule (1 Hz, 1369 s)."""
    return load_cycle("udds")


@pytest.fixture(scope="session")
def hwfet():
    """The bundled HWFET schedule (1 Hz, 765 s)."""
    return load_cycle("hwfet")
