"""Bad topologies: one clear message naming the block/port/parameter, all problems together."""

from __future__ import annotations

import pytest

from drivelines.errors import InputFileError, ParameterError, TopologyError
from drivelines.model.blocks import (
    Clutch,
    Gear,
    Ground,
    Mover,
    Planetary,
    Shaft,
    Transmission,
    Wheel,
)
from drivelines.model.templates import get
from drivelines.model.toml_file import load_topology
from drivelines.model.topology import Topology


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
    with pytest.raises(
        TopologyError,
        match=r"planetary 'pg' has no port 'sunn' "
        r"\(did you mean 'sun'\?",
    ):
        t.compile()


def test_planetary_needs_a_port():
    t = Topology("t")
    for b in (Mover("gen", J=0.1), Planetary("pg", gamma=2.6), wheel()):
        t.add(b)
    t.connect("gen", "pg").connect("pg.ring", "wh")
    with pytest.raises(TopologyError, match=r"planetary 'pg' needs a port: pg.sun"):
        t.compile()


@pytest.mark.parametrize(
    "block, pattern",
    [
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
    ],
)
def test_bad_block_values(block, pattern):
    t = chain(Mover("mot", J=0.2), block, wheel())
    with pytest.raises(TopologyError, match=pattern):
        t.compile()


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        (dict(radius=-0.3, mass=1200), r"wheel 'wh': radius must be > 0, got -0.3"),
        (dict(radius=0.0, mass=1200), r"wheel 'wh': radius must be > 0, got 0"),
        (dict(radius=0.3, mass=0), r"wheel 'wh': mass must be > 0"),
        (dict(radius=0.3, mass=1200, J=-1), r"wheel 'wh': J must be >= 0, got -1"),
    ],
)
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
    """Two wheel blocks are two axles (tests/model/test_axles.py); one mover driving both closes a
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
    with pytest.raises(
        TopologyError,
        match=r"planetary 'pg' needs at least two connected "
        r"members \(sun, carrier, ring\), got sun",
    ):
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
    t = chain(
        Mover("mot", J=-1),
        Gear("fd", ratio=-2),
        Wheel("wh", radius=-1, mass=1),
        links=["mot", "fd", "whh"],
    )
    with pytest.raises(TopologyError) as err:
        t.compile()
    text = str(err.value)
    for expected in (
        "mover 'mot': J must be >= 0, got -1",
        "gear 'fd': ratio must be > 0",
        "wheel 'wh': radius must be > 0",
        "unknown block 'whh' (did you mean 'wh'?",
    ):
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


@pytest.mark.parametrize(
    "name, value, pattern",
    [
        ("J_gm", -1, r"'J_gm': must be >= 0, got -1"),
        ("i_fd", 0, r"'i_fd': must be > 0, got 0"),
        ("m", "heavy", r"'m': must be a number, got 'heavy'"),
        ("r_wh", float("nan"), r"'r_wh': must be finite"),
    ],
)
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


# -- issue 8: bad input reported once, at its root cause --------------------------------------

import dataclasses  # noqa: E402

from drivelines.cli import main as drivelines_main  # noqa: E402
from drivelines.errors import BlockArgumentError  # noqa: E402
from drivelines.model.blocks import BLOCK_KINDS  # noqa: E402
from tests._shared import run_cli  # noqa: E402


def test_transmission_refuses_ratio_next_to_ratios():
    """It used to use 2.0 silently (``ratio`` is Gear's field, inherited)."""
    with pytest.raises(
        BlockArgumentError,
        match=r"transmission 'tr': unknown keyword 'ratio' "
        r"\(a transmission takes ratios = \[\.\.\.\]",
    ):
        Transmission("tr", ratio=3.0, ratios=(2.0,))


def test_transmission_refuses_ratio_alone_naming_it():
    with pytest.raises(
        TopologyError,
        match=r"transmission 'tr': unknown keyword 'ratio'.*"
        r"did you mean 'ratios'\?",
    ):
        Transmission("tr", ratio=3.0)


def test_keyword_typo_names_kind_block_keyword_and_close_match():
    with pytest.raises(BlockArgumentError) as err:
        Gear("fd", raito=3.87)
    assert str(err.value).startswith("gear 'fd': unknown keyword 'raito' (did you mean 'ratio'?")
    # old ``except TypeError`` code keeps working, and it is a TopologyError like the rest
    assert isinstance(err.value, TypeError) and isinstance(err.value, TopologyError)


@pytest.mark.parametrize("kind", sorted(BLOCK_KINDS))
def test_every_block_kind_checks_its_keywords(kind):
    cls = BLOCK_KINDS[kind]
    with pytest.raises(BlockArgumentError, match=rf"^{kind} 'x': unknown keyword 'bogus' \("):
        cls("x", bogus=1)


@pytest.mark.parametrize(
    "call, pattern",
    [
        (
            lambda: Gear("fd", 3.87),
            r"gear 'fd': only the name is positional, got 1 more \(3.87\); "
            r"give the others as keywords: ratio, J, b",
        ),
        (lambda: Transmission("tr", (3.0, 2.0)), r"transmission 'tr': only the name is positional"),
        (lambda: Mover(), r"mover: missing the block name \(Mover\('name', \.\.\.\)\)"),
        (lambda: Mover("a", name="b"), r"mover 'a': name given twice"),
    ],
)
def test_positional_misuse(call, pattern):
    with pytest.raises(BlockArgumentError, match=pattern):
        call()


def test_dataclass_replace_still_works_on_a_transmission():
    tr = dataclasses.replace(Transmission("tr", ratios=(3.0, 2.0)), gear=2)
    assert tr.gear == 2 and tr.parameters()["i_tr"] == 2.0


def test_dsl_misspelt_port_is_the_only_problem():
    t = chain(Mover("mot", J=0.2), Gear("fd", ratio=3.0), wheel(), links=["mot", "fd.inn", "wh"])
    with pytest.raises(TopologyError) as err:
        t.compile()
    assert err.value.problems == [
        "connections 'mot -> fd.inn', 'fd.inn -> wh': gear 'fd' has no port 'inn' "
        "(did you mean 'in'? valid: in, out)"
    ]


def test_dsl_unknown_block_reported_once_for_all_its_connections():
    t = chain(Mover("mot", J=0.2), Gear("fd", ratio=3.0), wheel(), links=["mot", "fdd", "wh"])
    with pytest.raises(TopologyError) as err:
        t.compile()
    assert err.value.problems == [
        "connections 'mot -> fdd', 'fdd -> wh': unknown block 'fdd' (did you mean 'fd'? "
        "valid: fd, mot, wh)"
    ]


def test_dsl_planetary_port_typo_has_no_follow_on():
    t = Topology("t")
    for b in (Mover("gen", J=0.1), Mover("mot", J=0.1), Planetary("pg", gamma=2.6), wheel()):
        t.add(b)
    t.connect("gen", "pg.sunn").connect("pg.ring", "mot").connect("mot", "wh")
    with pytest.raises(TopologyError) as err:
        t.compile()
    assert len(err.value.problems) == 1  # no "needs two members", no "gen not connected"


@pytest.mark.parametrize(
    "links, pattern",
    [
        (
            [("mot", "fd"), ("fd", "wh"), ("mot", "fd")],
            r"connection 'mot -> fd' repeats connection 'mot -> fd' "
            r"\(both join mot.out and fd.in\)",
        ),
        ([("mot", "fd"), ("fd", "wh"), ("mot.out", "fd.in")], r"'mot.out -> fd.in' repeats"),
        (
            [("mot", "fd"), ("fd", "wh"), ("fd.in", "mot.out")],
            r"connection 'fd.in -> mot.out' reverses connection 'mot -> fd'",
        ),
    ],
)
def test_duplicated_connection_refused(links, pattern):
    t = Topology("t")
    for b in (Mover("mot", J=0.2), Gear("fd", ratio=3.0), wheel()):
        t.add(b)
    for a, b in links:
        t.connect(a, b)
    with pytest.raises(TopologyError, match=pattern) as err:
        t.compile()
    assert len(err.value.problems) == 1


def split(**pg):
    t = Topology("t")
    for b in (Mover("gen", J=0.1), Mover("mot", J=0.1), Planetary("pg", gamma=2.6, **pg), wheel()):
        t.add(b)
    t.connect("gen", "pg.sun").connect("pg.carrier", "mot").connect("mot", "wh")
    return t


def test_planetary_with_free_massless_member_refused():
    with pytest.raises(
        TopologyError,
        match=r"planetary 'pg': ring is free and massless.*"
        r"connect pg.ring, ground it, or give J_ring > 0",
    ):
        split().compile()
    with pytest.raises(TopologyError, match=r"ring is free and massless"):
        split(J_ring=0.0).compile()


def test_planetary_free_member_with_inertia_or_ground_is_fine():
    assert split(J_ring=0.01).compile().states == ("w_gen", "w_wh")  # the ring couples them
    t = split()
    t.add(Ground("gnd"))
    t.connect("pg.ring", "gnd")
    model = t.compile()
    assert model.states == ("w_wh",)
    assert model.numeric().speed_ratio("gen") == pytest.approx(3.6)  # sun = (1 + gamma) carrier


def test_decoupled_on_a_connected_mover_refused():
    t = chain(Mover("mot", J=0.2, decoupled=True), Clutch("cl"), wheel())
    with pytest.raises(
        TopologyError,
        match=r"mover 'mot': decoupled = true, but it is "
        r"connected to the wheel 'wh'; remove decoupled",
    ):
        t.compile()


def test_ground_on_the_wheel_path_names_the_connection():
    t = chain(Mover("mot", J=0.2), Gear("fd", ratio=3.0), wheel())
    t.add(Ground("gnd"))
    t.connect("fd", "gnd")
    with pytest.raises(
        TopologyError,
        match=r"wheel 'wh' is held still by the ground: "
        r"connection 'fd -> gnd' \(ground 'gnd'\) ties the "
        r"rigidly linked blocks mot, fd, wh to the frame",
    ):
        t.compile()


def test_ground_behind_a_clutch_suggests_opening_it():
    t = chain(Mover("mot", J=0.2), Clutch("cl"), wheel())
    t.add(Ground("gnd"))
    t.connect("mot", "gnd")
    with pytest.raises(TopologyError, match=r"'mot -> gnd'.*open clutch 'cl' \(mode cl=open\)"):
        t.compile()
    assert t.compile({"cl": "open"}).states == ("w_wh",)


def test_planetary_held_still_names_the_ground_connections():
    t = Topology("t")
    for b in (Mover("mot", J=0.2), Planetary("pg", gamma=2.6), Ground("gnd"), wheel()):
        t.add(b)
    t.connect("pg.sun", "gnd").connect("pg.ring", "gnd")
    t.connect("mot", "pg.carrier").connect("mot", "wh")
    with pytest.raises(
        TopologyError,
        match=r"through the ground connections 'pg.sun -> gnd', "
        r"'pg.ring -> gnd'",
    ):
        t.compile()


@pytest.mark.parametrize(
    "name, pattern",
    [
        ("front motor", r"mover 'front motor': the name must not contain spaces, dots or '='"),
        ("tr=2", r"mover 'tr=2': the name must not contain"),
        ("__ground__", r"mover '__ground__': names starting with '__' are reserved"),
        ("m.1", r"mover 'm.1': the name must not contain spaces, dots"),
        ("", r"mover '': the name must be a non-empty string"),
        (3, r"mover 3: the name must be a non-empty string, got 3"),
    ],
)
def test_bad_block_names(name, pattern):
    t = chain(Mover("mot", J=0.2), wheel())
    t.add(Mover(name, J=0.1))
    with pytest.raises(TopologyError, match=pattern) as err:
        t.compile()
    assert len(err.value.problems) == 1


def test_hyphenated_name_is_accepted():
    """The FMU export names variables flat (``U_e-mot``), so only what breaks parsing is refused."""
    assert chain(Mover("e-mot", J=0.2), wheel()).compile().inputs == ("U_e-mot",)


def test_prefer_unknown_block():
    t = chain(Mover("mot", J=0.2), wheel()).prefer_states("mott")
    with pytest.raises(TopologyError, match=r"prefer: unknown block 'mott' \(did you mean 'mot'"):
        t.compile()


# TOML snippets: each is the only problem of its file (no follow-ons)

TOML_BASE = """\
{top}
[blocks.mot]
kind = "mover"
J = 0.2
{mot}
[blocks.x]
{x}
[blocks.wh]
kind = "wheel"
radius = 0.3
mass = 1200
J = 0.6
{connect}
"""
CHAIN = '[[connect]]\nfrom = "mot"\nto = "x"\n[[connect]]\nfrom = "x"\nto = "wh"\n'
GEAR = 'kind = "gear"\nratio = 3.0'
SPLIT = """\
[blocks.gen]
kind = "mover"
J = 0.1
[blocks.mot]
kind = "mover"
J = 0.1
[blocks.pg]
kind = "planetary"
gamma = 2.6
{pg}
[blocks.wh]
kind = "wheel"
radius = 0.3
mass = 1200
J = 0.6
[[connect]]
from = "gen"
to = "pg.sun"
[[connect]]
from = "pg.carrier"
to = "mot"
[[connect]]
from = "mot"
to = "wh"
{extra}
"""


def toml(x=GEAR, connect=CHAIN, top="", mot=""):
    return TOML_BASE.format(x=x, connect=connect, top=top, mot=mot)


def _number_cases():
    """Every numeric key of every kind, with a negative, NaN and infinite value."""
    keys = {  # kind -> (required keys of a valid block, numeric keys and whether > 0)
        "mover": ("", {"J": False, "b": False}),
        "gear": ("ratio = 3.0", {"ratio": True, "J": False, "b": False}),
        "transmission": ("ratios = [3.0, 2.0]", {"J": False, "b": False}),
        "shaft": ("k = 500.0", {"k": True, "c": False, "J": False, "b": False}),
    }
    for kind, (base, numeric) in keys.items():
        for key, positive in numeric.items():
            for value, fragment in (
                ("-1.5", "must be > 0, got -1.5" if positive else "must be >= 0, got -1.5"),
                ("nan", "must be finite, got nan"),
                ("-inf", "must be finite, got -inf"),
                ("true", "must be a number, got True"),
            ):
                lines = [f'kind = "{kind}"'] + [
                    ln for ln in base.splitlines() if not ln.startswith(f"{key} ")
                ]
                lines.append(f"{key} = {value}")
                yield pytest.param(
                    toml("\n".join(lines)),
                    f"{kind} 'x': {key} {fragment}",
                    id=f"{kind}-{key}={value}",
                )
    for value, fragment in (
        ("[3.0, -1.0]", "ratio of gear 2 must be > 0, got -1"),
        ("[3.0, nan]", "ratio of gear 2 must be finite"),
        ("[inf]", "ratio of gear 1 must be finite"),
        ("[true]", "ratio of gear 1 must be a number, got True"),
    ):
        yield pytest.param(
            toml(f'kind = "transmission"\nratios = {value}'),
            f"transmission 'x': {fragment}",
            id=f"ratios={value}",
        )
    for key in ("gamma", "J_sun", "J_carrier", "J_ring"):
        for value, fragment in (
            ("-2.0", "must be"),
            ("nan", "must be finite"),
            ("inf", "must be finite"),
            ('"big"', "must be a number"),
        ):
            pg = (f"{key} = {value}" if key != "gamma" else "").strip()
            text = SPLIT.format(pg=pg + "\nJ_ring = 0.01" * (key != "J_ring"), extra="")
            if key == "gamma":
                text = text.replace("gamma = 2.6", f"gamma = {value}")
            yield pytest.param(text, f"planetary 'pg': {key} {fragment}", id=f"pg-{key}={value}")
    for key in ("radius", "J", "b"):
        for value in ("-0.5", "nan", "inf"):
            text = toml().replace("radius = 0.3\n", "").replace("J = 0.6\n", "")
            text = text.replace("mass = 1200", f"mass = 1200\nradius = 0.3\n{key} = {value}")
            if key == "radius":
                text = text.replace("radius = 0.3\n", "", 1)
            yield pytest.param(text, f"wheel 'wh': {key} must be", id=f"wheel-{key}={value}")


TOML_CASES = [
    # kinds: the root cause once, never "unknown block 'x'" or "mot is not connected" after it
    pytest.param(
        toml('kind = "gaer"\nratio = 3.0'),
        "block 'x': unknown kind 'gaer' (did you mean 'gear'?",
        id="kind-misspelt",
    ),
    pytest.param(
        toml("ratio = 3.0"),
        "block 'x': missing 'kind' (one of clutch, gear, ground, mover, planetary,",
        id="kind-missing",
    ),
    pytest.param(
        toml('knd = "gear"\nratio = 3.0'),
        "block 'x': missing 'kind' (one of clutch, gear, ground, mover, planetary, shaft, "
        "transmission, wheel); is 'knd' a misspelt 'kind'?",
        id="kind-key-misspelt",
    ),
    pytest.param(
        toml("kind = 3"), "block 'x': kind must be a string (one of clutch,", id="kind-not-a-string"
    ),
    pytest.param(
        toml('kind = "gear"\nraito = 3.0'),
        "gear 'x': unknown key 'raito' (did you mean 'ratio'?",
        id="key-typo",
    ),
    pytest.param(
        toml('kind = "transmission"\nratio = 3.0'),
        "transmission 'x': unknown key 'ratio' (a transmission takes ratios = [...]",
        id="transmission-ratio",
    ),
    pytest.param(
        toml('kind = "transmission"\nratio = 3.0\nratios = [2.0]'),
        "transmission 'x': unknown key 'ratio'",
        id="transmission-ratio-and-ratios",
    ),
    # ports and connections
    pytest.param(
        toml(connect=CHAIN.replace('to = "x"', 'to = "x.inn"')),
        "connection 'mot -> x.inn': gear 'x' has no port 'inn' (did you mean 'in'?",
        id="port-misspelt",
    ),
    pytest.param(
        toml(connect=CHAIN.replace('"x"', '"xx"')),
        "connections 'mot -> xx', 'xx -> wh': unknown block 'xx' (did you mean 'x'?",
        id="block-misspelt-in-connections",
    ),
    pytest.param(
        toml(connect=CHAIN + '[[connect]]\nfrom = "mot"\nto = "x"\n'),
        "connection 'mot -> x' repeats connection 'mot -> x'",
        id="duplicate",
    ),
    pytest.param(
        toml(connect=CHAIN + '[[connect]]\nfrom = "x.in"\nto = "mot.out"\n'),
        "connection 'x.in -> mot.out' reverses connection 'mot -> x'",
        id="duplicate-reversed",
    ),
    pytest.param(
        toml(connect="", top="connect = [1]"),
        "connection #1: needs a table with 'from' and 'to' ([[connect]]), got 1",
        id="connect-not-tables",
    ),
    pytest.param(
        toml(connect="", top='connect = "mot"'),
        "'connect' must be an array of tables ([[connect]] with from and to), got 'mot'",
        id="connect-a-string",
    ),
    pytest.param(
        toml(connect=CHAIN.replace('to = "wh"', 'too = "wh"')),
        "connection #2: needs 'from' and 'to': missing 'to'; unknown key 'too' (did you mean 'to'?",
        id="connect-key-typo",
    ),
    pytest.param(
        toml(connect=CHAIN.replace('to = "wh"', "to = 2")),
        "connection #2: 'to' must be a block name",
        id="connect-not-a-name",
    ),
    pytest.param(
        toml(connect=CHAIN.replace("[[connect]]", "[[conect]]")),
        "unknown top-level key 'conect' (did you mean 'connect'?",
        id="connect-misspelt",
    ),
    # the semantic slips
    pytest.param(
        toml(mot="decoupled = true"),
        "mover 'mot': decoupled = true, but it is connected to the wheel 'wh'",
        id="decoupled-but-connected",
    ),
    pytest.param(
        SPLIT.format(pg="", extra=""),
        "planetary 'pg': ring is free and massless",
        id="planetary-free-member",
    ),
    pytest.param(
        toml(
            connect=CHAIN + '[[connect]]\nfrom = "x"\nto = "gnd"\n',
            top='[blocks.gnd]\nkind = "ground"',
        ),
        "wheel 'wh' is held still by the ground: connection 'x -> gnd' (ground 'gnd')",
        id="ground-on-wheel-path",
    ),
    # value types
    pytest.param(
        toml('kind = "transmission"\nratios = "abc"'),
        "transmission 'x': ratios must be a non-empty list, got 'abc'",
        id="ratios-a-string",
    ),
    pytest.param(
        toml('kind = "transmission"\nratios = 5'),
        "transmission 'x': ratios must be a non-empty list, got 5",
        id="ratios-number",
    ),
    pytest.param(
        toml('kind = "transmission"\nratios = []'),
        "transmission 'x': ratios must be a non-empty list, got []",
        id="ratios-empty",
    ),
    pytest.param(
        toml('kind = "transmission"\nratios = [3.0, 2.0]\ngear = 2.5'),
        "transmission 'x': gear must be an integer 1..2, got 2.5",
        id="gear-float",
    ),
    pytest.param(
        toml('kind = "transmission"\nratios = [3.0, 2.0]\ngear = true'),
        "transmission 'x': gear must be an integer 1..2, got True",
        id="gear-bool",
    ),
    pytest.param(
        toml('kind = "gear"\nratio = "3.0"'),
        "gear 'x': ratio must be a number, got '3.0'",
        id="ratio-a-string",
    ),
    pytest.param(
        toml('kind = "gear"\nratio = 0'), "gear 'x': ratio must be > 0, got 0", id="ratio-zero"
    ),
    pytest.param(
        toml('kind = "clutch"\nengaged = "yes"'),
        "clutch 'x': engaged must be true or false, got 'yes'",
        id="engaged-string",
    ),
    pytest.param(
        toml('kind = "shaft"\nflexible = "yes"'),
        "shaft 'x': flexible must be true or false, got 'yes'",
        id="flexible-string",
    ),
    pytest.param(
        toml('kind = "shaft"\nflexible = false\nk = 500.0'),
        "shaft 'x': flexible = false contradicts k = 500.0",
        id="flexible-false-k",
    ),
    pytest.param(toml(mot='role = "engien"'), "mover 'mot': role must be one of", id="role"),
    pytest.param(
        toml(mot='decoupled = "no"'),
        "mover 'mot': decoupled must be true or false, got 'no'",
        id="decoupled-str",
    ),
    pytest.param(
        toml(top="prefer = 5"),
        "'prefer' must be an array of block names (prefer = [\"tr\"]), got 5",
        id="prefer-number",
    ),
    pytest.param(
        toml(top='prefer = "x"'), "'prefer' must be an array of block names", id="prefer-string"
    ),
    pytest.param(
        toml(top='prefer = ["xx"]'),
        "prefer: unknown block 'xx' (did you mean 'x'?",
        id="prefer-unknown",
    ),
    pytest.param(
        toml(top="reductions = 5"),
        "'reductions' must be a table of [reductions.<name>] tables, got 5",
        id="reductions-number",
    ),
    pytest.param(
        toml(top="[reductions]\nb = 5"),
        "reduction 'b': expected a table with fast, slow and reaction, got 5",
        id="reduction-not-a-table",
    ),
    pytest.param(
        toml(top='[reductions.b]\nfast = "mot"'),
        "reduction 'b': missing slow, reaction (block names)",
        id="reduction-missing",
    ),
    pytest.param(
        toml(top='[reductions.b]\nfast = "mot"\nslow = "x"\nreaction = "mot"\ndefualt = 2.0'),
        "reduction 'b': unknown key 'defualt' (did you mean 'default'?",
        id="reduction-key-typo",
    ),
    pytest.param(
        toml(top='[reductions.b]\nfast = "mot"\nslow = "x"\nreaction = "mot"\ndefault = nan'),
        "reduction 'b': default must be finite and > 0, got nan",
        id="reduction-default-nan",
    ),
    pytest.param(
        toml(top='[reductions.b]\nfast = "mot"\nslow = "x"\nreaction = 1'),
        "reduction 'b': reaction must be a block name, got 1",
        id="reduction-type",
    ),
    pytest.param(
        toml(top="description = 3"), "'description' must be a string, got 3", id="description"
    ),
    pytest.param(
        "blocks = 5\n",
        "'blocks' must be a table of [blocks.<name>] tables, got 5",
        id="blocks-number",
    ),
    # names
    pytest.param(
        toml(
            top='[blocks."front motor"]\nkind = "mover"\nJ = 0.1\n'
            '[[connect]]\nfrom = "front motor"\nto = "wh"'
        ),
        "mover 'front motor': the name must not contain spaces, dots or '='",
        id="name-spaces",
    ),
    pytest.param(
        toml(
            top='[blocks.__ground__]\nkind = "mover"\nJ = 0.1\n'
            '[[connect]]\nfrom = "__ground__"\nto = "wh"'
        ),
        "mover '__ground__': names starting with '__' are reserved",
        id="name-reserved",
    ),
    *_number_cases(),
]


@pytest.mark.parametrize("text, fragment", TOML_CASES)
def test_toml_bad_input_is_one_problem(tmp_path, text, fragment):
    with pytest.raises(TopologyError) as err:
        load_topology(write(tmp_path, text)).compile()  # a grounded wheel shows at compile
    assert len(err.value.problems) == 1, err.value.problems
    assert fragment in err.value.problems[0]


@pytest.mark.parametrize("text, fragment", TOML_CASES)
def test_cli_show_bad_input_exit_2_one_line(tmp_path, capsys, text, fragment):
    code, out, err = run_cli(capsys, "show", str(write(tmp_path, text)), main=drivelines_main)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("drivelines: error: ")
    assert fragment in err and "Traceback" not in err


def test_toml_all_problems_of_a_file_together(tmp_path, capsys):
    text = toml('kind = "gaer"\nratio = 3.0', mot="b = -1", top="prefer = 5")
    with pytest.raises(TopologyError) as err:
        load_topology(write(tmp_path, text))
    assert len(err.value.problems) == 3
    code, out, err_text = run_cli(capsys, "show", str(write(tmp_path, text)), main=drivelines_main)
    assert code == 2 and out == "" and err_text.count("\n") == 1
    assert err_text.startswith("drivelines: error: 3 problems: t.toml: ")


def test_toml_connect_list_of_numbers_one_line_each(tmp_path):
    with pytest.raises(TopologyError) as err:
        load_topology(write(tmp_path, toml(connect="", top="connect = [1, 2]")))
    assert [p.split(": ", 2)[1] for p in err.value.problems] == ["connection #1", "connection #2"]
