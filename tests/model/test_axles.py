"""Two driven axles: several wheel blocks rolling without slip on one body (docs/axles.md).

The compiled AWD model is checked against a Newton-Euler derivation written here by hand
(explicit half-shaft torques, tyre forces eliminated through the body equation), and for the
invariances that must hold: splitting one wheel block into two, attaching the road load to
either wheel, unequal radii, power balance; plus the error paths.
"""

from __future__ import annotations

import dataclasses
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from _shared import run_cli
from drivelines.cli import main as drivelines_main
from drivelines.errors import ParameterError, TopologyError
from drivelines.model.blocks import Clutch, Gear, Mover, Shaft, Transmission, Wheel
from drivelines.model.toml_file import load_topology
from drivelines.model.topology import Topology

ROOT = Path(__file__).resolve().parents[2]
AWD_FILE = ROOT / "examples" / "topologies" / "awd_dual_motor.toml"
RTOL = 1e-9


def awd(*, flexible=True, rear_first=False, r_f=0.33, r_r=0.33) -> Topology:
    """The dual-motor AWD of examples/topologies/awd_dual_motor.toml in the Python DSL."""
    t = Topology("awd_dual_motor")
    front = [
        Mover("motf", J=0.045, b=0.001, role="motor"),
        Gear("gf", ratio=9.3, J=0.03, b=0.002),
        Shaft("hsf", k=15000.0, c=20.0) if flexible else Shaft("hsf"),
        Wheel("whf", radius=r_f, mass=1120, J=1.6, b=0.01),
    ]
    rear = [
        Mover("motr", J=0.065, b=0.001, role="motor"),
        Gear("gr", ratio=9.0, J=0.03, b=0.002),
        Shaft("hsr", k=18000.0, c=25.0) if flexible else Shaft("hsr"),
        Wheel("whr", radius=r_r, mass=1030, J=1.6, b=0.01),
    ]
    for blk in (rear + front) if rear_first else (front + rear):
        t.add(blk)
    t.chain("motf", "gf", "hsf", "whf")
    t.chain("motr", "gr", "hsr", "whr")
    return t


def random_point(model, rng) -> dict[str, float]:
    """Every parameter scaled by a random factor in [0.5, 2] (ratios, radii, masses alike)."""
    return {k: v * float(rng.uniform(0.5, 2.0)) for k, v in model.parameters.items()}


def newton_euler(p: dict[str, float]):
    """A, B, H, C of the flexible AWD by hand, states (w_motf, w_whf, w_motr, th_f, th_r).

    Motor + gear of each axle: (J_mot + J_g/i^2) w_mot' = U - (b_mot + b_g/i^2) w_mot - T/i with
    the half-shaft torque T = k th + c th', th' = w_mot/i - w_wheel.  Wheels:
    J_w w_w' = T - b_w w_w - r F_x (F_x the tyre force on the body).  Body:
    (m_f + m_r) v' = F_xf + F_xr - F_road with v = r_f w_f = r_r w_r.  Eliminating F_x:
    (J_wf + J_wr (r_f/r_r)^2 + m r_f^2) w_f' = T_f + (r_f/r_r) T_r
        - (b_wf + b_wr (r_f/r_r)^2) w_f - r_f F_road.
    """
    q = {
        ax: dict(
            J=p[f"J_mot{ax}"] + p[f"J_g{ax}"] / p[f"i_g{ax}"] ** 2,
            b=p[f"b_mot{ax}"] + p[f"b_g{ax}"] / p[f"i_g{ax}"] ** 2,
            i=p[f"i_g{ax}"],
            k=p[f"k_hs{ax}"],
            c=p[f"c_hs{ax}"],
        )
        for ax in "fr"
    }
    rho = p["r_whf"] / p["r_whr"]  # w_r = rho * w_f
    Jw = p["J_whf"] + p["J_whr"] * rho**2 + (p["m_whf"] + p["m_whr"]) * p["r_whf"] ** 2
    bw = p["b_whf"] + p["b_whr"] * rho**2
    # th' rows over (w_motf, w_whf, w_motr)
    dth = {"f": np.array([1 / q["f"]["i"], -1.0, 0.0]), "r": np.array([0.0, -rho, 1 / q["r"]["i"]])}
    A, B, H = np.zeros((5, 5)), np.zeros((5, 2)), np.zeros((5, 1))
    # T = k th + c th' acts on the motor as -T/i and on the first wheel's speed as T (front) or
    # rho T (rear, by virtual power: T w_r = rho T w_f)
    for ax, (row, col_th, inp) in {"f": (0, 3, 0), "r": (2, 4, 1)}.items():
        J, b, i, k, c = (q[ax][key] for key in "Jbikc")
        A[row, row] -= b / J
        A[row, :3] -= c * dth[ax] / (J * i)
        A[row, col_th] -= k / (J * i)
        B[row, inp] = 1 / J
        lever = 1.0 if ax == "f" else rho
        A[1, :3] += lever * c * dth[ax] / Jw
        A[1, col_th] += lever * k / Jw
        A[3 if ax == "f" else 4, :3] = dth[ax]
    A[1, 1] -= bw / Jw
    H[1, 0] = -p["r_whf"] / Jw
    C = np.array([[0.0, p["r_whf"], 0.0, 0.0, 0.0]])
    return A, B, H, C


def permute(model, order):
    """Index of each reference state (by name) in the model's state vector."""
    return [model.states.index(s) for s in order]


REF_STATES = ("w_motf", "w_whf", "w_motr", "dtheta_hsf", "dtheta_hsr")


def test_awd_matches_newton_euler_at_random_points():
    model = awd().compile()
    assert set(model.states) == set(REF_STATES) and model.inputs == ("U_motf", "U_motr")
    idx = permute(model, REF_STATES)
    rng = np.random.default_rng(8)
    for _ in range(5):
        p = random_point(model, rng)
        nm = model.numeric(p)
        A, B, H, C = newton_euler(p)
        np.testing.assert_allclose(nm.A[np.ix_(idx, idx)], A, rtol=RTOL, atol=1e-12)
        np.testing.assert_allclose(nm.B[idx], B, rtol=RTOL, atol=1e-15)
        np.testing.assert_allclose(nm.H[idx], H, rtol=RTOL, atol=1e-15)
        np.testing.assert_allclose(nm.C[:, idx], C, rtol=RTOL, atol=1e-15)


def test_parameters_states_and_wheels():
    model = awd().compile()
    assert model.wheel == "whf" and model.wheels == ("whf", "whr")
    assert model.states == ("w_motf", "w_whf", "w_motr", "dtheta_hsf", "dtheta_hsr")
    p = model.parameters
    assert p["m_whf"] == 1120 and p["m_whr"] == 1030 and "m" not in p
    assert p["r_whf"] == p["r_whr"] == 0.33
    # the vehicle's translational inertia is the whole mass on the body, at the first wheel
    nm = model.numeric()
    w = model.states.index("w_whf")
    assert nm.mass_matrix[1, 1] == pytest.approx(1.6 + 1.6 + 2150 * 0.33**2, rel=RTOL)
    assert nm.C[0, w] == pytest.approx(0.33)


def test_single_wheel_models_keep_their_parameters():
    t = Topology("one")
    t.add(Mover("mot", J=0.2))
    t.add(Gear("fd", ratio=3.87, J=0.2))
    t.add(Wheel("wh", radius=0.297, mass=1300, J=0.6))
    model = t.chain("mot", "fd", "wh").compile()
    assert model.wheels == ("wh",) and model.wheel == "wh"
    assert model.parameters["m"] == 1300 and "m_wh" not in model.parameters


@pytest.mark.parametrize("flexible", [False, True])
def test_splitting_one_wheel_block_gives_the_same_model(flexible):
    """One wheel (J, b, m) fed by both axles == front + rear blocks with shares summing up."""
    split = awd(flexible=flexible).compile()
    t = Topology("lumped")
    for blk in (
        Mover("motf", J=0.045, b=0.001),
        Gear("gf", ratio=9.3, J=0.03, b=0.002),
        Shaft("hsf", k=15000.0, c=20.0) if flexible else Shaft("hsf"),
        Mover("motr", J=0.065, b=0.001),
        Gear("gr", ratio=9.0, J=0.03, b=0.002),
        Shaft("hsr", k=18000.0, c=25.0) if flexible else Shaft("hsr"),
        Wheel("wh", radius=0.33, mass=2150, J=3.2, b=0.02),
    ):
        t.add(blk)
    lumped = t.chain("motf", "gf", "hsf", "wh").chain("motr", "gr", "hsr", "wh").compile()
    assert len(lumped.states) == len(split.states) == (5 if flexible else 1)
    order = [s.replace("w_wh", "w_whf") for s in lumped.states]
    idx = permute(split, order)
    rng = np.random.default_rng(1)
    for _ in range(3):
        p = random_point(split, rng)
        p["r_whr"] = p["r_whf"]
        q = {k: v for k, v in p.items() if not k.endswith(("_whf", "_whr"))}
        q.update(
            r_wh=p["r_whf"],
            m=p["m_whf"] + p["m_whr"],
            J_wh=p["J_whf"] + p["J_whr"],
            b_wh=p["b_whf"] + p["b_whr"],
        )
        a, b = split.numeric(p), lumped.numeric(q)
        for X, Y in (
            (a.A[np.ix_(idx, idx)], b.A),
            (a.B[idx], b.B),
            (a.H[idx], b.H),
            (a.C[:, idx], b.C),
        ):
            np.testing.assert_allclose(X, Y, rtol=RTOL, atol=1e-12)


def markov(nm, k_max):
    """C A^k [B H] for k < k_max: the input/road -> v_veh response, free of the state basis
    (inputs in the order U_motf, U_motr whatever the declaration order)."""
    BH = np.hstack([nm.B[:, [nm.inputs.index("U_motf"), nm.inputs.index("U_motr")]], nm.H])
    out, X = [], BH
    for _ in range(k_max):
        out.append(nm.C @ X)
        X = nm.A @ X
    return np.array(out)


@pytest.mark.parametrize("flexible", [False, True])
def test_road_load_does_not_depend_on_the_wheel_it_is_attached_to(flexible):
    """Declaring the rear wheel first puts F_road (and the state) on it: same vehicle."""
    front = awd(flexible=flexible, r_f=0.30, r_r=0.36).compile()
    rear = awd(flexible=flexible, rear_first=True, r_f=0.30, r_r=0.36).compile()
    assert front.wheel == "whf" and rear.wheel == "whr"
    assert "w_whr" in rear.states and "w_whf" not in rear.states
    # h = -r_k N_k^T is the same vector whichever wheel k carries it
    for m in (front, rear):
        rf, rr = m.symbols["r_whf"], m.symbols["r_whr"]
        diff = (rf * m.port_rows["whf"] - rr * m.port_rows["whr"]).applyfunc(sp.simplify)
        assert diff == sp.zeros(*diff.shape)
    a, b = front.numeric(), rear.numeric()
    scale = np.abs(markov(a, len(front.states))).max(axis=(1, 2), keepdims=True)
    np.testing.assert_allclose(
        markov(a, len(front.states)) / scale,
        markov(b, len(rear.states)) / scale,
        rtol=1e-9,
        atol=1e-12,
    )


def test_unequal_radii_give_one_vehicle_speed():
    model = awd(r_f=0.31, r_r=0.35).compile()
    rng = np.random.default_rng(3)
    p = random_point(model, rng)
    nm = model.numeric(p)
    for _ in range(5):
        x = rng.normal(size=len(model.states))
        v = float(nm.C[0] @ x)
        w_f, w_r = nm.speed_map["whf"] @ x[:3], nm.speed_map["whr"] @ x[:3]
        assert v == pytest.approx(p["r_whf"] * w_f, rel=RTOL)
        assert v == pytest.approx(p["r_whr"] * w_r, rel=RTOL)
    # the symbolic rear wheel speed is r_f/r_r times the front one
    s = model.symbols
    w = model.states.index("w_whf")
    assert sp.simplify(model.speed_rows["whr"][w] - s["r_whf"] / s["r_whr"]) == 0


def test_power_balance():
    """dE/dt = sum U w_mot - F_road v - losses, E from the hand-written energies."""
    model = awd(r_f=0.31, r_r=0.35).compile()
    rng = np.random.default_rng(5)
    p = random_point(model, rng)
    nm = model.numeric(p)
    i = {s: k for k, s in enumerate(model.states)}
    for _ in range(5):
        x, u, F = rng.normal(size=5), rng.normal(size=2) * 100, float(rng.normal() * 500)
        xd = nm.derivative(x, u, F)
        wm = {ax: x[i[f"w_mot{ax}"]] for ax in "fr"}
        wwf = x[i["w_whf"]]
        ww = {"f": wwf, "r": p["r_whf"] / p["r_whr"] * wwf}
        v = p["r_whf"] * wwf
        speeds = {f"mot{ax}": wm[ax] for ax in "fr"} | {
            f"g{ax}": wm[ax] / p[f"i_g{ax}"] for ax in "fr"
        }
        speeds |= {f"wh{ax}": ww[ax] for ax in "fr"}
        rates = dict(zip(model.states, xd, strict=True))
        accel = {f"mot{ax}": rates[f"w_mot{ax}"] for ax in "fr"}
        accel |= {f"g{ax}": rates[f"w_mot{ax}"] / p[f"i_g{ax}"] for ax in "fr"}
        accel |= {"whf": rates["w_whf"], "whr": p["r_whf"] / p["r_whr"] * rates["w_whf"]}
        dE = sum(p[f"J_{n}"] * speeds[n] * accel[n] for n in speeds)
        dE += (p["m_whf"] + p["m_whr"]) * v * p["r_whf"] * rates["w_whf"]
        dE += sum(p[f"k_hs{ax}"] * x[i[f"dtheta_hs{ax}"]] * rates[f"dtheta_hs{ax}"] for ax in "fr")
        losses = sum(p[f"b_{n}"] * speeds[n] ** 2 for n in speeds)
        losses += sum(p[f"c_hs{ax}"] * rates[f"dtheta_hs{ax}"] ** 2 for ax in "fr")
        power = u[0] * wm["f"] + u[1] * wm["r"] - F * v - losses
        assert dE == pytest.approx(power, rel=1e-9, abs=1e-9 * (abs(power) + 1))


def exact_ranks(model):
    """Kalman ranks in exact rational arithmetic at the model's default point."""
    subs = {
        model.symbols[k]: sp.Rational(Fraction(v).limit_denominator(10**6))
        for k, v in model.parameters.items()
    }
    A, B, C = (X.subs(subs) for X in (model.A, model.B, model.C))
    n = A.shape[0]
    ctrb = sp.Matrix.hstack(*[A**k * B for k in range(n)])
    obsv = sp.Matrix.vstack(*[C * A**k for k in range(n)])
    return n, ctrb.rank(), obsv.rank()


def test_toml_awd_file_is_controllable_and_observable_exactly():
    model = load_topology(AWD_FILE).compile()
    assert model.states == ("w_motf", "w_whf", "w_motr", "dtheta_hsf", "dtheta_hsr")
    assert exact_ranks(model) == (5, 5, 5)


def test_toml_and_dsl_give_the_same_model():
    a, b = load_topology(AWD_FILE).compile(), awd().compile()
    assert (a.states, a.inputs, a.outputs, a.parameters) == (
        b.states,
        b.inputs,
        b.outputs,
        b.parameters,
    )
    for X, Y in ((a.A, b.A), (a.B, b.B), (a.H, b.H), (a.C, b.C)):
        assert (X - Y).applyfunc(sp.simplify) == sp.zeros(*X.shape)


def test_cli_show_prints_the_awd_model(capsys):
    code, out, err = run_cli(capsys, "show", str(AWD_FILE), main=drivelines_main)
    assert code == 0, err
    assert "states  x = [w_motf, w_whf, w_motr, dtheta_hsf, dtheta_hsr]" in out
    assert "v_veh = r_whf*w_whf" in out


def test_cli_rejects_a_non_positive_mass_share(capsys):
    code, _, err = run_cli(
        capsys, "show", str(AWD_FILE), "--param", "m_whr=0", main=drivelines_main
    )
    assert code == 2 and "parameter 'm_whr': must be > 0" in err


# -- a mechanical link between the axles: the rolling constraint closes a kinematic loop -----
def transfer_case(i_r=3.0, r_r=0.30) -> Topology:
    """One engine drives both axles through two gears (a locked centre, no differential)."""
    t = Topology("4wd")
    for blk in (
        Mover("ice", J=0.2),
        Gear("gf", ratio=3.0, J=0.05),
        Gear("gr", ratio=i_r, J=0.05),
        Wheel("whf", radius=0.30, mass=900, J=1.0),
        Wheel("whr", radius=r_r, mass=700, J=1.0),
    ):
        t.add(blk)
    return t.chain("ice", "gf", "whf").chain("ice", "gr", "whr")


def test_consistent_transfer_case_is_one_rigid_body():
    model = transfer_case().compile()
    assert model.states == ("w_whf",)
    assert model.numeric().mass_matrix[0, 0] == pytest.approx(
        0.2 * 9 + 0.05 + 0.05 + 1.0 + 1.0 + 1600 * 0.09, rel=RTOL
    )
    # changing a radius alone breaks the loop; changing the gear with it keeps it
    with pytest.raises(ParameterError, match=r"parameters break a kinematic loop"):
        model.numeric({"r_whr": 0.36})
    model.numeric({"r_whr": 0.36, "i_gr": 3.6})


def test_inconsistent_transfer_case_is_over_constrained():
    with pytest.raises(
        TopologyError,
        match=r"over-constrained kinematics at the rolling "
        r"constraint of wheels 'whf' and 'whr'",
    ):
        transfer_case(r_r=0.33).compile()


# -- validation ---------------------------------------------------------------------------------
def test_wheel_connected_to_nothing_is_named():
    t = awd()
    t2 = Topology("awd_loose")
    for blk in t.blocks.values():
        t2.add(blk)
    t2.chain("motf", "gf", "hsf", "whf").chain("motr", "gr", "hsr")
    with pytest.raises(TopologyError, match=r"wheel 'whr' is not connected to anything"):
        t2.compile()


def test_wheel_without_a_driven_path_is_named():
    t = Topology("awd_undriven")
    for blk in (
        Mover("motf", J=0.05),
        Gear("gf", ratio=9.0),
        Shaft("hsr", J=0.1),
        Wheel("whf", radius=0.33, mass=1100, J=1.6),
        Wheel("whr", radius=0.33, mass=1000),
    ):
        t.add(blk)
    t.chain("motf", "gf", "whf").connect("hsr", "whr")
    with pytest.raises(
        TopologyError,
        match=r"wheel 'whr' has no driven path: no mover reaches "
        r"it \(its group: hsr, whr\)",
    ):
        t.compile()


def test_mover_reaching_no_wheel_is_named():
    t = awd()
    t.add(Mover("ice", J=0.1))
    t.add(Mover("gen", J=0.1))
    t.connect("ice", "gen")
    with pytest.raises(TopologyError, match=r"mover 'ice' cannot reach a wheel \(whf, whr\)"):
        t.compile()


def test_zero_wheels_still_asks_for_a_wheel():
    t = Topology("none")
    t.add(Mover("mot", J=0.2))
    t.add(Gear("fd", ratio=3.0, J=0.1))
    t.chain("mot", "fd")
    with pytest.raises(TopologyError, match=r"has no wheel: add a block of kind 'wheel'"):
        t.compile()
    with pytest.raises(TopologyError, match=r"has no wheel"):
        t.wheel()


def test_wheel_share_must_be_positive():
    t = awd()
    bad = Topology("awd_bad")
    for name, blk in t.blocks.items():
        bad.add(dataclasses.replace(blk, mass=0) if name == "whr" else blk)
    for c in t.connections:
        bad.connect(c.source, c.target)
    with pytest.raises(TopologyError, match=r"wheel 'whr': mass must be > 0, got 0"):
        bad.compile()


def test_symmetric_awd_hides_the_antisymmetric_shuffle_from_the_vehicle_speed():
    """Identical axles: the mode where the axles twist against each other leaves v unchanged,
    so v_veh observes 3 of 5 directions (exact rank); the asymmetric example observes all 5."""
    t = awd()
    sym = Topology("awd_symmetric")
    same = {
        "motr": {"J": 0.045},
        "gr": {"ratio": 9.3},
        "hsr": {"k": 15000.0, "c": 20.0},
        "whr": {"mass": 1120},
    }
    for name, blk in t.blocks.items():
        sym.add(dataclasses.replace(blk, **same.get(name, {})))
    for c in t.connections:
        sym.connect(c.source, c.target)
    assert exact_ranks(sym.compile()) == (5, 5, 3)


def test_p4_hybrid_rear_motor_drives_the_body_through_the_rear_radius():
    """Through-the-road (P4): engine on the front axle, a motor on the rear one."""
    t = Topology("p4")
    for blk in (
        Mover("ice", J=0.15, b=0.01, role="engine"),
        Clutch("cl"),
        Transmission("tr", ratios=(3.5, 2.0, 1.3, 1.0), J=0.05),
        Gear("fd", ratio=3.9, J=0.05),
        Shaft("ds", k=12000.0, c=15.0),
        Wheel("whf", radius=0.31, mass=900, J=1.2),
        Mover("p4", J=0.03, role="motor"),
        Gear("g4", ratio=10.0, J=0.01),
        Wheel("whr", radius=0.32, mass=700, J=1.1),
    ):
        t.add(blk)
    t.chain("ice", "cl", "tr", "fd", "ds", "whf").chain("p4", "g4", "whr")
    assert t.compile().states == ("w_ice", "w_whf", "dtheta_ds")
    model = t.compile({"cl": "open"})
    assert model.states == ("w_ice", "w_cl", "w_whf", "dtheta_ds")
    nm = model.numeric()
    rho = 0.31 / 0.32  # w_whr = rho * w_whf
    M = 1.2 + 1.1 * rho**2 + 1600 * 0.31**2 + (0.03 * 10.0**2 + 0.01) * rho**2
    w, u = model.states.index("w_whf"), model.inputs.index("U_p4")
    assert nm.B[w, u] == pytest.approx(10.0 * rho / M, rel=RTOL)
    assert nm.H[w, 0] == pytest.approx(-0.31 / M, rel=RTOL)
