"""Every template against an independent hand derivation (and the thesis where it is right).

Hand derivations here use Newton's law per component with explicit internal torques (not the
compiler's virtual-work reduction), evaluated at random parameter points; the thesis closed forms
are compared symbolically where they are correct (see docs/errata.md for where they are not).
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from drivelines.model import templates
from drivelines.model.compiler import parameter_symbol as S

RNG = np.random.default_rng(20261212)


def random_params(model, rng=RNG):
    """Each default scaled by a random factor in [0.5, 1.5]; zero defaults drawn in (0.01, 0.2)."""
    return {
        k: (v * rng.uniform(0.5, 1.5) if v else rng.uniform(0.01, 0.2))
        for k, v in model.parameters.items()
    }


def sym(*names):
    return [S(n) for n in names]


# ---------------------------------------------------------------------------------------------
# symbolic equality with the thesis closed forms (where they are right)
# ---------------------------------------------------------------------------------------------


def test_generic_matches_eq_4_13_4_14_symbolically():
    m = templates.get("generic").compile()
    J_wh, m_, r, J_gm, J_tr, J_fd, b_gm, b_tr, i_tr, i_fd = sym(
        "J_wh", "m", "r_wh", "J_gm", "J_tr", "J_fd", "b_gm", "b_tr", "i_tr", "i_fd"
    )
    J_T = J_wh + m_ * r**2 + J_gm * i_tr**2 * i_fd**2 + J_tr * i_fd**2 + J_fd  # Eq. 4.14
    a_r = b_gm * i_tr**2 * i_fd**2 + b_tr * i_fd**2  # Eq. 4.26
    assert m.states == ("w_wh",) and m.inputs == ("U_gm",)
    assert sp.simplify(m.A[0, 0] - (-a_r / J_T)) == 0
    assert sp.simplify(m.B[0, 0] - i_tr * i_fd / J_T) == 0
    assert sp.simplify(m.H[0, 0] - (-r / J_T)) == 0
    assert sp.simplify(m.C[0, 0] - r) == 0  # Eq. 4.29


def test_bev_matches_eq_4_37_symbolically():
    m = templates.get("bev").compile()
    J_wh, m_, r, J_mot, J_tr, J_fd, b_mot, b_tr, i_tr, i_fd = sym(
        "J_wh", "m", "r_wh", "J_mot", "J_tr", "J_fd", "b_mot", "b_tr", "i_tr", "i_fd"
    )
    J_bev = J_wh + m_ * r**2 + J_mot * i_tr**2 * i_fd**2 + J_tr * i_fd**2 + J_fd
    a_bev = b_mot * i_tr**2 * i_fd**2 + b_tr * i_fd**2
    assert sp.simplify(m.A[0, 0] + a_bev / J_bev) == 0
    assert sp.simplify(m.B[0, 0] - i_tr * i_fd / J_bev) == 0
    assert sp.simplify(m.H[0, 0] + r / J_bev) == 0


def test_hybrid_p0p4_matches_appendix_b_with_errata():
    """Appendix B's J_HEV; a_HEV plus the missing b_em3 term; u including U_em4 (errata)."""
    m = templates.get("hybrid_p0p4").compile()
    (
        J_wh,
        m_,
        r,
        i_bl,
        i_tr,
        i_fd,
        J_em0,
        J_em1,
        J_ice,
        J_em2,
        J_tr,
        J_em3,
        J_em4,
        J_fd,
        b_em0,
        b_em1,
        b_ice,
        b_em2,
        b_tr,
        b_em3,
        b_em4,
    ) = sym(
        "J_wh",
        "m",
        "r_wh",
        "i_bl",
        "i_tr",
        "i_fd",
        "J_em0",
        "J_em1",
        "J_ice",
        "J_em2",
        "J_tr",
        "J_em3",
        "J_em4",
        "J_fd",
        "b_em0",
        "b_em1",
        "b_ice",
        "b_em2",
        "b_tr",
        "b_em3",
        "b_em4",
    )
    J_hev = (
        J_wh
        + m_ * r**2
        + J_em0 * i_bl**2 * i_tr**2 * i_fd**2
        + J_em1 * i_tr**2 * i_fd**2
        + J_ice * i_tr**2 * i_fd**2
        + J_em2 * i_tr**2 * i_fd**2
        + J_tr * i_fd**2
        + J_em3 * i_fd**2
        + J_em4
        + J_fd
    )
    a_hev = (
        b_em0 * i_bl**2 * i_tr**2 * i_fd**2
        + b_em1 * i_tr**2 * i_fd**2
        + b_ice * i_tr**2 * i_fd**2
        + b_em2 * i_tr**2 * i_fd**2
        + b_tr * i_fd**2
        + b_em3 * i_fd**2
        + b_em4
    )
    gains = {
        "U_ice": i_tr * i_fd,
        "U_em0": i_bl * i_tr * i_fd,
        "U_em1": i_tr * i_fd,
        "U_em2": i_tr * i_fd,
        "U_em3": i_fd,
        "U_em4": 1,
    }
    assert set(m.inputs) == set(gains)
    assert sp.simplify(m.A[0, 0] + a_hev / J_hev) == 0
    for k, u in enumerate(m.inputs):
        assert sp.simplify(m.B[0, k] - gains[u] / J_hev) == 0, u
    assert sp.simplify(m.H[0, 0] + r / J_hev) == 0


def test_hybrid_open_clutch_splits_off_the_engine_group():
    m = templates.get("hybrid_p0p4").compile({"cl": "open"})
    assert m.states == ("w_ice", "w_wh")
    nm = m.numeric()
    ice, wh = m.states.index("w_ice"), m.states.index("w_wh")
    # engine, P0 and P1 machines drive only the engine speed; P2..P4 only the wheel
    for u in ("U_ice", "U_em0", "U_em1"):
        assert nm.B[wh, m.inputs.index(u)] == 0 and nm.B[ice, m.inputs.index(u)] > 0
    for u in ("U_em2", "U_em3", "U_em4"):
        assert nm.B[ice, m.inputs.index(u)] == 0 and nm.B[wh, m.inputs.index(u)] > 0


def test_split_beta_reduction_matches_eq_4_46_symbolically():
    m = templates.get("split").compile(reduction="beta")
    J_wh, m_, r, J_mot, J_ice, J_fd, b_mot, b_ice, i_fd, g, beta = sym(
        "J_wh", "m", "r_wh", "J_mot", "J_ice", "J_fd", "b_mot", "b_ice", "i_fd", "gamma_pg", "beta"
    )
    i_cr = g / (1 + g)  # Eq. 4.43: ring share of carrier torque
    J_sh = J_wh + m_ * r**2 + J_mot * i_fd**2 + J_ice * i_cr * i_fd**2 * beta + J_fd
    a_sh = b_mot * i_fd**2 + b_ice * i_cr * i_fd**2 * beta
    assert m.states == ("w_wh",) and m.inputs == ("U_ice", "U_mot")
    assert sp.simplify(m.A[0, 0] + a_sh / J_sh) == 0
    assert sp.simplify(m.B[0, m.inputs.index("U_mot")] - i_fd / J_sh) == 0
    assert sp.simplify(m.B[0, m.inputs.index("U_ice")] - i_fd * i_cr / J_sh) == 0
    assert sp.simplify(m.H[0, 0] + r / J_sh) == 0


def test_split_electric_drive_matches_eq_4_45():
    """Clutch open: the wheel equation is Eq. 4.45; engine and generator are separate states."""
    m = templates.get("split").compile({"cl": "open"})
    J_wh, m_, r, J_mot, J_fd, b_mot, i_fd = sym(
        "J_wh", "m", "r_wh", "J_mot", "J_fd", "b_mot", "i_fd"
    )
    J1 = J_wh + m_ * r**2 + J_mot * i_fd**2 + J_fd  # Eq. 4.45 (+ J_fd, which the model carries)
    k = m.states.index("w_wh")
    assert sp.simplify(m.A[k, k] + b_mot * i_fd**2 / J1) == 0
    assert sp.simplify(m.B[k, m.inputs.index("U_mot")] - i_fd / J1) == 0
    assert set(m.states) == {"w_ice", "w_gen", "w_wh"}


# ---------------------------------------------------------------------------------------------
# numeric comparison with hand derivations at random parameter points
# ---------------------------------------------------------------------------------------------


def flexible_hand(p):
    """Generic driveline, flexible driveshaft, states (w_tr, w_wh, twist) by Newton per part."""
    J1 = p["J_gm"] * p["i_tr"] ** 2 + p["J_tr"] + p["J_fd"] / p["i_fd"] ** 2  # at the tr shaft
    b1 = p["b_gm"] * p["i_tr"] ** 2 + p["b_tr"]
    J2 = p["J_wh"] + p["m"] * p["r_wh"] ** 2
    k, c, i = p["k_ds"], p["c_ds"], p["i_fd"]
    # shaft torque T = k*tw + c*(w_tr/i - w_wh) acts on the fd output (reflected 1/i to tr)
    A = np.array(
        [
            [-(b1 + c / i**2) / J1, c / (i * J1), -k / (i * J1)],
            [c / (i * J2), -c / J2, k / J2],
            [1 / i, -1, 0],
        ]
    )
    B = np.array([[p["i_tr"] / J1], [0], [0]])
    H = np.array([[0], [-p["r_wh"] / J2], [0]])
    return A, B, H


@pytest.mark.parametrize("seed", range(5))
def test_generic_flexible_against_hand_derivation(seed):
    model = templates.get("generic_flexible").compile()
    assert model.states == ("w_tr", "w_wh", "dtheta_ds")  # Eq. 4.15
    p = random_params(model, np.random.default_rng(seed))
    nm = model.numeric(p)
    A, B, H = flexible_hand(nm.parameters)
    np.testing.assert_allclose(nm.A, A, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(nm.B, B, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(nm.H, H, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(nm.C, [[0, p["r_wh"], 0]], rtol=1e-12)  # Eq. 4.30


def test_generic_flexible_vs_thesis_eq_4_27_rows_2_3_and_corrected_row_1():
    """Eq. 4.27 prints +k_ds/J_1 in row 1; Eq. 4.18 (and physics) give -k_ds/J_1 (errata)."""
    model = templates.get("generic_flexible").compile()
    p = model.numeric(random_params(model)).parameters
    nm = model.numeric(p)
    i = p["i_fd"]
    # thesis J_1 (Eq. 4.20) is the upstream inertia multiplied by i_fd; Eq. 4.18 divides by it
    J1 = p["J_gm"] * p["i_tr"] ** 2 * i + p["J_tr"] * i + p["J_fd"] / i
    J2 = p["J_wh"] + p["m"] * p["r_wh"] ** 2
    a_f = p["b_gm"] * p["i_tr"] ** 2 * i + p["b_tr"] * i + p["c_ds"] / i  # Eq. 4.28
    thesis = np.array(
        [
            [-a_f / J1, p["c_ds"] / J1, -p["k_ds"] / J1],
            [p["c_ds"] / (J2 * i), -p["c_ds"] / J2, p["k_ds"] / J2],
            [1 / i, -1, 0],
        ]
    )
    np.testing.assert_allclose(nm.A, thesis, rtol=1e-10)
    np.testing.assert_allclose(nm.B[:, 0], [p["i_tr"] * i / J1, 0, 0], rtol=1e-10)


def split_hand(p):
    """Power split, clutch engaged: Newton per shaft with the planetary tooth torque unknown.

    Unknowns: dw_ice, dw_wh, dw_gen, tau_s (torque the generator shaft puts into the sun).
    Massless ideal planetary: tau_c = -(1+g) tau_s, tau_r = g tau_s (virtual work with
    w_s = (1+g) w_c - g w_r).
    Returns the columns of d/dt (w_ice, w_wh) for the unit of each input.
    """
    g, i = p["gamma_pg"], p["i_fd"]
    Jw = p["J_mot"] * i**2 + p["J_fd"] + p["J_wh"] + p["m"] * p["r_wh"] ** 2

    def accel(w_ice, w_wh, U_ice, U_gen, U_mot, F):
        w_gen = (1 + g) * w_ice - g * i * w_wh
        # rows: ice, wheel, gen, kinematics; columns: dw_ice, dw_wh, dw_gen, tau_s
        M = np.array(
            [
                [p["J_ice"], 0, 0, -(1 + g)],
                [0, Jw, 0, i * g],
                [0, 0, p["J_gen"], 1],
                [(1 + g), -g * i, -1, 0],
            ]
        )
        rhs = np.array(
            [
                U_ice - p["b_ice"] * w_ice,
                i * (U_mot - p["b_mot"] * i * w_wh) - p["r_wh"] * F,
                U_gen - p["b_gen"] * w_gen,
                0.0,
            ]
        )
        sol = np.linalg.solve(M, rhs)
        return sol[:2]

    A = np.column_stack([accel(1, 0, 0, 0, 0, 0), accel(0, 1, 0, 0, 0, 0)])
    B = np.column_stack([accel(0, 0, 1, 0, 0, 0), accel(0, 0, 0, 1, 0, 0), accel(0, 0, 0, 0, 1, 0)])
    H = accel(0, 0, 0, 0, 0, 1)[:, None]
    return A, B, H


@pytest.mark.parametrize("seed", range(5))
def test_split_two_dof_against_newton_with_tooth_forces(seed):
    model = templates.get("split").compile({"cl": "engaged"})
    assert model.states == ("w_ice", "w_wh") and model.inputs == ("U_ice", "U_gen", "U_mot")
    nm = model.numeric(random_params(model, np.random.default_rng(100 + seed)))
    A, B, H = split_hand(nm.parameters)
    np.testing.assert_allclose(nm.A, A, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(nm.B, B, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(nm.H, H, rtol=1e-9, atol=1e-14)


def test_split_beta_reduction_equals_two_dof_with_generator_holding_the_ratio():
    """The one-state model = the 2-DOF model with U_gen chosen so w_ice = beta*w_mot holds,
    when the generator inertia is negligible (the thesis neglects it)."""
    full = templates.get("split").compile()
    red = templates.get("split").compile(reduction="beta")
    p = random_params(full, np.random.default_rng(7))
    p["J_gen"], p["b_gen"] = 1e-9, 0.0
    beta = 1.3
    nf = full.numeric(p)
    nr = red.numeric({**{k: v for k, v in p.items() if k in red.parameters}, "beta": beta})
    i = p["i_fd"]
    w_wh, U_ice, U_mot, F = 20.0, 60.0, 40.0, 300.0
    x = np.array([beta * i * w_wh, w_wh])  # w_ice = beta * w_mot, w_mot = i_fd * w_wh
    # choose U_gen so that d/dt(w_ice - beta*i*w_wh) = 0
    c = np.array([1.0, -beta * i])
    base = nf.A @ x + nf.B @ np.array([U_ice, 0, U_mot]) + nf.H[:, 0] * F
    U_gen = -(c @ base) / (c @ nf.B[:, 1])
    xdot = base + nf.B[:, 1] * U_gen
    xr = nr.A @ [w_wh] + nr.B @ np.array([U_ice, U_mot]) + nr.H[:, 0] * F
    np.testing.assert_allclose(xdot[1], xr[0], rtol=1e-6)


def bevx_hand(p):
    Jw = (
        p["J_mot"] * (p["i_tr"] * p["i_fd"]) ** 2
        + p["J_tr"] * p["i_fd"] ** 2
        + p["J_fd"]
        + p["J_wh"]
        + p["m"] * p["r_wh"] ** 2
    )
    bw = p["b_mot"] * (p["i_tr"] * p["i_fd"]) ** 2 + p["b_tr"] * p["i_fd"] ** 2
    Ja = p["J_ice"] + p["J_gen"]
    A = np.diag([-bw / Jw, -(p["b_ice"] + p["b_gen"]) / Ja])
    B = np.array([[p["i_tr"] * p["i_fd"] / Jw, 0, 0], [0, 1 / Ja, 1 / Ja]])
    return A, B


def test_bevx_against_hand_derivation_and_eq_4_38():
    model = templates.get("bevx").compile()
    assert model.states == ("w_wh", "w_ice") and model.inputs == ("U_mot", "U_ice", "U_gen")
    nm = model.numeric(random_params(model))
    A, B = bevx_hand(nm.parameters)
    np.testing.assert_allclose(nm.A, A, rtol=1e-10)
    np.testing.assert_allclose(nm.B, B, rtol=1e-10)
    # the wheel row is the BEV model: Eq. 4.38 = Eq. 4.37
    bev = (
        templates.get("bev")
        .compile()
        .numeric(
            {
                k: v
                for k, v in nm.parameters.items()
                if k in templates.get("bev").compile().parameters
            }
        )
    )
    np.testing.assert_allclose(nm.A[0, 0], bev.A[0, 0], rtol=1e-12)


@pytest.mark.parametrize("gear", [1, 2, 3, 4, 5])
def test_transmission_mode_sets_the_ratio(gear):
    model = templates.get("generic").compile({"tr": gear})
    nm = model.numeric()
    assert nm.parameters["i_tr"] == templates.FIVE_SPEED[gear - 1]
    assert nm.speed_ratio("gm") == pytest.approx(templates.FIVE_SPEED[gear - 1] * 3.87)


def test_appendix_defaults_are_used():
    p = templates.get("bev").compile().parameters
    assert p["J_mot"] == 0.2 and p["J_fd"] == 0.2 and p["J_wh"] == 0.6
    assert p["i_fd"] == 3.87 and p["m"] == 1300 and p["r_wh"] == pytest.approx(0.594 / 2)
