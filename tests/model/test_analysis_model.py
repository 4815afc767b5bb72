"""Controllability/observability verdicts and the numeric views of a compiled model."""

from __future__ import annotations

import casadi as ca
import control
import numpy as np
import pytest
import sympy as sp

from drivelines.model import templates
from drivelines.model.analysis import (
    analyse,
    analyse_exact,
    analyse_symbolic,
    controllability_matrix,
    observability_matrix,
    symbolic_kalman,
)


@pytest.mark.parametrize("name", ["generic", "generic_flexible", "bev", "hybrid_p0p4", "split"])
def test_thesis_models_are_controllable_and_observable(name):
    model = templates.get(name).compile()
    for verdict in (analyse(model), analyse_symbolic(model)):
        assert verdict.controllable and verdict.observable, verdict.summary()
        assert verdict.uncontrollable == [] and verdict.unobservable == []


def test_bevx_apu_speed_is_unobservable_from_vehicle_speed():
    model = templates.get("bevx").compile()
    for verdict in (analyse(model), analyse_symbolic(model)):
        assert verdict.controllable
        assert not verdict.observable and verdict.observability_rank == 1
        assert verdict.unobservable == ["w_ice"]
    assert "w_ice (blocks ice, gen)" in analyse(model).summary()
    # measuring the generator speed makes it observable
    assert analyse(templates.get("bevx").compile(outputs=["gen"])).observable


def test_open_clutch_leaves_the_wheel_uncontrollable():
    verdict = analyse(templates.get("generic").compile({"cl": "open"}))
    assert verdict.uncontrollable == ["w_wh"] and verdict.unobservable == ["w_gm"]


def test_flexible_model_with_a_vanishing_shaft_stiffness_is_weak_then_lost():
    """k_ds = 1e-14 N·m/rad is still a link (exactly controllable) but a weak one; at 1e-30 it
    is below the rank tolerance and the numeric verdict drops the wheel side."""
    model = templates.get("generic_flexible").compile()
    soft = {"k_ds": 1e-14, "c_ds": 0.0}
    verdict = analyse(model, soft)
    assert analyse_exact(model, soft).controllable
    assert verdict.controllable and verdict.weakly_controllable
    assert verdict.controllability_margin < 1e-4
    assert verdict.weak_uncontrollable == ["w_wh", "dtheta_ds"]
    assert "weakly controllable: margin" in verdict.summary()
    lost = analyse(model, {"k_ds": 1e-30, "c_ds": 0.0})
    assert not lost.controllable and lost.uncontrollable == ["w_wh", "dtheta_ds"]


def test_flexible_kalman_matrix_matches_eq_4_33_first_column():
    model = templates.get("generic_flexible").compile()
    Cm, Om = symbolic_kalman(model)
    assert Cm.shape == (3, 3) and Om.shape == (3, 3)
    assert Cm[1, 0] == 0 and Cm[2, 0] == 0
    i_tr, i_fd = sp.Symbol("i_tr", positive=True), sp.Symbol("i_fd", positive=True)
    assert sp.simplify(Cm[0, 0] - model.B[0, 0]) == 0
    assert Cm[0, 0].has(i_tr) and Cm[0, 0].has(i_fd)
    assert sp.simplify(Om[0, 1] - sp.Symbol("r_wh", positive=True)) == 0  # Eq. 4.36 row 1


def test_numeric_kalman_helpers_agree_with_python_control():
    nm = templates.get("generic_flexible").compile().numeric()
    np.testing.assert_allclose(controllability_matrix(nm.A, nm.B), control.ctrb(nm.A, nm.B))
    np.testing.assert_allclose(observability_matrix(nm.A, nm.C), control.obsv(nm.A, nm.C))


def test_to_control_and_discretize():
    model = templates.get("generic_flexible").compile()
    sys_c = model.to_control()
    assert sys_c.ninputs == 2 and sys_c.noutputs == 1 and sys_c.nstates == 3
    assert sys_c.input_labels == ["U_gm", "F_road"]
    # steady state: constant torque against a constant road force settles to a speed
    dc = control.dcgain(sys_c)
    nm = model.numeric()
    x_ss = -np.linalg.solve(nm.A, nm.B[:, 0])
    np.testing.assert_allclose(np.atleast_2d(dc)[0, 0], (nm.C @ x_ss)[0], rtol=1e-9)
    sys_d = model.discretize(0.01)
    assert sys_d.dt == 0.01
    np.testing.assert_allclose(sys_d.A, _expm(nm.A * 0.01), rtol=1e-9)


def _expm(M):
    from scipy.linalg import expm

    return expm(M)


def test_casadi_functions_match_numeric():
    model = templates.get("split").compile()
    funcs = model.casadi_functions()
    nm = model.numeric()
    p = list(nm.parameters.values())
    A, B, H, C, D = (np.array(m) for m in funcs["matrices"](p))
    np.testing.assert_allclose(A, nm.A, rtol=1e-12)
    np.testing.assert_allclose(B, nm.B, rtol=1e-12)
    x, u, l_ = np.array([100.0, 30.0]), np.array([50.0, -10.0, 80.0]), 250.0
    xdot, y = funcs["dynamics"](x, u, l_, p)
    np.testing.assert_allclose(np.array(xdot).ravel(), nm.derivative(x, u, l_), rtol=1e-12)
    np.testing.assert_allclose(np.array(y).ravel(), nm.C @ x, rtol=1e-12)
    assert funcs["dynamics"].name_in() == ["x", "u", "l", "p"]
    assert isinstance(funcs["dynamics"], ca.Function)


def test_speed_of_and_outputs_follow_the_kinematics():
    model = templates.get("split").compile(outputs=["gen", "pg.carrier", "mot"])
    nm = model.numeric()
    g, i = nm.parameters["gamma_pg"], nm.parameters["i_fd"]
    w_ice, w_wh = 250.0, 30.0
    y = nm.C @ np.array([w_ice, w_wh])
    assert y[0] == pytest.approx(nm.parameters["r_wh"] * w_wh)
    assert y[1] == pytest.approx((1 + g) * w_ice - g * i * w_wh)  # Willis: sun speed
    assert y[2] == pytest.approx(w_ice)  # carrier = engine
    assert y[3] == pytest.approx(i * w_wh)  # ring = motor
    expr = model.speed_of("gen")
    assert (
        sp.simplify(
            expr
            - (
                (1 + sp.Symbol("gamma_pg", positive=True)) * sp.Symbol("w_ice")
                - sp.Symbol("gamma_pg", positive=True)
                * sp.Symbol("i_fd", positive=True)
                * sp.Symbol("w_wh")
            )
        )
        == 0
    )
