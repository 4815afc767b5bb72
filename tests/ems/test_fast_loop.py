"""The compiled EMS loop agrees with the numpy reference loop, member by member."""

from __future__ import annotations

import numpy as np
import pytest

from drivelines.vehicle.vehicle import get_vehicle
from ems.strategies.ecms import ECMS
from ems.strategies.loop import simulate
from ems.strategies.problem import EnergyProblem
from ems.strategies.recms import RECMS
from ems.strategies.rule_based import Thermostat

pytest.importorskip("numba")


@pytest.fixture(scope="module")
def problems():
    v = get_vehicle("bevx")
    return {c: EnergyProblem(v, c) for c in ("udds", "us06")}


@pytest.mark.parametrize("cycle", ["udds", "us06"])
@pytest.mark.parametrize("make", [Thermostat, ECMS, RECMS])
@pytest.mark.parametrize("mdt", [0.0, 10.0])
def test_single_runs_agree(problems, cycle, make, mdt):
    pr = problems[cycle]
    ref = simulate(pr, make(), backend="numpy", mdt_s=mdt)
    fast = simulate(pr, make(), backend="numba", mdt_s=mdt)
    np.testing.assert_allclose(fast.soc, ref.soc, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(fast.speed_rpm, ref.speed_rpm)
    np.testing.assert_allclose(fast.fuel_g, ref.fuel_g, rtol=1e-12, atol=1e-12)
    for key in ("engine_starts", "window_violations", "overrides", "derated_steps"):
        assert fast.summary[key] == ref.summary[key]


@pytest.mark.parametrize(
    "make, arrays",
    [
        (
            RECMS,
            dict(
                r_chg=(0.3, 1.5, 4.0, 8.0), r_dis=(2.0, 6.0, 9.0, 14.0), d_ex=(0.1, 0.4, 0.9, 1.4)
            ),
        ),
        (ECMS, dict(s_chg=(0.2, 0.9, 3.0, 7.0), s_dis=(1.0, 5.7, 9.0, 12.0))),
    ],
)
def test_batch_runs_agree(problems, make, arrays):
    pr = problems["udds"]
    ref = simulate(pr, make(**arrays), batch=4, keep_series=False, backend="numpy")
    fast = simulate(pr, make(**arrays), batch=4, keep_series=False, backend="numba")
    np.testing.assert_allclose(fast.fuel_g, ref.fuel_g, rtol=1e-12)
    np.testing.assert_allclose(fast.soc_final, ref.soc_final, atol=1e-12)
    np.testing.assert_array_equal(fast.engine_starts, ref.engine_starts)
    # and each batch member equals its own single run
    for k in range(4):
        single = simulate(pr, make(**{n: v[k] for n, v in arrays.items()}), backend="numba")
        assert single.summary["fuel_g"] == pytest.approx(fast.fuel_g[k], rel=1e-12)


def test_unknown_backend(problems):
    from drivelines.errors import ParameterError

    with pytest.raises(ParameterError, match="backend must be auto, numpy or numba"):
        simulate(problems["udds"], ECMS(), backend="gpu")


@pytest.mark.parametrize("cycle", ["udds", "us06"])
def test_plan_replays_agree(problems, cycle):
    """A replayed plan (the DP path): compiled and numpy loops take the same commands, also
    where the plan asks for something infeasible or unreachable (random plans do)."""
    from ems.strategies.loop import PlannedStrategy

    pr = problems[cycle]
    rng = np.random.default_rng(3)
    plan = rng.integers(0, pr.speed_grid_rpm.size, pr.n_steps + 1)
    plan[:200] = 0
    # a random plan may not follow the trace: compare the loops without the trace check
    ref = simulate(pr, PlannedStrategy("plan", plan), backend="numpy", check_trace=False)
    fast = simulate(pr, PlannedStrategy("plan", plan), backend="numba", check_trace=False)
    np.testing.assert_allclose(fast.soc, ref.soc, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(fast.speed_rpm, ref.speed_rpm)
    np.testing.assert_allclose(fast.fuel_g, ref.fuel_g, rtol=1e-12, atol=1e-12)
    assert fast.summary["engine_starts"] == ref.summary["engine_starts"] > 0
    for key in ("window_violations", "overrides", "derated_steps"):
        assert fast.summary[key] == ref.summary[key]
    assert fast.summary["derated_wh"] == pytest.approx(ref.summary["derated_wh"], rel=1e-9)
