"""Controllability/observability verdicts: numeric (scaled staircase) against exact rational.

The exact verdict at a parameter point (:func:`analyse_exact`) is the reference: the numeric
default must reach the same ranks over random topologies and random parameters, including stiff
flexible models; known-deficient structures keep their deficiency with the right named
directions; the weak flags name the small coupling a verdict hangs on.
"""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from test_properties import SETTINGS, build_chain, flexible_chains, num, wheels

from _shared import run_cli
from drivelines.cli import main
from drivelines.errors import ParameterError, TopologyError
from drivelines.model import templates
from drivelines.model.analysis import Verdict, analyse, analyse_exact, analyse_symbolic
from drivelines.model.blocks import Clutch, Gear, Mover, Shaft, Wheel
from drivelines.model.toml_file import load_topology
from drivelines.model.topology import Topology

ROOT = Path(__file__).resolve().parents[2]


def ranks(v: Verdict) -> tuple[int, int]:
    return v.controllability_rank, v.observability_rank


def assert_same(numeric: Verdict, exact: Verdict) -> None:
    assert ranks(numeric) == ranks(exact), (numeric.summary(), exact.summary())
    assert (numeric.controllable, numeric.observable) == (exact.controllable, exact.observable)


def stripped(name: str, tmp_path: Path) -> Path:
    """An example topology without its ``[modes.*]`` tables (default clutch states)."""
    text = (ROOT / "examples/topologies" / name).read_text()
    text = re.sub(r"^\[modes\.[^\]]*\]\n(?:(?!\[).*\n)*", "", text, flags=re.M)
    out = tmp_path / name
    out.write_text(text)
    return out


# ---------------------------------------------------------------------------------------------
# random topologies and parameters: numeric == exact
# ---------------------------------------------------------------------------------------------


def stiff_value(name: str):
    if name.startswith("J"):
        return num(1e-3, 2.0)
    if name.startswith("k_"):
        return st.one_of(num(1e2, 1e6), st.sampled_from([1e5, 1e6]))
    if name.startswith(("b", "c_")):
        return st.one_of(st.just(0.0), st.just(1e-3), num(1e-3, 10.0))
    if name.startswith("i_"):
        return num(0.3, 6.0)
    if name == "r_wh":
        return num(0.2, 0.4)
    return num(800.0, 2500.0)  # m


@settings(max_examples=25, **SETTINGS)
@given(
    chain=flexible_chains(max_flex=4, max_rigid=4),
    wheel=wheels,
    branch=st.one_of(st.none(), st.tuples(st.integers(0, 20), num(200.0, 3000.0))),
    open_clutches=st.booleans(),
    stiff=st.booleans(),
    data=st.data(),
)
def test_numeric_equals_exact_on_random_chains_and_trees(
    chain, wheel, branch, open_clutches, stiff, data
):
    """Chains of gears, shafts, movers, clutches (engaged or open) and up to four flexible
    shafts, optionally with a second mover joined to one element through its own flexible shaft
    (a tree); half of them with every parameter redrawn from the stiff ranges."""
    extra, conns = (), ()
    if branch is not None:
        at, k = branch
        target = chain[at % len(chain)].name
        extra = (Mover("side", J=0.2, b=0.01), Shaft("side_fx", k=k, c=1.0))
        conns = (("side", "side_fx"), ("side_fx", target))
    try:
        mode = {e.name: "open" for e in chain if e.kind == "clutch" and open_clutches}
        model = build_chain(chain, wheel, extra=extra, extra_conns=conns).compile(mode)
    except TopologyError:
        assume(False)
    params = {k: data.draw(stiff_value(k), label=k) for k in model.parameters} if stiff else {}
    assert_same(analyse(model, params), analyse_exact(model, params))


def stiff_model() -> Topology:
    """Two movers, three flexible shafts, gears: a 7-state tree whose parameters are drawn."""
    t = Topology("stiff")
    t.add(Mover("ice", J=0.2, b=0.002))
    t.add(Shaft("dmf", k=800.0, c=2.0, J=0.05, b=0.001))
    t.add(Mover("em", J=0.06, b=0.001))
    t.add(Gear("g", ratio=3.0, J=0.04, b=0.002))
    t.add(Shaft("ps", k=20000.0, c=5.0, J=0.02))
    t.add(Gear("fd", ratio=3.5, J=0.05))
    t.add(Shaft("hs", k=9000.0, c=20.0))
    t.add(Wheel("wh", radius=0.3, mass=1500.0, J=1.0, b=0.1))
    t.chain("ice", "dmf", "em", "g", "ps", "fd", "hs", "wh")
    return t


STIFF = stiff_model().compile()


@settings(max_examples=40, **SETTINGS)
@given(data=st.data())
def test_numeric_equals_exact_on_stiff_flexible_models(data):
    """Stiffness up to 1e6 N·m/rad, inertias down to 1e-3 kg·m², friction 0 or 1e-3."""
    assert STIFF.states == ("w_ice", "w_em", "w_ps", "w_wh", "dtheta_dmf", "dtheta_ps", "dtheta_hs")
    params = {k: data.draw(stiff_value(k), label=k) for k in STIFF.parameters}
    numeric = analyse(STIFF, params)
    assert_same(numeric, analyse_exact(STIFF, params))
    assert numeric.controllable and numeric.observable  # two inputs, a stiff chain: full rank


# ---------------------------------------------------------------------------------------------
# known-deficient structures keep their deficiency and name it
# ---------------------------------------------------------------------------------------------


def twin_shafts(k1: float = 3000.0, k2: float = 3000.0) -> Topology:
    """One motor driving one wheel through two parallel flexible shafts."""
    t = Topology("twin")
    t.add(Mover("mot", J=0.1, b=0.01))
    t.add(Shaft("s1", k=k1, c=5.0))
    t.add(Shaft("s2", k=k2, c=5.0))
    t.add(Wheel("wh", radius=0.3, mass=1500.0, J=1.0))
    for a, b in (("mot", "s1"), ("mot", "s2"), ("s1", "wh"), ("s2", "wh")):
        t.connect(a, b)
    return t


def test_symmetric_parallel_shafts_lose_the_antisymmetric_twist():
    model = twin_shafts().compile()
    assert model.states == ("w_mot", "w_wh", "dtheta_s1", "dtheta_s2")
    for verdict in (analyse(model), analyse_exact(model), analyse_symbolic(model)):
        assert ranks(verdict) == (3, 3), verdict.summary()
        assert verdict.uncontrollable == ["dtheta_s1 - dtheta_s2"]
    numeric = analyse(model)
    assert numeric.unobservable == ["dtheta_s1 - dtheta_s2"] == analyse_exact(model).unobservable
    assert numeric.controllability_residual < 1e-12 < numeric.controllability_margin


TWIN = twin_shafts().compile()


@settings(max_examples=15, **SETTINGS)
@given(k1=num(100.0, 1e6), k2=num(100.0, 1e6), c=num(0.0, 20.0), J=num(1e-3, 1.0))
def test_parallel_shafts_stay_deficient_at_any_parameters(k1, k2, c, J):
    """The twist difference of two shafts between the same two bodies never changes; the
    unobservable direction is the torque-free combination k2*dtheta_s1 - k1*dtheta_s2."""
    model = TWIN
    params = {"k_s1": k1, "k_s2": k2, "c_s1": c, "c_s2": c, "J_mot": J}
    numeric, exact = analyse(model, params), analyse_exact(model, params)
    assert_same(numeric, exact)
    assert ranks(exact) == (3, 3)
    assert numeric.uncontrollable == exact.uncontrollable == ["dtheta_s1 - dtheta_s2"]


def test_mover_behind_an_open_clutch_is_unobservable_and_named():
    t = Topology("open")
    t.add(Mover("ice", J=0.15, b=0.002))
    t.add(Shaft("dmf", k=800.0, c=2.0, J=0.05))
    t.add(Clutch("cl", engaged=False))
    t.add(Mover("em", J=0.06, b=0.001))
    t.add(Gear("fd", ratio=3.2, J=0.05))
    t.add(Shaft("hs", k=9000.0, c=25.0))
    t.add(Wheel("wh", radius=0.32, mass=1650.0, J=1.0))
    t.chain("ice", "dmf", "cl", "em", "fd", "hs", "wh")
    model = t.compile()
    for verdict in (analyse(model), analyse_exact(model), analyse_symbolic(model)):
        assert verdict.controllable  # each side has its own mover
        assert verdict.observability_rank == 3, verdict.summary()
        assert verdict.unobservable == ["w_ice", "w_dmf", "dtheta_dmf"]
    assert "w_ice (blocks ice, dmf)" in analyse(model).summary()


def test_bevx_apu_is_unobservable_from_vehicle_speed_by_every_method():
    model = templates.get("bevx").compile()
    for verdict in (analyse(model), analyse_exact(model), analyse_symbolic(model)):
        assert verdict.controllable and verdict.observability_rank == 1
        assert verdict.unobservable == ["w_ice"]


# ---------------------------------------------------------------------------------------------
# regressions: the example topologies the unscaled SVD got wrong
# ---------------------------------------------------------------------------------------------


def test_p2_six_speed_is_controllable_and_observable(tmp_path):
    model = load_topology(stripped("p2_six_speed.toml", tmp_path)).compile()
    exact = analyse_exact(model)
    assert ranks(exact) == (5, 5) and exact.order == 5
    assert_same(analyse(model), exact)
    assert ranks(analyse_symbolic(model)) == (5, 5)


AWD = Path(__file__).resolve().parents[2] / "examples" / "topologies" / "awd_dual_motor.toml"


def test_dual_motor_awd_is_controllable_and_observable_by_every_method():
    """The case the old unscaled SVD got wrong ("controllable: NO ... + w_wh")."""
    model = load_topology(AWD).compile()
    exact = analyse_exact(model)
    assert ranks(exact) == (5, 5)
    assert_same(analyse(model), exact)
    assert ranks(analyse_symbolic(model)) == (5, 5)


def test_symmetric_awd_loses_the_axles_twisting_against_each_other():
    """Identical axles: the antisymmetric motion leaves v_veh unchanged (numeric == exact)."""
    model = load_topology(AWD).compile()
    same = {"J_motr": 0.045, "i_gr": 9.3, "k_hsr": 15000.0, "c_hsr": 20.0, "b_gr": 0.002}
    exact, numeric = analyse_exact(model, same), analyse(model, same)
    assert ranks(exact) == (5, 3)
    assert_same(numeric, exact)
    assert (
        numeric.unobservable == exact.unobservable == ["w_motf - w_motr", "dtheta_hsf - dtheta_hsr"]
    )
    assert ranks(analyse_symbolic(model)) == (5, 5)  # generically observable


def test_volt_like_default_mode_loses_only_the_decoupled_machines(tmp_path):
    model = load_topology(stripped("volt_like.toml", tmp_path)).compile()
    exact = analyse_exact(model)
    assert ranks(exact) == (5, 3)
    assert exact.unobservable == ["w_ice", "w_mg1"]
    numeric = analyse(model)
    assert_same(numeric, exact)
    assert numeric.unobservable == exact.unobservable and numeric.uncontrollable == []
    assert not numeric.weakly_controllable


def test_volt_like_ev2_planetary_mode_hangs_on_an_exact_symmetry(tmp_path):
    """EV2 (c1 open, c2 engaged): MG1 + ring (0.04 + 0.02 kg·m²) and MG2 (0.06) have equal
    inertia and friction, so the planetary's internal mode never reaches the wheel. The exact
    verdict reads 0.04 as 1/25 (not the binary double, whose 1e-17 error would break the
    symmetry) and agrees with the numeric one; breaking the symmetry makes the mode observable,
    but only through friction, which the weak flag says."""
    model = load_topology(stripped("volt_like.toml", tmp_path)).compile(
        {"c1": "open", "c2": "engaged", "c3": "open"}
    )
    assert model.states == ("w_ice", "w_mg1", "w_mg2", "w_wh", "dtheta_hs")
    numeric, exact = analyse(model), analyse_exact(model)
    assert_same(numeric, exact)
    assert exact.unobservable == numeric.unobservable == ["w_ice", "-0.4464*w_mg1 + w_mg2"]
    assert ranks(analyse_symbolic(model)) == (5, 4)  # generically observable
    skewed = {"J_mg2": 0.061}
    numeric, exact = analyse(model, skewed), analyse_exact(model, skewed)
    assert_same(numeric, exact)
    assert exact.unobservable == ["w_ice"]
    assert numeric.weakly_observable
    assert numeric.weak_unobservable == ["-0.4464*w_mg1 + w_mg2"]
    assert "b_mg2=0.001" in numeric.weak_observability_reason


# ---------------------------------------------------------------------------------------------
# margins and weak flags
# ---------------------------------------------------------------------------------------------


def test_engine_speed_of_a_rigid_split_is_observable_only_through_friction():
    """In the rigid power split w_ice reaches v_veh only through friction (A = -M^-1 D): the
    verdict is 'observable' but weak, and names the engine speed and the frictions."""
    model = templates.get("split").compile()
    verdict = analyse(model)
    assert verdict.observable and verdict.weakly_observable
    assert verdict.weak_unobservable == ["w_ice"]
    assert "b_ice=0.001" in verdict.weak_observability_reason
    assert not verdict.weakly_controllable
    assert "weakly observable: carried only by friction/damping" in verdict.summary()
    # and indeed: without friction the exact verdict loses it
    frictionless = {k: 0.0 for k in model.parameters if k.startswith("b")}
    assert analyse_exact(model, frictionless).unobservable == ["w_ice"]


def test_margins_are_relative_and_strong_models_are_not_weak():
    verdict = analyse(templates.get("generic_flexible").compile())
    assert 0.01 < verdict.controllability_margin <= 1.0
    assert 0.01 < verdict.observability_margin <= 1.0
    assert not verdict.weakly_controllable and not verdict.weakly_observable
    assert "margin" in verdict.summary()


def test_verdict_round_trips_through_its_dict():
    verdict = analyse(templates.get("split").compile())
    again = Verdict(**json.loads(json.dumps(verdict.to_dict())))
    assert again == verdict


def test_models_without_stored_stiffness_give_the_same_verdicts():
    model = templates.get("generic_flexible").compile()
    bare = dataclasses.replace(model, stiffness_matrix=None, twist_matrix=None)
    assert analyse(bare).to_dict() == analyse(model).to_dict()
    assert analyse_exact(bare).to_dict() == analyse_exact(model).to_dict()


def test_exact_verdict_uses_the_exact_value_of_each_float():
    """A coupling of 1e-30 N·m/rad is below any numeric tolerance but not zero."""
    model = templates.get("generic_flexible").compile()
    soft = {"k_ds": 1e-30, "c_ds": 0.0}
    assert analyse_exact(model, soft).controllable
    assert not analyse(model, soft).controllable


# ---------------------------------------------------------------------------------------------
# command line and errors
# ---------------------------------------------------------------------------------------------


def test_show_exact_json_and_text(capsys, tmp_path):
    path = str(stripped("volt_like.toml", tmp_path))
    code, out, err = run_cli(capsys, "show", path, "--exact", "--json", main=main)
    assert code == 0, err
    data = json.loads(out)
    assert data["exact"]["controllable"] is True and data["exact"]["observable"] is False
    assert data["exact"]["ranks"] == {"controllability": 5, "observability": 3, "order": 5}
    assert data["exact"]["unobservable"] == ["w_ice", "w_mg1"]
    assert data["analysis"]["observability_margin"] > 0
    code, out, _ = run_cli(capsys, "show", "generic", "--json", main=main)
    assert code == 0 and "exact" not in json.loads(out)
    code, out, _ = run_cli(capsys, "show", "bevx", "--exact", main=main)
    assert code == 0
    assert "exact: observable: NO (rank 1 of 2); lost directions: w_ice" in out
    assert "observable: NO (rank 1 of 2); margin 1" in out


def test_bad_tolerances_and_points_are_refused():
    model = templates.get("generic").compile()
    with pytest.raises(ParameterError, match="rtol < weak"):
        analyse(model, rtol=1e-3, weak=1e-4)
    with pytest.raises(ParameterError, match="points must be >= 1"):
        analyse_symbolic(model, points=0)


def test_parameters_without_inertia_are_refused_by_name():
    t = Topology("noJ")
    t.add(Mover("mot", J=0.1))
    t.add(Shaft("s", k=1000.0, J=0.2))
    t.add(Wheel("wh", radius=0.3, mass=1000.0))
    t.chain("mot", "s", "wh")
    model = t.compile()
    for fn in (analyse, analyse_exact):
        with pytest.raises(ParameterError, match="without inertia"):
            fn(model, {"J_mot": 0.0})
    with pytest.raises(ParameterError, match="unknown parameter 'J_mott'"):
        analyse_exact(model, {"J_mott": 1.0})
