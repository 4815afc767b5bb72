"""The split simulation package: names, one discretisation, the settings, the driver."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from _shared import run_cli
from drivelines import cli as drivelines_cli
from drivelines.errors import ParameterError


def test_package_names_are_the_functions_even_after_the_module_import():
    importlib.import_module("drivelines.sim.backward")
    importlib.import_module("drivelines.sim.forward")
    importlib.import_module("drivelines.sim.performance")
    import drivelines.sim as sim
    from drivelines.sim import backward, forward, performance, simulate

    for f in (backward, forward, performance):
        assert callable(f) and not isinstance(f, type(sim))
    assert sim.backward is backward and simulate.backward is backward
    for name in (
        "PIDriver",
        "SimResult",
        "Issue",
        "recharge_energy_wh",
        "DEFAULT_SOC_INITIAL",
        "write_atomic",
        "PerfSettings",
        "SimSettings",
    ):
        assert getattr(simulate, name) is getattr(sim, name)
    from drivelines.sim.forward import forward as f2

    assert f2 is forward


def test_the_model_discretisation_is_the_exact_zoh(spark):
    # one state: Ad = e^(a dt), Bd = (e^(a dt) - 1) / a * b (same for the road column)
    nm = spark.numeric
    Ad, Bd, Hd = nm.discretize(0.1)
    a = nm.A[0, 0]
    assert Ad[0, 0] == pytest.approx(np.exp(a * 0.1), rel=1e-13)
    assert Bd[0, 0] == pytest.approx(np.expm1(a * 0.1) / a * nm.B[0, 0], rel=1e-12)
    assert Hd[0, 0] == pytest.approx(np.expm1(a * 0.1) / a * nm.H[0, 0], rel=1e-12)


def test_settings_own_the_defaults_and_check_them():
    import inspect

    from drivelines.sim import PerfSettings, SimSettings, forward, performance

    sig = inspect.signature(performance).parameters
    for f in ("load_kg", "dt_s", "duration_s", "soc_initial"):
        assert sig[f].default == getattr(PerfSettings(), f)
    assert inspect.signature(forward).parameters["dt_s"].default == SimSettings().dt_s
    with pytest.raises(ParameterError, match=r"performance: duration_s must be > 0"):
        PerfSettings(duration_s=0.0)
    with pytest.raises(ParameterError, match=r"performance: load_kg must be >= 0"):
        PerfSettings(load_kg=-1.0)
    with pytest.raises(ParameterError, match=r"forward: dt_s must be in \(0, 1\]"):
        SimSettings(dt_s=2.0)


def test_perf_help_reads_the_settings(capsys, monkeypatch):
    from drivelines.sim import settings

    monkeypatch.setattr(settings.PerfSettings, "dt_s", 0.02)
    code, out, _ = run_cli(capsys, "perf", "--help", main=drivelines_cli.main)
    assert code == 0
    assert "(default 0.02)" in out and "(default 120)" in out and "(default 75" in out


def test_pi_driver_feed_forward_and_anti_windup():
    from drivelines.sim import PIDriver

    d = PIDriver(kp=2.0, ki=0.5)
    assert d.desired_accel(10.0, 11.0, 9.0, 0.4, 1.0) == pytest.approx(1.0 + 2.0 + 0.2)
    assert d.integrate(0.4, 10.0, 9.0, 0.1, standing=False, saturated=False) == pytest.approx(0.5)
    assert d.integrate(0.4, 10.0, 9.0, 0.1, standing=False, saturated=True) == 0.4
    assert d.integrate(0.4, 0.0, 0.0, 0.1, standing=True, saturated=False) == 0.0


def test_forward_steps_are_the_model_zoh(spark, udds):
    # every moving step of a forward run is x[k+1] = Ad x[k] + Bd u + Hd (road + brakes)
    from drivelines.sim import forward

    r = forward(spark, udds.segment(0.0, 300.0))
    s, nm = r.series, spark.numeric
    Ad, Bd, Hd = nm.discretize(0.1)
    x = s["speed_mps"] / nm.C[0, 0]
    pred = (
        Ad[0, 0] * x[:-1]
        + Bd[0, 0] * s["motor_torque_nm"][1:]
        + Hd[0, 0] * (s["road_force_n"][1:] + s["friction_brake_force_n"][1:])
    )
    moving = s["speed_mps"][1:] > 0
    assert moving.sum() > 1000
    np.testing.assert_allclose(x[1:][moving], pred[moving], rtol=1e-12, atol=1e-12)
