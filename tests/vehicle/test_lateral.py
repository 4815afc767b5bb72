"""Tests of drivelines.vehicle.lateral: the linear single-track model."""

import numpy as np
import pytest
import sympy as sp

from drivelines.errors import ParameterError
from drivelines.vehicle.lateral import (
    bicycle_matrices,
    bicycle_statespace,
    critical_speed,
    steady_state_yaw_gain,
    understeer_gradient,
)

# Spark EV-like data: Appendix A (m, Izz, a1, L); cornering stiffnesses assumed
M, IZZ, A1, L = 1300.0, 965.68, 0.760, 2.375
A2 = L - A1
CF, CR = 80_000.0, 80_000.0


def test_matrices_match_an_independent_symbolic_derivation():
    vy, r, delta, vx, m, izz, a1, a2, cf, cr = sp.symbols(
        "v_y r delta v_x m I_zz a_1 a_2 C_f C_r", real=True
    )
    alpha_f = (vy + a1 * r) / vx - delta
    alpha_r = (vy - a2 * r) / vx
    fyf, fyr = -cf * alpha_f, -cr * alpha_r
    vy_dot = (fyf + fyr) / m - vx * r  # m (dv_y/dt + vx r) = sum F_y
    r_dot = (a1 * fyf - a2 * fyr) / izz
    f = sp.Matrix([vy_dot, r_dot])
    a_sym = f.jacobian([vy, r])
    b_sym = f.jacobian([delta])
    subs = {vx: 17.0, m: M, izz: IZZ, a1: A1, a2: A2, cf: CF, cr: CR}
    a_num = np.array(a_sym.subs(subs).evalf(), dtype=float)
    b_num = np.array(b_sym.subs(subs).evalf(), dtype=float)
    a, b = bicycle_matrices(17.0, M, IZZ, A1, A2, CF, CR)
    np.testing.assert_allclose(a, a_num, rtol=1e-12)
    np.testing.assert_allclose(b, b_num, rtol=1e-12)


def test_thesis_eq_4_98_differs_only_by_the_missing_vx_r_term():
    vx = 20.0
    a, _ = bicycle_matrices(vx, M, IZZ, A1, A2, CF, CR)
    thesis = np.array(
        [
            [-(CF + CR) / (M * vx), (-A1 * CF + A2 * CR) / (M * vx)],
            [-(A1 * CF - A2 * CR) / (IZZ * vx), -(A1**2 * CF + A2**2 * CR) / (IZZ * vx)],
        ]
    )
    diff = a - thesis
    np.testing.assert_allclose(diff, [[0.0, -vx], [0.0, 0.0]], atol=1e-12)


def test_understeer_gradient_value():
    k = understeer_gradient(M, A1, A2, CF, CR)
    assert k == pytest.approx(M * (A2 * CR - A1 * CF) / (L * CF * CR))
    assert k > 0  # front-heavy car with equal axle stiffness understeers


@pytest.mark.parametrize("vx", [5.0, 15.0, 30.0, 45.0])
def test_steady_state_yaw_gain_equals_closed_form(vx):
    a, b = bicycle_matrices(vx, M, IZZ, A1, A2, CF, CR)
    x_ss = -np.linalg.solve(a, b[:, 0])
    k = understeer_gradient(M, A1, A2, CF, CR)
    assert x_ss[1] == pytest.approx(vx / (L + k * vx**2), rel=1e-10)
    assert steady_state_yaw_gain(vx, M, A1, A2, CF, CR) == pytest.approx(x_ss[1], rel=1e-12)


def test_statespace_names_and_dc_gain():
    vx = 25.0
    sys = bicycle_statespace(vx, M, IZZ, A1, A2, CF, CR)
    assert list(sys.state_labels) == ["v_y", "r"]
    assert list(sys.input_labels) == ["delta"]
    assert list(sys.output_labels) == ["r", "a_y"]
    dc = np.asarray(sys.dcgain()).reshape(-1)
    r_gain = steady_state_yaw_gain(vx, M, A1, A2, CF, CR)
    assert dc[0] == pytest.approx(r_gain, rel=1e-10)
    assert dc[1] == pytest.approx(vx * r_gain, rel=1e-10)  # a_y = vx r in steady state
    assert np.all(np.real(sys.poles()) < 0)


def test_neutral_steer():
    cr = CF * A1 / A2  # a1 Cf = a2 Cr
    assert understeer_gradient(M, A1, A2, CF, cr) == pytest.approx(0.0, abs=1e-15)
    for vx in (5.0, 40.0):
        a, b = bicycle_matrices(vx, M, IZZ, A1, A2, CF, cr)
        assert -np.linalg.solve(a, b[:, 0])[1] == pytest.approx(vx / L, rel=1e-10)
    assert critical_speed(M, A1, A2, CF, cr) == float("inf")


def test_oversteer_critical_speed():
    cf, cr = 90_000.0, 30_000.0  # weak rear axle: oversteer
    vcrit = critical_speed(M, A1, A2, cf, cr)
    assert np.isfinite(vcrit)
    a_below, _ = bicycle_matrices(0.9 * vcrit, M, IZZ, A1, A2, cf, cr)
    a_above, _ = bicycle_matrices(1.1 * vcrit, M, IZZ, A1, A2, cf, cr)
    assert np.all(np.real(np.linalg.eigvals(a_below)) < 0)
    assert np.max(np.real(np.linalg.eigvals(a_above))) > 0
    a_at, _ = bicycle_matrices(vcrit, M, IZZ, A1, A2, cf, cr)
    assert np.linalg.det(a_at) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((0.0, M, IZZ, A1, A2, CF, CR), "vx_mps must be finite and > 0, got 0.0"),
        ((10.0, -1.0, IZZ, A1, A2, CF, CR), "mass_kg must be finite and > 0"),
        ((10.0, M, IZZ, A1, A2, float("nan"), CR), "c_alpha_front must be finite"),
    ],
)
def test_errors(args, match):
    with pytest.raises(ParameterError, match=match):
        bicycle_matrices(*args)
