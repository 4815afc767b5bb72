"""Bad topologies: one clear message naming the block/port/parameter, all problems together."""

from __future__ import annotations

import pytest

from drivelines.blocks import Clutch, Gear, Ground, Mover, Planetary, Shaft, Transmission, Wheel
from drivelines.errors import InputFileError, ParameterError, TopologyError
from drivelines.templates import get
from drivelines.toml_file import load_topology
from drivelines.topology import Topology


def chain(*blocks, links=None):
    t = Topology("t")
    for b in blocks:
        t.add(b)
    t.chain(*(links or [b.name for b in blocks]))
    return t


def wheel():
    return Wheel("wh", radius=0.3, mass=1200, J=0.6)


def test_unknown_block_in_connection_suggests_close_match():
    t = chain(Mover("mot", J=0.2), Gear("fd", ratio=3.87), wheel(), links=["mot", "fdd", "wh"])
    with pytest.raises(TopologyError, match=r"unknown block 'fdd' \(did you mean 'fd'\?"):
        t.compile()


def test_unknown_port_suggests_close_match():
    t = Topology("t")
    for b in (Mover("gen", J=0.1), Mover("mot", J=0.1), Planetary("pg", gamma=2.6), wheel()):
        t.add(b)
    t.connect("gen", "pg.sunn").connect("pg.ring", "mot").connect("mot", "wh")
    with pytest.raises(TopologyError, match=r"planetary 'pg' has no port 'sunn' "
                                            r"\(did you mean 'sun'\?"):
        t.compile()


def test_planetary_needs_a_port():
    t = Topology("t")
    for b in (Mover("gen", J=0.1), Planetary("pg", gamma=2.6), wheel()):
        t.add(b)
    t.connect("gen", "pg").connect("pg.ring", "wh")
    with pytest.raises(TopologyError, match=r"planetary 'pg' needs a port: pg.sun"):
        t.compile()


@pytest.mark.parametrize("block, pattern", [
    (Gear("fd", ratio=-3.87), r"gear 'fd': ratio must be > 0, got -3.87"),
    (Gear("fd", ratio=0.0), r"gear 'fd': ratio must be > 0, got 0"),
    (Gear("fd"), r"gear 'fd': ratio is required"),
    (Gear("fd", ratio="x"), r"gear 'fd': ratio must be a number, got 'x'"),
    (Gear("fd", ratio=2.0, J=-0.2), r"gear 'fd': J must be >= 0, got -0.2"),
    (Transmission("fd", ratios=(3.0, -1.0)), r"ratio of gear 2 must be > 0"),
    (Transmission("fd", ratios=(3.0, 2.0), gear=3), r"gear must be an integer 1..2"),
    (Transmission("fd", ratios=()), r"ratios must be a non-empty list"),
    (Shaft("fd", k=-5.0), r"shaft 'fd': k must be > 0"),
    (Shaft("fd", c=5.0), r"shaft 'fd': damping c given without stiffness k"),
])
def test_bad_block_values(block, pattern):
    t = chain(Mover("mot", J=0.2), block, wheel())
    with pytest.raises(TopologyError, match=pattern):
        t.compile()


@pytest.mark.parametrize("kwargs, pattern", [
    (dict(radius=-0.3, mass=1200), r"wheel 'wh': radius must be > 0, got -0.3"),
    (dict(radius=0.0, mass=1200), r"wheel 'wh': radius must be > 0, got 0"),
    (dict(radius=0.3, mass=0), r"wheel 'wh': mass must be > 0"),
    (dict(radius=0.3, mass=1200, J=-1), r"wheel 'wh': J must be >= 0, got -1"),
])
def test_bad_wheel(kwargs, pattern):
    with pytest.raises(TopologyError, match=pattern):
        chain(Mover("mot", J=0.2), Wheel("wh", **kwargs)).compile()


def test_negative_mover_inertia():
    with pytest.raises(TopologyError, match=r"mover 'mot': J must be >= 0, got -0.2"):
        chain(Mover("mot", J=-0.2), wheel()).compile()


def test_no_wheel():
    with pytest.raises(TopologyError, match=r"has no wheel: add a block of kind 'wheel'"):
        chain(Mover("mot", J=0.2), Gear("fd", ratio=3.0, J=0.1)).compile()


def test_two_wheels_roll_on_one_body():
    """Two wheel blocks are two axles (tests/test_axles.py); one mover driving both closes a
    kinematic loop through the rolling constraint that a radius change alone breaks."""
    t = chain(Mover("mot", J=0.2), wheel())
    t.add(Wheel("wh2", radius=0.3, mass=1000))
    t.connect("mot", "wh2")
    model = t.compile()
    assert model.wheels == ("wh", "wh2") and model.states == ("w_wh",)
    with pytest.raises(ParameterError, match=r"parameters break a kinematic loop"):
        model.numeric({"r_wh2": 0.31})


def test_mover_that_cannot_reach_the_wheel():
    t = chain(Mover("mot", J=0.2), wheel())
    t.add(Mover("ice", J=0.1))
    t.add(Mover("gen", J=0.1))
    t.connect("ice", "gen")
    with pytest.raises(TopologyError, match=r"mover 'ice' cannot reach the wheel 'wh'"):
        t.compile()


def test_decoupled_apu_is_allowed():
    t = chain(Mover("mot", J=0.2), wheel())
    t.add(Mover("ice", J=0.1, decoupled=True))
    t.add(Mover("gen", J=0.1))
    t.connect("ice", "gen")
    assert t.compile().states == ("w_wh", "w_ice")


def test_inconsistent_parallel_paths_are_over_constrained():
    t = Topology("t")
    for b in (Mover("mot", J=0.2), Gear("g1", ratio=2.0), Gear("g2", ratio=3.0), wheel()):
        t.add(b)
    t.connect("mot", "g1").connect("mot", "g2").connect("g1", "wh").connect("g2", "wh")
    with pytest.raises(TopologyError, match=r"over-constrained kinematics.*differ"):
        t.compile()


def test_consistent_parallel_paths_are_accepted():
    t = Topology("t")
    for b in (Mover("mot", J=0.2), Gear("g1", ratio=2.0), Gear("g2", ratio=2.0), wheel()):
        t.add(b)
    t.connect("mot", "g1").connect("mot", "g2").connect("g1", "wh").connect("g2", "wh")
    assert t.compile().numeric().speed_ratio("mot") == pytest.approx(2.0)


def test_planetary_with_one_member():
    t = Topology("t")
    for b in (Mover("mot", J=0.2), Planetary("pg", gamma=2.6), wheel()):
        t.add(b)
    t.connect("mot", "pg.sun").connect("mot", "wh")
    with pytest.raises(TopologyError, match=r"planetary 'pg' needs at least two connected "
                                            r"members \(sun, carrier, ring\), got sun"):
        t.compile()


def test_planetary_forcing_standstill_is_over_constrained():
    t = Topology("t")
    for b in (Mover("mot", J=0.2), Planetary("pg", gamma=2.6), Ground("gnd"), wheel()):
        t.add(b)
    t.connect("pg.sun", "gnd").connect("pg.ring", "gnd")
    t.connect("mot", "pg.carrier").connect("mot", "wh")
    with pytest.raises(TopologyError, match=r"force blocks .*mot.* to stand still"):
        t.compile()


def test_massless_degree_of_freedom_is_named():
    t = chain(Mover("mot"), Clutch("cl", engaged=False), wheel())
    with pytest.raises(TopologyError, match=r"degree of freedom without inertia: w_mot"):
        t.compile()


def test_unconnected_block_and_duplicate_name():
    t = chain(Mover("mot", J=0.2), wheel())
    t.add(Gear("lonely", ratio=2.0))
    t.add(Mover("mot", J=0.3))
    with pytest.raises(TopologyError) as err:
        t.compile()
    text = str(err.value)
    assert "gear 'lonely' is not connected to anything" in text
    assert "block 'mot' is defined twice" in text


def test_all_problems_reported_together():
    t = chain(Mover("mot", J=-1), Gear("fd", ratio=-2), Wheel("wh", radius=-1, mass=1),
              links=["mot", "fd", "whh"])
    with pytest.raises(TopologyError) as err:
        t.compile()
    text = str(err.value)
    for expected in ("mover 'mot': J must be >= 0, got -1", "gear 'fd': ratio must be > 0",
                     "wheel 'wh': radius must be > 0", "unknown block 'whh' (did you mean 'wh'?"):
        assert expected in text
    assert text.startswith(f"{len(err.value.problems)} problems: ")


def test_wheel_as_source():
    t = Topology("t")
    t.add(Mover("mot", J=0.1))
    t.add(wheel())
    t.connect("wh", "mot")
    with pytest.raises(TopologyError, match=r"wheel 'wh' has no downstream side"):
        t.compile()


def test_self_connection():
    t = chain(Mover("mot", J=0.2), wheel())
    t.connect("mot", "mot")
    with pytest.raises(TopologyError, match=r"connected to itself"):
        t.compile()


# -- modes and parameters ----------------------------------------------------------------------

def test_bad_modes_listed_together_with_suggestion():
    with pytest.raises(TopologyError) as err:
        get("generic").compile({"cl": "half", "tx": 2})
    text = str(err.value)
    assert "clutch 'cl': mode must be engaged or open, got 'half'" in text
    assert "unknown block 'tx' (did you mean 'tr'?" in text


def test_mode_for_block_without_modes():
    with pytest.raises(TopologyError, match=r"gear 'fd' has no modes"):
        get("generic").compile({"fd": "open"})


def test_gear_out_of_range():
    with pytest.raises(TopologyError, match=r"gear must be 1..5, got '7'"):
        get("generic").compile({"tr": "7"})


def test_unknown_parameter_suggests():
    with pytest.raises(ParameterError, match=r"unknown parameter 'J_gn'.*did you mean 'J_gm'"):
        get("generic").compile().numeric({"J_gn": 1.0})


@pytest.mark.parametrize("name, value, pattern", [
    ("J_gm", -1, r"'J_gm': must be >= 0, got -1"),
    ("i_fd", 0, r"'i_fd': must be > 0, got 0"),
    ("m", "heavy", r"'m': must be a number, got 'heavy'"),
    ("r_wh", float("nan"), r"'r_wh': must be finite"),
])
def test_bad_parameter_values(name, value, pattern):
    with pytest.raises(ParameterError, match=pattern):
        get("generic").compile().numeric({name: value})


def test_unknown_template():
    with pytest.raises(TopologyError, match=r"unknown template 'spilt' \(did you mean 'split'"):
        get("spilt")


def test_unknown_output():
    with pytest.raises(TopologyError, match=r"output 'fdd': unknown block or state 'fdd'"):
        get("bev").compile(outputs=["fdd"])


def test_unknown_reduction():
    with pytest.raises(TopologyError, match=r"unknown reduction 'betta' \(did you mean 'beta'"):
        get("split").compile(reduction="betta")


# -- TOML files ----------------------------------------------------------------------------------

GOOD = """
[blocks.mot]
kind = "mover"
J = 0.2
b = 0.001
[blocks.fd]
kind = "gear"
ratio = 3.87
J = 0.2
[blocks.wh]
kind = "wheel"
J = 0.6
radius = 0.297
mass = 1300
[[connect]]
from = "mot"
to = "fd"
[[connect]]
from = "fd"
to = "wh"
"""


def write(tmp_path, text, name="t.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_toml_good_file(tmp_path):
    model = load_topology(write(tmp_path, GOOD)).compile()
    assert model.states == ("w_wh",) and model.inputs == ("U_mot",)
    assert model.numeric().speed_ratio("mot") == pytest.approx(3.87)


def test_toml_malformed(tmp_path):
    with pytest.raises(InputFileError, match=r"t.toml': malformed TOML: .*line 3"):
        load_topology(write(tmp_path, "[blocks.mot]\nkind = 'mover'\nJ = = 2\n"))


def test_toml_missing_file(tmp_path):
    with pytest.raises(InputFileError, match=r"not found"):
        load_topology(tmp_path / "nope.toml")


def test_toml_unknown_kind_and_key_and_bad_value_together(tmp_path):
    text = GOOD.replace('kind = "gear"', 'kind = "gaer"').replace("b = 0.001", "bb = 0.001")
    text = text.replace("radius = 0.297", "radius = -0.297")
    with pytest.raises(TopologyError) as err:
        load_topology(write(tmp_path, text))
    msg = str(err.value)
    assert "unknown kind 'gaer' (did you mean 'gear'?" in msg
    assert "mover 'mot': unknown key 'bb' (did you mean 'b'?" in msg
    assert "wheel 'wh': radius must be > 0, got -0.297" in msg
    assert "t.toml: " in msg


def test_toml_connection_entry_without_to(tmp_path):
    text = GOOD + '[[connect]]\nfrom = "mot"\n'
    with pytest.raises(TopologyError, match=r"connection #3: needs 'from' and 'to'"):
        load_topology(write(tmp_path, text))


def test_toml_planetary_and_clutch_modes(tmp_path):
    text = """
[blocks.ice]
kind = "mover"
J = 0.15
[blocks.cl]
kind = "clutch"
engaged = true
[blocks.gen]
kind = "mover"
J = 0.05
[blocks.pg]
kind = "planetary"
gamma = 2.6
[blocks.mot]
kind = "mover"
J = 0.05
[blocks.wh]
kind = "wheel"
radius = 0.3
mass = 1400
J = 0.6
[[connect]]
from = "ice"
to = "cl"
[[connect]]
from = "cl"
to = "pg.carrier"
[[connect]]
from = "gen"
to = "pg.sun"
[[connect]]
from = "pg.ring"
to = "mot"
[[connect]]
from = "mot"
to = "wh"
[reductions.beta]
fast = "ice"
slow = "mot"
reaction = "gen"
"""
    topo = load_topology(write(tmp_path, text))
    assert len(topo.compile({"cl": "engaged"}).states) == 2
    assert len(topo.compile({"cl": "open"}).states) == 3
    assert topo.compile(reduction="beta").states == ("w_wh",)
