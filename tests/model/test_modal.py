"""Modal analysis: natural frequencies, damping ratios and mode shapes named by block."""

from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path

import control
import numpy as np
import pytest

from drivelines import ParameterError
from drivelines.cli import main as drivelines_main
from drivelines.model import templates
from drivelines.model.blocks import Clutch, Gear, Mover, Shaft, Transmission, Wheel
from drivelines.model.topology import Topology, topology_from_mapping
from tests._shared import run_cli

ROOT = Path(__file__).resolve().parents[2]
NO_FRICTION = {"b_gm": 0.0, "b_tr": 0.0}


def load_example(name: str) -> Topology:
    """An example topology with its ``[modes.*]`` tables stripped (named modes land elsewhere)."""
    text = (ROOT / "examples" / "topologies" / f"{name}.toml").read_text()
    text = re.sub(r"(?ms)^\[modes\.[^\]]+\].*?(?=^\[|\Z)", "", text)
    return topology_from_mapping(tomllib.loads(text), name)


def two_inertia(J1: float, J2: float, k: float, c: float) -> tuple[float, float]:
    """Hand calculation: w_n = sqrt(k (1/J1 + 1/J2)), zeta = c (1/J1 + 1/J2) / (2 w_n)."""
    w = math.sqrt(k * (1 / J1 + 1 / J2))
    return w, c * (1 / J1 + 1 / J2) / (2 * w)


def generic_inertias(p: dict) -> tuple[float, float]:
    """Inertias of the generic driveline reflected to the driveshaft: above it and below it."""
    J1 = (p["J_gm"] * p["i_tr"] ** 2 + p["J_tr"]) * p["i_fd"] ** 2 + p["J_fd"]
    return J1, p["J_wh"] + p["m"] * p["r_wh"] ** 2


def test_shuffle_matches_two_inertia_hand_calculation():
    model = templates.get("generic_flexible").compile()
    modes = model.modal(NO_FRICTION)
    assert len(modes) == 1
    shuffle = modes.shuffle
    p = model.resolve_parameters(NO_FRICTION)
    J1, J2 = generic_inertias(p)
    w, zeta = two_inertia(J1, J2, p["k_ds"], p["c_ds"])
    assert shuffle.omega_n_rad_s == pytest.approx(w, rel=1e-10)
    assert shuffle.frequency_hz == pytest.approx(w / (2 * math.pi), rel=1e-10)
    assert shuffle.damping_ratio == pytest.approx(zeta, rel=1e-10)
    assert shuffle.omega_d_rad_s == pytest.approx(w * math.sqrt(1 - zeta**2), rel=1e-10)
    assert shuffle.name == "shuffle: w_tr against w_wh (shaft ds)"
    assert shuffle.shafts == ("ds",)
    # zero net momentum in the oscillation: J1 w_fd + J2 w_wh = 0 (wheel swings against fd)
    assert shuffle.shape["wh"] / shuffle.shape["fd"] == pytest.approx(-J1 / J2, rel=1e-9)
    assert max(abs(z) for z in shuffle.shape.values()) == pytest.approx(1.0)
    assert shuffle.shape["gm"] == pytest.approx(1.0)  # the fastest block is the reference
    assert shuffle.shape["tr"] == pytest.approx(1 / p["i_tr"], rel=1e-9)
    # the rigid body without friction is a pure integrator, reported apart
    (rigid,) = modes.real_modes
    assert rigid.kind == "integrator" and rigid.eigenvalue == 0
    assert rigid.shape["wh"] == pytest.approx(rigid.shape["fd"], rel=1e-12)


def test_default_parameters_close_to_hand_calculation_and_coast_down_pole():
    model = templates.get("generic_flexible").compile()
    modes = model.modal()
    J1, J2 = generic_inertias(model.parameters)
    w, zeta = two_inertia(J1, J2, 6000.0, 30.0)
    assert modes.shuffle.omega_n_rad_s == pytest.approx(w, rel=1e-3)  # friction b = 0.001
    assert modes.shuffle.damping_ratio == pytest.approx(zeta, rel=2e-2)
    (coast,) = modes.real_modes
    assert coast.label == "rigid-body" and coast.name.startswith("rigid-body: w_tr, w_wh together")
    # slow pole: friction over the total inertia seen at the wheel, tau = M/D of the rigid model
    rigid = templates.get("generic").compile().numeric()
    tau = rigid.mass_matrix[0, 0] / rigid.damping_matrix[0, 0]
    assert coast.time_constant_s == pytest.approx(tau, rel=1e-3)
    assert coast.eigenvalue.real < 0 and coast.damping_ratio == 1.0


def test_frequencies_invariant_under_state_choice_and_block_order():
    topo = templates.get("generic_flexible")
    reference = topo.compile().modal()
    for prefer in (("gm",), ("fd",)):
        model = topo.compile(prefer=prefer)
        assert model.states[0] != "w_tr"
        modes = model.modal()
        assert modes[0].eigenvalue == pytest.approx(reference[0].eigenvalue, rel=1e-10)
        assert modes.real_modes[0].eigenvalue == pytest.approx(
            reference.real_modes[0].eigenvalue, rel=1e-8
        )
        for block, z in reference[0].shape.items():  # shapes live on blocks, not states
            assert modes[0].shape[block] == pytest.approx(z, rel=1e-8, abs=1e-12)
    # the same driveline with the blocks declared wheel first: other state order
    t = Topology("reordered")
    t.add(Wheel("wh", radius=0.297, mass=1300.0, J=0.6))
    t.add(Shaft("ds", k=6000.0, c=30.0))
    t.add(Gear("fd", ratio=3.87, J=0.2))
    t.add(Shaft("ps"))
    t.add(Transmission("tr", ratios=(3.5, 2.1, 1.4, 1.0, 0.8), gear=1, J=0.05, b=0.001))
    t.add(Clutch("cl", engaged=True))
    t.add(Mover("gm", J=0.15, b=0.001))
    t.chain("gm", "cl", "tr", "ps", "fd", "ds", "wh")
    modes = t.compile().modal()
    assert modes[0].omega_n_rad_s == pytest.approx(reference[0].omega_n_rad_s, rel=1e-10)
    assert modes[0].damping_ratio == pytest.approx(reference[0].damping_ratio, rel=1e-9)


def test_undamped_shafts_have_zero_damping_ratio():
    model = load_example("p2_six_speed").compile()
    undamped = {k: 0.0 for k in model.parameters if k.startswith(("b_", "c_"))}
    modes = model.modal(undamped)
    assert len(modes) == 2
    assert all(m.damping_ratio == 0.0 for m in modes)
    assert all(m.time_constant_s == math.inf for m in modes)
    assert [m.kind for m in modes.real_modes] == ["integrator"]
    assert modes.to_dict()["real_modes"][0]["damping_ratio"] is None  # NaN -> null in JSON


def test_two_shafts_give_two_oscillatory_modes_named_by_shaft():
    model = load_example("p2_six_speed").compile()
    modes = model.modal()
    assert len(modes) == 2
    shuffle, dmf = modes
    assert shuffle.label == "shuffle" and shuffle.shafts[0] == "ds"
    assert "against w_wh (shaft ds)" in shuffle.name
    assert dmf.label == "torsional" and dmf.shafts[0] == "dmf"
    assert dmf.name == "torsional: w_tr against w_ice (shaft dmf)"
    assert dmf.real_shape["ice"] * dmf.real_shape["em"] < 0  # engine against the P2 machine
    assert abs(dmf.shape["wh"]) < 0.01  # the wheel hardly moves
    # the same poles as python-control's damp(), independent pairing and sorting
    wn, zeta, poles = control.damp(model.to_control(), doprint=False)
    osc = sorted((w, z) for w, z, p in zip(wn, zeta, poles, strict=True) if p.imag > 0)
    assert [m.omega_n_rad_s for m in modes] == pytest.approx([w for w, _ in osc], rel=1e-9)
    assert [m.damping_ratio for m in modes] == pytest.approx([z for _, z in osc], rel=1e-8)


@pytest.mark.parametrize("gear", [1, 2])
def test_two_speed_ev_shuffle_per_gear(gear):
    topo = load_example("two_speed_ev")
    model = topo.compile({"tr": gear})
    params = {"b_mot": 0.0, "b_tr": 0.0}
    p = model.resolve_parameters(params)
    J1 = (p["J_mot"] * p["i_tr"] ** 2 + p["J_tr"]) * p["i_fd"] ** 2 + p["J_fd"]
    J2 = p["J_wh"] + p["m"] * p["r_wh"] ** 2
    w, zeta = two_inertia(J1, J2, p["k_hs"], p["c_hs"])
    shuffle = model.modal(params).shuffle
    assert shuffle.omega_n_rad_s == pytest.approx(w, rel=1e-10)
    assert shuffle.damping_ratio == pytest.approx(zeta, rel=1e-10)
    assert shuffle.name == "shuffle: w_mot against w_wh (shaft hs)"


def test_overdamped_shaft_and_rigid_model_have_real_modes_only():
    model = templates.get("generic_flexible").compile()
    modes = model.modal({"c_ds": 3000.0})
    assert len(modes) == 0
    labels = [m.label for m in modes.real_modes]
    assert labels == ["rigid-body", "overdamped", "overdamped"]
    assert all(m.name.endswith("(shaft ds)") for m in modes.real_modes[1:])
    rigid = templates.get("bevx").compile().modal()
    assert len(rigid) == 0
    names = [m.name for m in rigid.real_modes]
    assert names[0].startswith("rigid-body: w_wh, tau =")
    assert names[1].startswith("rigid-body: w_ice, tau =")  # the decoupled APU
    assert rigid.real_modes[1].shape["gen"] == pytest.approx(rigid.real_modes[1].shape["ice"])
    assert rigid.real_modes[1].shape["wh"] == 0


def test_modal_bad_parameters():
    model = templates.get("generic_flexible").compile()
    with pytest.raises(ParameterError, match="unknown parameter 'k_dz'.*did you mean 'k_ds'"):
        model.modal({"k_dz": 1.0})
    with pytest.raises(ParameterError, match="parameter 'k_ds': must be > 0"):
        model.modal({"k_ds": 0.0})


def test_cli_show_modal_text_and_json(capsys):
    code, out, err = run_cli(capsys, "show", "generic_flexible", "--modal", main=drivelines_main)
    assert code == 0, err
    assert "shuffle: w_tr against w_wh (shaft ds)" in out
    assert re.search(r"^\s+1\s+2\.5801\s+16\.2113\s+0\.04070\s+2\.5780", out, re.M)
    assert "rigid-body: w_tr, w_wh together, tau = 724.3 s" in out
    code, out, err = run_cli(
        capsys,
        "show",
        "generic_flexible",
        "--modal",
        "--json",
        "--param",
        "k_ds=12000",
        main=drivelines_main,
    )
    assert code == 0, err
    report = json.loads(out)
    expected = templates.get("generic_flexible").compile().modal({"k_ds": 12000})
    assert report["modal"]["modes"][0]["frequency_hz"] == pytest.approx(expected[0].frequency_hz)
    shape = report["modal"]["modes"][0]["shape"]
    assert shape["wh"] < 0 < shape["tr"]
    assert report["modal"]["real_modes"][0]["label"] == "rigid-body"
    code, out, _ = run_cli(capsys, "show", "generic_flexible", "--json", main=drivelines_main)
    assert "modal" not in json.loads(out)  # only on request


def test_cli_show_modal_bad_parameter_is_one_line(capsys):
    code, out, err = run_cli(
        capsys, "show", "generic_flexible", "--modal", "--param", "k_dz=1", main=drivelines_main
    )
    assert code == 2
    assert "unknown parameter 'k_dz'" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_mode_records_are_json_ready():
    modes = load_example("p2_six_speed").compile().modal()
    data = json.loads(json.dumps(modes.to_dict()))
    assert [m["label"] for m in data["modes"]] == ["shuffle", "torsional"]
    assert data["modes"][1]["eigenvalue"][1] == pytest.approx(modes[1].omega_d_rad_s)
    assert set(data["modes"][0]["twist"]) == {"dmf", "ds"}
    assert np.isclose(np.hypot(*data["modes"][0]["shape_complex"]["ice"]), 1.0)
    assert modes.table()[0] == "oscillatory modes (2):"
