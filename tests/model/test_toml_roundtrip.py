"""Topology.to_toml(): loading the text back gives an equal topology and an identical model."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivelines.errors import ParameterError
from drivelines.model import templates
from drivelines.model.blocks import Clutch, Gear, Mover, Shaft, Transmission, Wheel
from drivelines.model.toml_file import load_topology
from drivelines.model.toml_writer import toml_value
from drivelines.model.topology import Topology, topology_from_mapping

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = sorted((ROOT / "examples" / "topologies").glob("*.toml"))
#: Compile in more than a second each: compared in the slow run only.
SLOW = {"split", "prius_two_planetary", "volt_like"}


def source(name: str) -> Topology:
    if name in templates.TEMPLATES:
        return templates.get(name)
    return load_topology(ROOT / "examples" / "topologies" / f"{name}.toml")


ALL = list(templates.TEMPLATES) + [p.stem for p in EXAMPLES]


def reload(topo: Topology) -> Topology:
    return topology_from_mapping(tomllib.loads(topo.to_toml()), name="ignored")


def assert_same_topology(a: Topology, b: Topology) -> None:
    assert b.name == a.name and b.description == a.description
    assert b.blocks == a.blocks
    assert list(b.blocks) == list(a.blocks)  # order decides state order
    assert b.connections == a.connections
    assert b.reductions == a.reductions
    assert b.modes == a.modes
    assert b.state_preference == a.state_preference


def assert_same_model(a: Topology, b: Topology, mode=None, reduction=None) -> None:
    ma, mb = a.compile(mode, reduction=reduction), b.compile(mode, reduction=reduction)
    assert (mb.states, mb.inputs, mb.outputs) == (ma.states, ma.inputs, ma.outputs)
    assert mb.parameters == ma.parameters
    for key in ("A", "B", "H", "C"):
        assert getattr(mb, key) == getattr(ma, key), key  # identical expressions
    rng = np.random.default_rng(8)
    for _ in range(2):
        params = {
            k: v * rng.uniform(0.5, 2.0)
            for k, v in ma.parameters.items()
            if k.startswith(("J", "b_", "m", "k_", "c_"))
        }
        na, nb = ma.numeric(params), mb.numeric(params)
        for key in ("A", "B", "H", "C"):
            np.testing.assert_array_equal(getattr(nb, key), getattr(na, key))


@pytest.mark.parametrize("name", [n for n in ALL if n not in SLOW])
def test_round_trip_compiles_identically(name):
    topo = source(name)
    back = reload(topo)
    assert_same_topology(topo, back)
    assert_same_model(topo, back)


@pytest.mark.parametrize("name", sorted(SLOW))
def test_round_trip_topology_equal(name):
    topo = source(name)
    assert_same_topology(topo, reload(topo))


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SLOW))
def test_round_trip_compiles_identically_slow(name):
    topo = source(name)
    assert_same_model(topo, reload(topo))


def test_round_trip_named_modes_and_reduction(tmp_path):
    topo = source("p2_six_speed")
    back = reload(topo)
    assert_same_model(topo, back, mode="ev")
    split = templates.split()
    assert reload(split).reductions["beta"] == split.reductions["beta"]
    # the file written atomically loads the same way
    path = tmp_path / "p2.toml"
    text = topo.to_toml(str(path))
    assert path.read_text() == text
    assert_same_topology(topo, load_topology(path))


def test_only_given_keys_are_written():
    text = templates.generic().to_toml()
    data = tomllib.loads(text)
    assert data["blocks"]["cl"] == {"kind": "clutch"}  # engaged = true is default
    assert data["blocks"]["ps"] == {"kind": "shaft"}
    assert data["blocks"]["tr"] == {
        "kind": "transmission",
        "ratios": [3.5, 2.1, 1.4, 1.0, 0.8],
        "J": 0.05,
        "b": 0.001,
    }
    assert data["prefer"] == ["tr"]
    assert [c["from"] for c in data["connect"]] == ["gm", "cl", "tr", "ps", "fd", "ds"]


def test_unwritable_value_is_reported():
    t = Topology("bad")
    t.add(Mover("mot", J=object()))  # invalid, but to_toml must say what it cannot write
    with pytest.raises(ParameterError, match=r"mover 'mot'.J: cannot write"):
        t.to_toml()


def test_toml_value_special_floats():
    assert toml_value(1e-300) == "1e-300" and toml_value(2.0) == "2.0"
    assert tomllib.loads(f"x = {toml_value(math.inf)}")["x"] == math.inf


text_st = st.text(alphabet=st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=20)
pos = st.floats(min_value=1e-6, max_value=1e6, allow_nan=False, allow_infinity=False)


@settings(max_examples=40, deadline=None)
@given(
    description=text_st,
    J=pos,
    ratio=pos,
    k=pos,
    ratios=st.lists(pos, min_size=1, max_size=6),
    engaged=st.booleans(),
    role=st.sampled_from(["generic", "engine", "motor", "generator"]),
    mode_name=st.from_regex(r"[a-z][a-z0-9_]{0,8}", fullmatch=True),
)
def test_random_dsl_topologies_round_trip(
    description, J, ratio, k, ratios, engaged, role, mode_name
):
    t = Topology('rand "q" \\', description)
    t.add(Mover("mot", J=J, role=role))
    t.add(Clutch("cl", engaged=engaged))
    t.add(Transmission("tr", ratios=tuple(ratios), gear=len(ratios)))
    t.add(Gear("fd", ratio=ratio))
    t.add(Shaft("ds", k=k, c=0.0))
    t.add(Wheel("wh", radius=0.3, mass=1200.0, J=J))
    t.chain("mot", "cl", "tr", "fd", "ds", "wh")
    t.add_mode(mode_name, {"cl": "open", "tr": 1})
    t.prefer_states("tr")
    assert_same_topology(t, reload(t))
