"""Write a topology as TOML text that :func:`drivelines.model.toml_file.load_topology` reads back.

``tomllib`` only reads; the vocabulary needs no more than strings, numbers, booleans, arrays
and tables, so a small emitter suffices (no dependency). Blocks are written with the keys that
differ from their defaults (a frozen dataclass cannot tell a default given explicitly from one
left out; both load back the same), floats with ``repr`` so they round-trip exactly.
"""

from __future__ import annotations

import dataclasses
import math
import re

from drivelines.errors import ParameterError

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def toml_key(key: str) -> str:
    """A bare key when allowed, else a quoted one."""
    return key if _BARE_KEY.match(key) else toml_string(key)


def toml_string(text: str) -> str:
    """A TOML basic string with the escapes the spec requires."""
    out = []
    for ch in text:
        code = ord(ch)
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif code < 0x20 or code == 0x7F:
            out.append(f"\\u{code:04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_value(value: object, where: str = "value") -> str:
    """A TOML value for a string, bool, int, float or a list/tuple of them."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        text = repr(value)
        return text if any(c in text for c in ".eEn") else text + ".0"
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v, where) for v in value) + "]"
    raise ParameterError(f"{where}: cannot write {value!r} ({type(value).__name__}) as TOML")


def _given_keys(block) -> dict[str, object]:
    """The block's TOML keys whose values differ from the dataclass defaults."""
    defaults = {
        f.name: f.default for f in dataclasses.fields(block) if f.default is not dataclasses.MISSING
    }
    out = {}
    for key in type(block).fields:
        value = getattr(block, key)
        if key in defaults and value == defaults[key] and type(value) is type(defaults[key]):
            continue
        out[key] = value
    return out


def topology_to_toml(topo) -> str:
    """The TOML text of a topology: name, description, prefer, blocks, reductions, modes,
    connections.

    Parameters
    ----------
    topo : Topology
        Any topology (it is not validated; invalid ones write invalid files).

    Returns
    -------
    str
        TOML text; ``topology_from_mapping(tomllib.loads(text))`` rebuilds an equal topology.
    """
    from drivelines.model.topology import Reduction

    lines = [
        f"# topology '{topo.name}' written by drivelines (Topology.to_toml)",
        f"name = {toml_string(topo.name)}",
    ]
    if topo.description:
        lines.append(f"description = {toml_string(topo.description)}")
    if topo.state_preference:
        lines.append(f"prefer = {toml_value(list(topo.state_preference))}")
    for name, block in topo.blocks.items():
        lines += ["", f"[blocks.{toml_key(name)}]", f"kind = {toml_string(block.kind)}"]
        for key, value in _given_keys(block).items():
            lines.append(f"{toml_key(key)} = {toml_value(value, f'{block.kind} {name!r}.{key}')}")
    red_defaults = {
        f.name: f.default
        for f in dataclasses.fields(Reduction)
        if f.default is not dataclasses.MISSING
    }
    for name, red in topo.reductions.items():
        lines += ["", f"[reductions.{toml_key(name)}]"]
        for key in ("fast", "slow", "reaction", "parameter", "default"):
            value = getattr(red, key)
            if key in red_defaults and value == red_defaults[key]:
                continue
            lines.append(f"{key} = {toml_value(value, f'reduction {name!r}.{key}')}")
    for name, mapping in topo.modes.items():
        lines += ["", f"[modes.{toml_key(name)}]"]
        lines += [
            f"{toml_key(str(k))} = {toml_value(v, f'mode {name!r}.{k}')}"
            for k, v in mapping.items()
        ]
    for c in topo.connections:
        lines += [
            "",
            "[[connect]]",
            f"from = {toml_string(c.source)}",
            f"to = {toml_string(c.target)}",
        ]
    return "\n".join(lines) + "\n"
