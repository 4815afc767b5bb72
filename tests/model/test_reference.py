"""docs/reference.md is generated from the block definitions; every key it documents is accepted
and every accepted key is documented; every example in it loads."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import pytest

from drivelines.cli import main
from drivelines.errors import TopologyError
from drivelines.model.blocks import BLOCK_KINDS
from drivelines.model.reference import (
    COMPLETE_EXAMPLE,
    KIND_EXAMPLES,
    documented_keys,
    key_docs,
    minimal_topology,
    parse_parameters,
    reference_markdown,
)
from drivelines.model.reference import main as reference_main
from drivelines.model.topology import REDUCTION_KEYS, TOML_TOP_LEVEL_KEYS, topology_from_mapping
from tests._shared import run_cli

ROOT = Path(__file__).resolve().parents[2]
KINDS = list(BLOCK_KINDS)


def test_docs_reference_is_up_to_date():
    text = (ROOT / "docs" / "reference.md").read_text(encoding="utf-8")
    assert text == reference_markdown(), (
        "docs/reference.md is stale: python -m drivelines.model.reference > docs/reference.md"
    )


@pytest.mark.parametrize("kind", KINDS)
def test_documented_keys_equal_accepted_keys(kind):
    cls = BLOCK_KINDS[kind]
    documented, accepted = documented_keys(cls), set(cls.fields)
    assert not accepted - documented, f"{kind}: undocumented keys {accepted - documented}"
    assert not documented - accepted, f"{kind}: documented but not accepted {documented - accepted}"
    for doc in key_docs(cls):
        assert doc.type and doc.meaning, doc
        if doc.type.startswith("float"):
            assert doc.unit, f"{kind}.{doc.key}: a number without a unit in brackets"


@pytest.mark.parametrize("kind", KINDS)
def test_every_documented_key_is_accepted(kind):
    cls = BLOCK_KINDS[kind]
    example = tomllib.loads(KIND_EXAMPLES[kind])["blocks"]
    ((name, table),) = example.items()
    assert table["kind"] == kind
    # the example shows every key of the kind
    assert set(table) - {"kind"} == set(cls.fields)
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in table.items() if k != "kind"}
    block = cls(name, **kwargs)  # the DSL accepts every documented key
    assert block.problems() == []
    defaults = {f.name: f.default for f in dataclasses.fields(cls)}
    for key in documented_keys(cls):
        assert getattr(block, key) == kwargs.get(key, defaults.get(key))
    loaded = topology_from_mapping(tomllib.loads(minimal_topology(kind))).blocks[name]
    assert loaded == block  # and so does TOML, to the same block


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_example_loads_and_compiles(kind):
    topo = topology_from_mapping(tomllib.loads(minimal_topology(kind)), name=kind)
    model = topo.compile()
    assert model.states and model.inputs
    assert any(b.kind == kind for b in topo.blocks.values())


def test_complete_example_uses_every_top_level_key_and_loads():
    data = tomllib.loads(COMPLETE_EXAMPLE)
    assert set(data) == set(TOML_TOP_LEVEL_KEYS)
    assert set(data["reductions"]["beta"]) == set(REDUCTION_KEYS)
    topo = topology_from_mapping(data, name="file")
    assert topo.name == "split_demo"
    assert topo.modes == {"ev": {"cl": "open"}, "hybrid": {"cl": "engaged"}}
    assert topo.compile("ev").states == ("w_ice", "w_gen", "w_wh")
    assert topo.compile("hybrid", reduction="beta").states == ("w_wh",)


def test_unknown_top_level_and_reduction_keys_are_refused():
    data = tomllib.loads(COMPLETE_EXAMPLE)
    data["mode"] = data.pop("modes")
    data["reductions"]["beta"]["reacton"] = "gen"
    with pytest.raises(TopologyError) as info:
        topology_from_mapping(data)
    text = str(info.value)
    assert "unknown top-level key 'mode' (did you mean 'modes'?" in text
    assert "reduction 'beta': unknown key 'reacton' (did you mean 'reaction'?" in text


def test_parse_parameters_numpydoc():
    doc = """Summary.

    Parameters
    ----------
    a, b : float, optional
        Two numbers [m],
        on two lines.
    c : str
        A name.

    Returns
    -------
    x : int
        Not a parameter.
    """
    assert parse_parameters(doc) == {
        "a": ("float, optional", "Two numbers [m], on two lines."),
        "b": ("float, optional", "Two numbers [m], on two lines."),
        "c": ("str", "A name."),
    }
    assert parse_parameters("No sections.") == {}


def test_reference_has_every_kind_port_and_mode():
    text = reference_markdown()
    for kind, cls in BLOCK_KINDS.items():
        assert f"### `{kind}` — {cls.__name__}" in text
        for port in cls.port_names:
            assert f"`{port}`" in text
    assert "Modes (of the example below): `engaged`, `open`" in text
    assert "`k_<name>`" in text and "`U_<name>` [N·m]" in text
    assert "| `radius` | float | m | required |" in text


def test_reference_cli_and_module(capsys, tmp_path):
    code, out, _ = run_cli(capsys, "reference", main=main)
    assert code == 0 and out == reference_markdown()
    target = tmp_path / "ref.md"
    assert reference_main(["-o", str(target)]) == 0
    assert target.read_text(encoding="utf-8") == reference_markdown()
