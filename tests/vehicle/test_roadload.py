"""Tests of drivelines.vehicle.roadload: physical and coast-down road loads, LS fit and RLS."""

import math

import numpy as np
import pytest

from drivelines.errors import ParameterError
from drivelines.vehicle.roadload import (
    LBF_TO_N,
    MPH_TO_MPS,
    CoastdownRoadLoad,
    PhysicalRoadLoad,
    RecursiveLeastSquares,
    RoadLoad,
    RoadLoadRLS,
    coastdown_force,
    fit_coastdown,
)

# ANL-measured coefficients of the BEV baseline (thesis Table 5.13), lbf, lbf/mph, lbf/mph^2
ANL_A, ANL_B, ANL_C = 23.3637, 0.3946, 0.01245


def test_unit_constants_are_exact():
    assert LBF_TO_N == pytest.approx(0.45359237 * 9.80665, rel=1e-15)
    assert MPH_TO_MPS == pytest.approx(1609.344 / 3600.0, rel=1e-15)


def test_epa_conversion_matches_hand_computation():
    rl = CoastdownRoadLoad.from_epa(ANL_A, ANL_B, ANL_C, mass_kg=1300.0)
    # by hand: 23.3637 * 4.44822 = 103.927 N; 0.3946 * 4.44822 / 0.44704 = 3.92642 N/(m/s);
    # 0.01245 * 4.44822 / 0.44704^2 = 0.277117 N/(m/s)^2
    assert rl.a_n == pytest.approx(103.92691535, rel=1e-9)
    assert rl.b_n_per_mps == pytest.approx(3.92642325, rel=1e-8)
    assert rl.c_n_per_mps2 == pytest.approx(0.27711689, rel=1e-8)
    # round trip back to EPA units
    assert rl.to_epa() == pytest.approx((ANL_A, ANL_B, ANL_C), rel=1e-12)
    # the force at 60 mph is the same whichever unit system it is computed in
    v_mph = 60.0
    f_lbf = ANL_A + ANL_B * v_mph + ANL_C * v_mph**2
    assert float(rl.force(v_mph * MPH_TO_MPS)) == pytest.approx(f_lbf * LBF_TO_N, rel=1e-12)


def test_coastdown_grade_term_and_sign_for_reverse():
    rl = CoastdownRoadLoad(100.0, 2.0, 0.3, mass_kg=1000.0, g=10.0)
    assert float(rl.force(10.0)) == pytest.approx(100 + 20 + 30)
    assert float(rl.force(10.0, grade=0.1)) == pytest.approx(
        150 + 1000 * 10 * math.sin(math.atan(0.1))
    )
    assert float(rl.force(-10.0)) == pytest.approx(-150.0)
    assert float(rl.force(0.0)) == pytest.approx(100.0)
    assert rl.force(np.zeros((3, 4)), np.zeros((3, 1))).shape == (3, 4)


def test_physical_roadload_known_points():
    rl = PhysicalRoadLoad(1000.0, f0=0.01, fs=0.0, cd=0.3, frontal_area_m2=2.0, rho=1.2, g=10.0)
    # rolling 0.01*1000*10 = 100 N; drag 0.5*1.2*0.3*2*10^2 = 36 N
    assert float(rl.force(10.0)) == pytest.approx(136.0)
    assert float(rl.rolling(10.0)) == pytest.approx(100.0)
    assert float(rl.drag(10.0)) == pytest.approx(36.0)
    # 10 % grade: eta = atan(0.1), cos = 0.995037, sin = 0.0995037
    assert float(rl.force(10.0, 0.1)) == pytest.approx(99.5037190 + 36.0 + 995.037190, rel=1e-8)
    assert float(rl.force(0.0)) == pytest.approx(100.0)
    assert isinstance(rl, RoadLoad)


def test_physical_roadload_speed_dependent_rolling():
    rl = PhysicalRoadLoad(1300.0, f0=0.0074, fs=0.00027, cd=0.0, frontal_area_m2=0.0)
    v = 20.0
    assert float(rl.force(v)) == pytest.approx((0.0074 + 0.00027 * v) * 1300 * 9.80665)


def test_wind_sign_convention():
    base = dict(mass_kg=1000.0, f0=0.0, fs=0.0, cd=0.3, frontal_area_m2=2.0, rho=1.2)
    still = PhysicalRoadLoad(**base)
    head = PhysicalRoadLoad(**base, wind_mps=-5.0)  # headwind
    tail = PhysicalRoadLoad(**base, wind_mps=15.0)  # tailwind faster than the car
    assert float(still.force(10.0)) == pytest.approx(36.0)
    assert float(head.force(10.0)) == pytest.approx(0.36 * 15**2)
    assert float(tail.force(10.0)) == pytest.approx(-0.36 * 5**2)  # pushes the car


def test_physical_to_coastdown_equivalence():
    rl = PhysicalRoadLoad(1300.0, 0.0074, 0.00027, 0.32, 2.1)
    cd = rl.to_coastdown()
    v = np.linspace(0, 40, 9)
    np.testing.assert_allclose(cd.force(v), rl.force(v), rtol=1e-12)
    # on a slope they differ only by the cos(eta) factor on rolling resistance
    diff = cd.force(v, 0.03) - rl.force(v, 0.03)
    np.testing.assert_allclose(diff, rl.rolling(v) * (1.0 - math.cos(math.atan(0.03))))


def test_coastdown_force_sign():
    # coasting and decelerating at 0.1 m/s^2 on the level: resistance 130 N
    assert float(coastdown_force(1300.0, -0.1)) == pytest.approx(130.0)
    # uphill coasting: part of the deceleration comes from gravity
    f = float(coastdown_force(1300.0, -0.6, grade=0.05, g=10.0))
    assert f == pytest.approx(1300 * 0.6 - 1300 * 10 * math.sin(math.atan(0.05)))


def _synthetic_coastdown(true: CoastdownRoadLoad, noise: float, seed: int, runs: int = 3):
    rng = np.random.default_rng(seed)
    m, dt = true.mass_kg, 0.1
    vs, acc = [], []
    for _ in range(runs):
        v = 30.0
        while v > 3.0:
            a = -float(true.force(v)) / m
            vs.append(v)
            acc.append(a + rng.normal(0.0, noise))
            v += a * dt
    return np.array(vs), np.array(acc)


def test_least_squares_fit_recovers_coefficients():
    true = CoastdownRoadLoad.from_epa(ANL_A, ANL_B, ANL_C, 1300.0)
    v = np.linspace(3, 35, 50)
    a, b, c = fit_coastdown(v, true.force(v))
    assert (a, b, c) == pytest.approx(true.coefficients, rel=1e-9)


def test_rls_converges_on_noisy_coastdown():
    true = CoastdownRoadLoad.from_epa(ANL_A, ANL_B, ANL_C, 1300.0)
    v, acc = _synthetic_coastdown(true, noise=0.01, seed=1)
    est = RoadLoadRLS(1300.0)
    history = est.update_many(v, acc)
    a, b, c = est.coefficients
    assert a == pytest.approx(true.a_n, rel=0.02)
    assert b == pytest.approx(true.b_n_per_mps, rel=0.05)
    assert c == pytest.approx(true.c_n_per_mps2, rel=0.02)
    speeds = np.linspace(5, 30, 6)
    np.testing.assert_allclose(est.to_roadload().force(speeds), true.force(speeds), rtol=0.01)
    # growing-memory RLS with a weak prior equals the batch least-squares solution
    batch = fit_coastdown(v, coastdown_force(1300.0, acc))
    np.testing.assert_allclose(history[-1], batch, rtol=1e-5)
    # and the estimate early on is worse than at the end
    err = np.abs(history[:, 0] - true.a_n)
    assert err[-1] < err[50]


def test_rls_with_forgetting_tracks_a_change():
    m = 1300.0
    before = CoastdownRoadLoad(100.0, 4.0, 0.28, m)
    after = CoastdownRoadLoad(160.0, 4.0, 0.28, m)  # e.g. a soft road surface
    v1, a1 = _synthetic_coastdown(before, noise=0.005, seed=2, runs=2)
    v2, a2 = _synthetic_coastdown(after, noise=0.005, seed=3, runs=2)
    tracker = RoadLoadRLS(m, forgetting=0.995)
    tracker.update_many(np.r_[v1, v2], np.r_[a1, a2])
    speeds = np.linspace(5, 30, 6)
    np.testing.assert_allclose(tracker.to_roadload().force(speeds), after.force(speeds), rtol=0.03)
    growing = RoadLoadRLS(m, forgetting=1.0)
    growing.update_many(np.r_[v1, v2], np.r_[a1, a2])
    assert abs(growing.coefficients[0] - 160.0) > abs(tracker.coefficients[0] - 160.0)


def test_generic_rls_exact_data():
    rls = RecursiveLeastSquares([0.0, 0.0], 1e8)
    for x in np.linspace(-1, 1, 20):
        rls.update([1.0, x], 2.0 - 3.0 * x)
    np.testing.assert_allclose(rls.theta, [2.0, -3.0], atol=1e-6)
    assert rls.n_updates == 20


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(mass_kg=-5, f0=0.01, fs=0, cd=0.3, frontal_area_m2=2), "mass_kg must be > 0, got -5"),
        (dict(mass_kg=1000, f0=-0.01, fs=0, cd=0.3, frontal_area_m2=2), "f0 must be >= 0"),
        (
            dict(mass_kg=1000, f0=0.01, fs=0, cd=float("nan"), frontal_area_m2=2),
            "cd must be finite",
        ),
        (dict(mass_kg=1000, f0=0.01, fs=0, cd=0.3, frontal_area_m2="big"), "must be a number"),
    ],
)
def test_physical_roadload_errors(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        PhysicalRoadLoad(**kwargs)


def test_fit_and_rls_errors():
    with pytest.raises(ParameterError, match="at least 3 distinct speeds"):
        fit_coastdown([1.0, 1.0, 2.0], [1.0, 2.0, 3.0])
    with pytest.raises(ParameterError, match="same length"):
        fit_coastdown([1.0, 2.0, 3.0], [1.0, 2.0])
    with pytest.raises(ParameterError, match="forgetting must be in"):
        RoadLoadRLS(1000.0, forgetting=1.5)
    with pytest.raises(ParameterError, match="positive definite"):
        RecursiveLeastSquares([0.0, 0.0], [1.0, -1.0])
    with pytest.raises(ParameterError, match="mass_kg must be > 0"):
        CoastdownRoadLoad.from_epa(1, 1, 1, mass_kg=0)
