"""A value of the wrong TOML type under every key of the topology and vehicle file schemas is one
error line naming the file, the table or block, the key, the expected type and what was found
(issue 11: ``prefer = 5``, ``reductions = [1, 2]`` ... used to be TypeError/AttributeError).

The cases are generated from the schemas (the block kinds' documented keys, the top-level and
reduction keys of a topology, :func:`drivelines.vehicle.schema.field_types`), so a new key is
covered as soon as it is declared; a new *type* of key fails here until it gets wrong values.
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path

import pytest

from drivelines.errors import DrivelineError
from drivelines.model.blocks import BLOCK_KINDS
from drivelines.model.reference import key_docs, minimal_topology
from drivelines.model.templates import get as template
from drivelines.model.toml_file import load_topology
from drivelines.model.topology_mapping import REDUCTION_KEYS, TOML_TOP_LEVEL_KEYS
from drivelines.vehicle import schema
from drivelines.vehicle.vehicle import get_vehicle
from tests._shared import run_cli

REPO = Path(__file__).resolve().parents[2]
BEVX = REPO / "drivelines" / "data" / "vehicles" / "bevx.toml"
EXAMPLE_TOPOLOGY = REPO / "examples" / "topologies" / "p2_six_speed.toml"

# wrong values for each expected type (every TOML type except the right one, and NaN for numbers)
WRONG = {
    "number": ["x", True, [1.0, 2.0], {"a": 1.0}],
    "integer": [2.5, "x", True, [1]],
    "bool": ["yes", 1, [True]],
    "text": [5, True, ["a"], {"a": 1}],
    "numbers": [5, "abc", {"a": 1.0}, ["x"], [[1.0]]],
    "names": [5, "tr", {"a": 1}, [5]],
    "table": [5, "x", [1, 2], True],
    "tables": [5, "x", [1], {"a": 1}],
}
# documented block key types (numpydoc) -> the wrong values above
DOC_TYPES = {
    "float": "number",
    "int": "integer",
    "bool": "bool",
    "str": "text",
    "sequence of float": "numbers",
}
TOP_TYPES = {
    "name": "text",
    "description": "text",
    "prefer": "names",
    "blocks": "table",
    "connect": "tables",
    "reductions": "table",
    "modes": "table",
}
REDUCTION_TYPES = {
    "fast": "text",
    "slow": "text",
    "reaction": "text",
    "parameter": "text",
    "default": "number",
}


def toml_inline(value: object) -> str:
    """A value as TOML inline text (enough for the wrong values above)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return "nan" if math.isnan(value) else repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_inline(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {toml_inline(v)}" for k, v in value.items()) + " }"
    raise TypeError(value)


def toml_text(data: dict, prefix: tuple[str, ...] = ()) -> str:
    """A nested mapping as TOML: scalars and arrays inline, tables as [a.b] sections."""
    lines = [f"{k} = {toml_inline(v)}" for k, v in data.items() if not isinstance(v, dict)]
    header = [f"[{'.'.join(prefix)}]"] if prefix and (lines or not data) else []
    out = header + lines
    out += [toml_text(v, prefix + (k,)) for k, v in data.items() if isinstance(v, dict)]
    return "\n".join(out) + "\n"


def _one_line(exc: BaseException) -> str:
    text = str(exc)
    assert "\n" not in text
    return text


def _topology_error(tmp_path: Path, data: dict) -> str:
    path = tmp_path / "t.toml"
    path.write_text(toml_text(data), encoding="utf-8")
    with pytest.raises(DrivelineError) as info:
        load_topology(path).compile()
    return _one_line(info.value)


# --- topology files -----------------------------------------------------------------------------
def _block_cases():
    for kind, cls in BLOCK_KINDS.items():
        for doc in key_docs(cls):
            for bad in WRONG[DOC_TYPES[doc.type]]:  # KeyError: a new key type needs wrong values
                yield pytest.param(kind, doc.key, bad, id=f"{kind}.{doc.key}={bad!r}")


@pytest.mark.parametrize("kind, key, bad", list(_block_cases()))
def test_block_key_of_the_wrong_type(tmp_path, kind, key, bad):
    data = tomllib.loads(minimal_topology(kind))
    name = next(n for n, b in data["blocks"].items() if b["kind"] == kind)
    data["blocks"][name][key] = bad
    if key == "ratios" and isinstance(bad, list):
        data["blocks"][name]["gear"] = 1  # the gear stays in range: only the type is wrong
    message = _topology_error(tmp_path, data)
    assert message.startswith(f"t.toml: {kind} '{name}': "), message
    label = "ratio of gear 1" if key == "ratios" and isinstance(bad, list) and bad else key
    assert re.search(rf"{label} must (be|lie)", message), message
    assert repr(bad[0] if label != key else bad) in message, message


def test_every_block_key_is_documented_and_typed():
    for kind, cls in BLOCK_KINDS.items():
        assert {d.key for d in key_docs(cls)} == set(cls.fields), kind


@pytest.mark.parametrize(
    "key, bad",
    [(k, bad) for k, t in TOP_TYPES.items() for bad in WRONG[t]],
    ids=lambda x: repr(x),
)
def test_top_level_key_of_the_wrong_type(tmp_path, key, bad):
    assert set(TOP_TYPES) == set(TOML_TOP_LEVEL_KEYS)  # a new top-level key needs its type here
    data = tomllib.loads(EXAMPLE_TOPOLOGY.read_text(encoding="utf-8"))
    data[key] = bad
    message = _topology_error(tmp_path, data)
    if key == "connect" and bad == [1]:  # an array, but of a number: named by its position
        assert message == (
            "t.toml: connection #1: needs a table with 'from' and 'to' ([[connect]]), got 1"
        )
        return
    assert message.startswith("t.toml: ") and f"'{key}' must be" in message, message
    assert repr(bad) in message, message


def _split_data() -> dict:
    return tomllib.loads(template("split").to_toml())


@pytest.mark.parametrize(
    "key, bad",
    [(k, bad) for k, t in REDUCTION_TYPES.items() for bad in WRONG[t]],
    ids=lambda x: repr(x),
)
def test_reduction_key_of_the_wrong_type(tmp_path, key, bad):
    assert set(REDUCTION_TYPES) == set(REDUCTION_KEYS)
    data = _split_data()
    data["reductions"]["beta"][key] = bad
    message = _topology_error(tmp_path, data)
    assert "t.toml: reduction 'beta': " in message and key in message, message
    assert repr(bad) in message, message


@pytest.mark.parametrize("key", ["from", "to"])
@pytest.mark.parametrize("bad", WRONG["text"], ids=repr)
def test_connection_end_of_the_wrong_type(tmp_path, key, bad):
    data = tomllib.loads(EXAMPLE_TOPOLOGY.read_text(encoding="utf-8"))
    data["connect"][1][key] = bad
    message = _topology_error(tmp_path, data)
    assert "t.toml: connection #2: " in message and f"'{key}' must be" in message, message


@pytest.mark.parametrize(
    "block, bad",
    # a clutch also takes true/false and 1/0 for engaged/open (as --mode cl=1 does)
    [("cl", b) for b in (5, ["open"], {"a": 1})]
    + [("tr", b) for b in ("x", 2.5, True, [1], {"a": 1})],
    ids=repr,
)
def test_mode_state_of_the_wrong_type(tmp_path, block, bad):
    data = tomllib.loads(EXAMPLE_TOPOLOGY.read_text(encoding="utf-8"))
    data["modes"]["ev"][block] = bad
    message = _topology_error(tmp_path, data)
    assert "t.toml: " in message and f"'{block}'" in message and "ev" in message, message


@pytest.mark.parametrize("bad", [{"a": 1}, 5, "x", [1, 2]], ids=repr)
def test_a_mode_that_is_not_a_table(tmp_path, bad):
    data = tomllib.loads(EXAMPLE_TOPOLOGY.read_text(encoding="utf-8"))
    data["modes"]["ev"] = bad
    if isinstance(bad, dict):
        data["modes"]["ev"] = {"cl": bad}
    message = _topology_error(tmp_path, data)
    assert "t.toml: " in message and "ev" in message, message


# --- vehicle files ------------------------------------------------------------------------------
_NAMES = {"components": "battery", "movers": "ice", "driveline": "i_fd", "sources": "aux_w"}


def _concrete(path: tuple[str, ...]) -> tuple[str, ...]:
    """A schema path with ``ANY`` replaced by a name (a template key for component 'motor')."""
    out = []
    for i, part in enumerate(path):
        if part == schema.ANY:
            part = "motor" if "{c}" in "".join(path) else _NAMES[path[i - 1]]
        out.append(part.format(c="motor") if "{c}" in part else part)
    return tuple(out)


_KIND_OF = {schema.NUMBER: "number", schema.TEXT: "text", schema.TABLE: "table"}


def _vehicle_cases():
    for path, want in schema.field_types().items():
        for bad in WRONG[_KIND_OF[want]] + ([math.nan, math.inf] if want == schema.NUMBER else []):
            yield pytest.param(_concrete(path), want, bad, id=f"{'.'.join(path)}={bad!r}")


def _nest(path: tuple[str, ...], value: object) -> dict:
    out: dict = {"name": "typed", "based_on": str(BEVX)}
    node = out
    for part in path[:-1]:
        node = node.setdefault(part, {})
    node[path[-1]] = value
    return out


@pytest.mark.parametrize("path, want, bad", list(_vehicle_cases()))
def test_vehicle_key_of_the_wrong_type(tmp_path, path, want, bad):
    file = tmp_path / "typed.toml"
    file.write_text(toml_text(_nest(path, bad)), encoding="utf-8")
    with pytest.raises(DrivelineError) as info:
        get_vehicle(str(file))
    message = _one_line(info.value)
    dotted = re.escape(".".join(path))
    expected = "finite" if isinstance(bad, float) and not math.isfinite(bad) else re.escape(want)
    assert re.match(rf"vehicle file 'typed\.toml': {dotted}: must be {expected}, got ", message), (
        message
    )


def test_the_vehicle_schema_covers_every_key_of_the_bundled_files():
    top = {p[0] for p in schema.field_types()}
    assert top == schema.TOP_KEYS
    types = schema.field_types()
    for file in sorted((REPO / "drivelines" / "data" / "vehicles").glob("*.toml")) + sorted(
        (REPO / "examples" / "vehicles").glob("*.toml")
    ):
        for path, _ in schema._entries(tomllib.loads(file.read_text(encoding="utf-8"))):
            if path[0] != "topology" or path[1:2] in ((), ("template",), ("file",)):
                assert schema._expected(types, path) is not None, (file.name, path)


def test_wrong_type_through_the_cli_is_one_line_exit_2(capsys, tmp_path):
    from ems.cli import main

    file = tmp_path / "typed.toml"
    file.write_text(toml_text(_nest(("components",), 5)), encoding="utf-8")
    code, out, err = run_cli(capsys, "run", str(file), "udds", main=main)
    assert code == 2 and out == ""
    assert err.strip() == (
        "ems: error: vehicle file 'typed.toml': components: must be a table, got 5 (a number)"
    )


# --- the Python DSL's arguments of the wrong type -----------------------------------------------
def _dsl_cases():
    from drivelines.model.topology import Reduction

    red = {"fast": "mot", "slow": "mot", "reaction": "mot"}
    return [
        ("prefer", lambda t: t.prefer_states(5).compile(), r"prefer: expected block names.*got 5"),
        ("prefer-list", lambda t: t.prefer_states(["tr"]).compile(), r"got \['tr'\]"),
        ("reduction", lambda t: t.add_reduction(5).compile(), r"expects a Reduction, got 5"),
        (
            "reduction-fast",
            lambda t: t.add_reduction(Reduction("r", **{**red, "fast": 5})).compile(),
            r"reduction 'r': fast must be a block name, got 5",
        ),
        (
            "reduction-default",
            lambda t: t.add_reduction(Reduction("r", **red, default="x")).compile(),
            r"reduction 'r': default must be a number, got 'x'",
        ),
        ("mode", lambda t: t.compile(5), r"mode must be a mode name or a mapping.*got 5"),
        ("outputs", lambda t: t.compile(outputs=[5]), r"output 5: must be a block name"),
        ("reduce", lambda t: t.compile(reduction=5), r"reduction must be a reduction name"),
        ("prefer-arg", lambda t: t.compile(prefer=[5]), r"prefer: expected block names"),
        ("add", lambda t: (t.add(5), t.compile()), r"add\(\) expects a Block, got 5"),
    ]


@pytest.mark.parametrize("what, call, match", _dsl_cases(), ids=[c[0] for c in _dsl_cases()])
def test_dsl_argument_of_the_wrong_type(what, call, match):
    from drivelines.errors import TopologyError

    with pytest.raises(TopologyError, match=match) as info:
        call(template("bev"))
    _one_line(info.value)


def test_dsl_topology_name_and_description_must_be_strings():
    from drivelines.errors import TopologyError
    from drivelines.model.topology import Topology

    with pytest.raises(TopologyError, match=r"topology name must be a string, got 5"):
        Topology(5).validate()
    with pytest.raises(TopologyError, match=r"topology description must be a string, got 3"):
        Topology("t", description=3).validate()


def test_one_output_given_as_a_string_is_one_output():
    assert template("bev").compile(outputs="mot").outputs == ("v_veh", "w_mot")
