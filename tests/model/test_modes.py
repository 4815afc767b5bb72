"""Named operating modes: TOML [modes.<name>], Topology.add_mode, compile("ev1"), --mode NAME,
and ``drivelines modes`` (every combination of clutch states x gears, checked once each)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from drivelines.cli import main
from drivelines.errors import ParameterError, TopologyError
from drivelines.model import templates
from drivelines.model.blocks import Clutch, Gear, Ground, Mover, Shaft, Transmission, Wheel
from drivelines.model.modes import mode_combinations, mode_from_arguments, modes_report
from drivelines.model.toml_file import load_topology
from drivelines.model.topology import Topology
from tests._shared import run_cli

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples" / "topologies"


@pytest.fixture(scope="module")
def volt():
    return load_topology(EXAMPLES / "volt_like.toml")


@pytest.fixture(scope="module")
def p2():
    return load_topology(EXAMPLES / "p2_six_speed.toml")


def cli(capsys, *args):
    return run_cli(capsys, *args, main=main)


# -- the examples with named modes load ---------------------------------------------------------
def test_examples_with_named_modes_load(volt, p2):
    assert volt.modes == {
        "ev1": {"c1": "engaged", "c2": "open", "c3": "open"},
        "ev2": {"c1": "open", "c2": "engaged", "c3": "open"},
        "series": {"c1": "engaged", "c2": "open", "c3": "engaged"},
        "split": {"c1": "open", "c2": "engaged", "c3": "engaged"},
    }
    assert p2.modes == {"ev": {"cl": "open"}, "hybrid": {"cl": "engaged"}}


def test_compile_named_mode_equals_its_mapping(p2):
    ev = p2.compile("ev")
    assert ev.mode == {"cl": "open", "tr": 1}
    assert ev.states == p2.compile({"cl": "open"}).states
    assert ev.states == ("w_ice", "w_dmf", "w_tr", "w_wh", "dtheta_dmf", "dtheta_ds")
    hybrid = p2.compile(mode="hybrid")
    assert hybrid.mode["cl"] == "engaged" and len(hybrid.states) == 5


def test_dsl_add_mode_and_override():
    t = templates.generic()
    t.add_mode("coast", {"cl": "open", "tr": 4})
    assert t.modes == {"coast": {"cl": "open", "tr": 4}}
    assert t.mode_mapping("coast", {"tr": 2}) == {"cl": "open", "tr": 2}
    model = t.compile("coast")
    assert model.mode == {"cl": "open", "tr": 4}
    assert model.parameters["i_tr"] == 1.0  # fourth gear of the five-speed box
    assert model.states == ("w_gm", "w_wh")


def test_named_mode_plus_pairs(volt):
    assert mode_from_arguments(volt, ["ev1", "c3=engaged"]) == {
        "c1": "engaged",
        "c2": "open",
        "c3": "engaged",
    }
    assert mode_from_arguments(volt, ["c2=open"]) == {"c2": "open"}


# -- errors --------------------------------------------------------------------------------------
def test_unknown_mode_name_has_close_match(volt):
    with pytest.raises(
        TopologyError,
        match=r"unknown mode 'ev3' \(did you mean 'ev(1|2)'\? "
        r"valid: ev1, ev2, series, split\)",
    ):
        volt.compile("ev3")


BASE = """
[blocks.mot]
kind = "mover"
J = 0.2
[blocks.cl]
kind = "clutch"
[blocks.tr]
kind = "transmission"
ratios = [3.0, 1.5]
[blocks.wh]
kind = "wheel"
radius = 0.3
mass = 1000
[[connect]]
from = "mot"
to = "cl"
[[connect]]
from = "cl"
to = "tr"
[[connect]]
from = "tr"
to = "wh"
"""


def write(tmp_path, text, name="t.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "table, pattern",
    [
        (
            '[modes.ev]\nkl = "open"\n',
            r"mode 'ev', key 'kl': unknown block 'kl' "
            r"\(did you mean 'cl'\?",
        ),
        (
            '[modes.ev]\nmot = "open"\n',
            r"mode 'ev', key 'mot': mover 'mot' has no modes "
            r"\(blocks with modes: cl, tr\)",
        ),
        (
            '[modes.ev]\ncl = "opne"\n',
            r"mode 'ev', key 'cl': clutch 'cl': mode must be engaged or "
            r"open, got 'opne' \(did you mean 'open'\?",
        ),
        (
            "[modes.ev]\ntr = 3\n",
            r"mode 'ev', key 'tr': transmission 'tr': gear must be 1\.\.2, "
            r"got 3",
        ),
        ("modes = 3\n", r"'modes' must be tables \[modes.<name>\]"),
        ('[modes]\nev = "open"\n', r"mode 'ev': expected a table \[modes.ev\]"),
    ],
)
def test_bad_named_modes_in_toml(tmp_path, table, pattern):
    text = table + BASE if table.startswith("modes =") else BASE + table
    with pytest.raises(TopologyError, match=pattern):
        load_topology(write(tmp_path, text))


def test_bad_named_modes_listed_together(tmp_path):
    with pytest.raises(TopologyError, match=r"^2 problems: t\.toml: mode .a., key .kl.") as info:
        load_topology(write(tmp_path, BASE + '[modes.a]\nkl = "open"\ntr = 0\n'))
    assert len(info.value.problems) == 2


def test_dsl_bad_mode_definitions():
    t = templates.bev()
    t.add_mode("a", {"tr": 1}).add_mode("a", {"tr": 1}).add_mode("x=1", {}).add_mode("b", 3)
    with pytest.raises(TopologyError) as info:
        t.validate()
    text = str(info.value)
    assert "mode 'a' is defined twice" in text
    assert "mode name 'x=1' is invalid" in text
    assert "mode 'b': expected a table of block = state, got 3" in text


def test_cli_mode_errors(capsys, volt):
    code, out, err = cli(
        capsys, "show", str(EXAMPLES / "volt_like.toml"), "--mode", "ev1", "--mode", "series"
    )
    assert code == 2 and out == "" and "at most one named mode, got ev1, series" in err
    code, _, err = cli(capsys, "show", str(EXAMPLES / "volt_like.toml"), "--mode", "evv1")
    assert code == 2 and "unknown named mode of topology 'volt_like' (did you mean 'ev1'?" in err
    assert len(err.strip().splitlines()) == 1
    with pytest.raises(ParameterError, match=r"'c1' is a block \(c1=engaged\|open\)"):
        mode_from_arguments(volt, ["c1"])


# -- drivelines show --mode NAME -----------------------------------------------------------------
def test_show_named_mode_with_override(capsys):
    code, out, err = cli(
        capsys,
        "show",
        str(EXAMPLES / "p2_six_speed.toml"),
        "--mode",
        "ev",
        "--mode",
        "tr=3",
        "--json",
    )
    assert code == 0, err
    data = json.loads(out)
    assert data["mode"] == {"cl": "open", "tr": 3}
    assert data["parameters"]["i_tr"] == 1.81
    assert len(data["states"]) == 6


# -- mode combinations ---------------------------------------------------------------------------
def test_volt_combinations_and_named_matches(volt):
    combos = mode_combinations(volt)
    assert len(combos) == 8 and all(c.ok for c in combos)
    named = {n: c for c in combos for n in c.named}
    assert set(named) == {"ev1", "ev2", "series", "split"}
    assert all(len(c.named) <= 1 for c in combos)
    assert named["ev1"].mode == {"c3": "open", "c2": "open", "c1": "engaged"}
    assert named["ev1"].states == ("w_ice", "w_mg1", "w_mg2", "w_wh", "dtheta_hs")
    locked = next(c for c in combos if set(c.mode.values()) == {"engaged"})
    # everything engaged: engine and MG1 are held by the grounded ring; only MG2 acts
    assert locked.acting_inputs == ("U_mg2",)
    assert locked.inputs == ("U_ice", "U_mg1", "U_mg2")


def test_structural_pass_agrees_with_compile(p2):
    for c in mode_combinations(p2, {"tr": 2}):
        model = p2.compile(c.mode)
        assert model.states == c.states and model.inputs == c.inputs
        B = model.numeric().B
        acting = tuple(u for k, u in enumerate(model.inputs) if np.any(B[:, k] != 0))
        assert acting == c.acting_inputs


def test_named_mode_matches_every_gear(p2):
    combos = mode_combinations(p2)
    assert len(combos) == 12
    assert sum("ev" in c.named for c in combos) == 6
    assert {c.mode["tr"] for c in combos if "ev" in c.named} == {1, 2, 3, 4, 5, 6}
    report = modes_report(p2, combos)
    assert report["by_n_states"] == {"5": 6, "6": 6}
    assert report["n_compile"] == 12 and report["n_fail"] == 0


def test_failing_combinations_name_the_reason():
    # two paths mot -> wh: through the 2-speed box and through a fixed 3.0 gear; only gear 1
    # (ratio 3.0) is kinematically consistent. Both clutches open leave 'sh' without inertia.
    t = Topology("loop")
    t.add(Mover("mot", J=0.1))
    t.add(Transmission("tr", ratios=(3.0, 1.5)))
    t.add(Gear("fd", ratio=3.0))
    t.add(Wheel("wh", radius=0.3, mass=1000))
    t.chain("mot", "tr", "wh")
    t.chain("mot", "fd", "wh")
    combos = mode_combinations(t)
    assert [c.ok for c in combos] == [True, False]
    assert "over-constrained kinematics" in combos[1].error
    s = Topology("massless")
    for b in (
        Mover("mot", J=0.1),
        Clutch("c1"),
        Shaft("sh"),
        Clutch("c2"),
        Wheel("wh", radius=0.3, mass=1000),
    ):
        s.add(b)
    s.chain("mot", "c1", "sh", "c2", "wh")
    failed = [c for c in mode_combinations(s) if not c.ok]
    assert [c.mode for c in failed] == [{"c1": "open", "c2": "open"}]
    assert "degree of freedom without inertia" in failed[0].error


def big_box() -> Topology:
    """A 6-speed box and three clutches: 48 combinations."""
    t = Topology("big")
    t.add(Mover("ice", J=0.2, role="engine"))
    t.add(Clutch("k0"))
    t.add(Mover("em", J=0.05, role="motor"))
    t.add(Clutch("k1"))
    t.add(Transmission("tr", ratios=(4.6, 2.6, 1.8, 1.4, 1.0, 0.7), J=0.04))
    t.add(Clutch("k2"))
    t.add(Gear("fd", ratio=3.2, J=0.05))
    t.add(Wheel("wh", radius=0.3, mass=1500, J=1.0))
    t.chain("ice", "k0", "em", "k1", "tr", "k2", "fd", "wh")
    return t


def test_six_speed_three_clutches_and_the_limit():
    t = big_box()
    combos = mode_combinations(t)
    assert len(combos) == 48 and all(c.ok for c in combos)
    assert max(len(c.states) for c in combos) == 4  # every clutch open
    with pytest.raises(
        TopologyError,
        match=r"48 mode combinations \(k0 \(2\) x k1 \(2\) x "
        r"tr \(6\) x k2 \(2\)\) exceed the limit of 40",
    ):
        mode_combinations(t, limit=40)
    assert len(mode_combinations(t, {"tr": 3, "k0": "open"})) == 4


def test_cli_modes_text_json_and_pins(capsys):
    path = str(EXAMPLES / "volt_like.toml")
    code, out, err = cli(capsys, "modes", path)
    assert code == 0, err
    assert out.startswith("volt_like: 8 mode combinations (8 compile, 0 fail)")
    line = next(x for x in out.splitlines() if x.endswith("[ev1]"))
    assert "c3=open c2=open c1=engaged" in line and "5 states" in line
    assert "inputs U_mg2 (no effect: U_ice, U_mg1)" in out
    code, out, _ = cli(capsys, "modes", path, "--json", "--mode", "c3=open")
    data = json.loads(out)
    assert data["n_combinations"] == 4 and {c["mode"]["c3"] for c in data["combinations"]} == {
        "open"
    }
    code, out, err = cli(capsys, "modes", path, "--limit", "0")
    assert code == 2 and out == "" and "--limit: must be >= 1, got 0" in err
    code, out, err = cli(capsys, "modes", path, "--limit", "5")
    assert code == 2 and "8 mode combinations" in err and "exceed the limit of 5" in err


def test_cli_modes_template_without_modes(capsys):
    code, out, _ = cli(capsys, "modes", str(EXAMPLES / "prius_two_planetary.toml"))
    assert code == 0
    assert "1 mode combination (1 compile, 0 fail)" in out and "no block has modes" in out
    assert "2 states [w_ice, w_wh]" in out


def test_ground_with_modes_is_refused_as_mode_key():
    t = templates.bev()
    t.add(Ground("g"))
    t.connect("ps", "g")
    t.add_mode("x", {"g": "open"})
    with pytest.raises(TopologyError, match=r"mode 'x', key 'g': ground 'g' has no modes"):
        t.validate()
