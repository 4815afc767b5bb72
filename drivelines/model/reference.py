"""The DSL and TOML vocabulary reference, generated from the block definitions.

Sources of truth: each block class in :data:`drivelines.model.blocks.BLOCK_KINDS` (its ``fields``
ClassVar, dataclass defaults, ``port_names``, ``modes()``, ``parameters()`` and the numpydoc
*Parameters* section of its docstring, units in brackets) and the key tables of
:mod:`drivelines.model.topology`. The per-kind TOML examples below are the only hand-written part;
the tests load every one of them.

Regenerate ``docs/reference.md`` with ``python -m drivelines.model.reference > docs/reference.md``
(or ``drivelines reference``).
"""

from __future__ import annotations

import dataclasses
import inspect
import re
import sys
import tomllib
from dataclasses import dataclass

from drivelines.model.blocks import BLOCK_KINDS, Block, Planetary, Wheel
from drivelines.model.topology import REDUCTION_KEYS, TOML_TOP_LEVEL_KEYS

#: One ``[blocks.<name>]`` table per kind, setting every key of the kind.
KIND_EXAMPLES: dict[str, str] = {
    "mover": """[blocks.mot]
kind = "mover"
J = 0.05          # rotor inertia, kg·m²
b = 0.001         # viscous friction, N·m·s/rad
role = "motor"
decoupled = false
""",
    "clutch": """[blocks.cl]
kind = "clutch"
engaged = true    # default state; --mode cl=open or [modes.<name>] overrides it
""",
    "gear": """[blocks.fd]
kind = "gear"
ratio = 3.87      # w_in = 3.87 * w_out
J = 0.2
b = 0.001
""",
    "transmission": """[blocks.tr]
kind = "transmission"
ratios = [3.5, 2.1, 1.4, 1.0]
gear = 2          # default gear (1-based); --mode tr=3 selects another
J = 0.05
b = 0.001
""",
    "shaft": """[blocks.ds]
kind = "shaft"
flexible = true
k = 6000.0        # N·m/rad
c = 30.0          # N·m·s/rad
J = 0.01
b = 0.0
""",
    "planetary": """[blocks.pg]
kind = "planetary"
gamma = 2.6       # Z_ring / Z_sun
J_sun = 0.001
J_carrier = 0.01
J_ring = 0.02
""",
    "wheel": """[blocks.wh]
kind = "wheel"
radius = 0.297    # m
mass = 1300       # kg (the vehicle)
J = 0.6           # all wheels, kg·m²
b = 0.001
""",
    "ground": """[blocks.frame]
kind = "ground"
""",
}

_SOURCE = '[blocks.src]\nkind = "mover"\nJ = 0.1\n'
_VEHICLE = '[blocks.veh]\nkind = "wheel"\nradius = 0.3\nmass = 1000\n'
_PLANETARY = '[blocks.pg]\nkind = "planetary"\ngamma = 2.6\nJ_ring = 0.02\n'
#: How each kind's example is wrapped into a minimal topology: (other blocks, connections).
_WRAPPERS: dict[str, tuple[str, list[tuple[str, str]]]] = {
    "mover": (_VEHICLE, [("mot", "veh")]),
    "clutch": (_SOURCE + _VEHICLE, [("src", "cl"), ("cl", "veh")]),
    "gear": (_SOURCE + _VEHICLE, [("src", "fd"), ("fd", "veh")]),
    "transmission": (_SOURCE + _VEHICLE, [("src", "tr"), ("tr", "veh")]),
    "shaft": (_SOURCE + _VEHICLE, [("src", "ds"), ("ds", "veh")]),
    "planetary": (
        _SOURCE + _VEHICLE + '[blocks.gen]\nkind = "mover"\nJ = 0.05\n',
        [("src", "pg.carrier"), ("gen", "pg.sun"), ("pg.ring", "veh")],
    ),
    "wheel": (_SOURCE, [("src", "wh")]),
    "ground": (
        _SOURCE + _VEHICLE + _PLANETARY,
        [("src", "pg.sun"), ("pg.ring", "frame"), ("pg.carrier", "veh")],
    ),
}

#: A complete file using every top-level key.
COMPLETE_EXAMPLE = """name = "split_demo"
description = "power split with a lock-up clutch: every top-level key once"
prefer = ["mot"]

[blocks.ice]
kind = "mover"
role = "engine"
J = 0.15
b = 0.001

[blocks.cl]
kind = "clutch"

[blocks.gen]
kind = "mover"
role = "generator"
J = 0.05

[blocks.pg]
kind = "planetary"
gamma = 2.6

[blocks.mot]
kind = "mover"
role = "motor"
J = 0.05

[blocks.fd]
kind = "gear"
ratio = 3.87
J = 0.2

[blocks.wh]
kind = "wheel"
radius = 0.297
mass = 1300
J = 0.6

[reductions.beta]          # w_ice = beta * w_mot, held by the generator
fast = "ice"
slow = "mot"
reaction = "gen"
parameter = "beta"
default = 1.0

[modes.ev]                 # drivelines show FILE --mode ev
cl = "open"

[modes.hybrid]
cl = "engaged"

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
to = "fd"

[[connect]]
from = "fd"
to = "wh"
"""


@dataclass(frozen=True)
class KeyDoc:
    """One documented key of a block kind."""

    key: str
    type: str
    unit: str
    default: str
    meaning: str


def parse_parameters(doc: str | None) -> dict[str, tuple[str, str]]:
    """The numpydoc *Parameters* section: name -> (type text, description), names split at
    commas (``J, b : float, optional`` documents both)."""
    text = inspect.cleandoc(doc or "")
    lines = text.splitlines()
    out: dict[str, tuple[str, str]] = {}
    try:
        start = next(
            k
            for k in range(len(lines) - 1)
            if lines[k].strip() == "Parameters" and set(lines[k + 1].strip()) == {"-"}
        )
    except StopIteration:
        return out
    current: list[str] = []
    kind = ""
    desc: list[str] = []

    def flush():
        for name in current:
            out[name] = (kind, " ".join(desc))

    for k in range(start + 2, len(lines)):
        line = lines[k]
        if k + 1 < len(lines) and line.strip() and set(lines[k + 1].strip()) == {"-"}:
            break  # the next section
        if line and not line.startswith(" "):
            flush()
            names, _, kind = line.partition(" : ")
            current = [n.strip() for n in names.split(",")]
            kind, desc = kind.strip(), []
        elif line.strip():
            desc.append(line.strip())
    flush()
    return out


def _example_block(kind: str) -> Block:
    from drivelines.model.topology import topology_from_mapping

    data = tomllib.loads(minimal_topology(kind))
    topo = topology_from_mapping(data, name=f"example_{kind}")
    return next(b for b in topo.blocks.values() if b.kind == kind)


def minimal_topology(kind: str) -> str:
    """The kind's example wrapped into the smallest topology that loads (TOML text)."""
    others, connections = _WRAPPERS[kind]
    text = KIND_EXAMPLES[kind] + "\n" + others
    for a, b in connections:
        text += f'\n[[connect]]\nfrom = "{a}"\nto = "{b}"\n'
    return text


def _generic(symbol: str, name: str) -> str:
    return symbol[: -len(name)] + "<name>" if symbol.endswith("_" + name) else symbol


def key_docs(cls: type[Block]) -> list[KeyDoc]:
    """Documented keys of a block kind, in the order of ``cls.fields`` (then any others)."""
    documented = parse_parameters(cls.__doc__)
    defaults = {
        f.name: f.default for f in dataclasses.fields(cls) if f.default is not dataclasses.MISSING
    }
    order = list(cls.fields) + [k for k in documented if k not in cls.fields and k != "name"]
    out = []
    for key in order:
        if key not in documented:
            continue
        type_text, meaning = documented[key]
        m = re.search(r"\s*\[([^\]]+)\]", meaning)
        unit = m.group(1) if m else ""
        if m:
            meaning = (meaning[: m.start()] + meaning[m.end() :]).strip()
        default = defaults.get(key)
        if default is None or default == ():
            shown = "—" if "optional" in type_text else "required"
        elif isinstance(default, bool):
            shown = "true" if default else "false"
        elif isinstance(default, str):
            shown = f'"{default}"'
        else:
            shown = repr(default)
        out.append(KeyDoc(key, type_text.replace(", optional", ""), unit, shown, meaning))
    return out


def documented_keys(cls: type[Block]) -> set[str]:
    """Keys the kind's docstring documents (``name`` excluded: it is the table name)."""
    return set(parse_parameters(cls.__doc__)) - {"name"}


def _kind_section(kind: str, cls: type[Block]) -> list[str]:
    example = _example_block(kind)
    doc = inspect.cleandoc(cls.__doc__ or "")
    summary = doc.split("\n\n")[0].replace("\n", " ")
    body = [p.replace("\n", " ") for p in doc.split("\n\n")[1:] if not p.startswith("Parameters")]
    ports = ", ".join(f"`{p}`" for p in cls.port_names)
    if issubclass(cls, Planetary):
        ports += " (a connection always names the port: `<name>.sun` ...)"
    elif issubclass(cls, Wheel):
        ports += " (the wheel is only ever the target of a connection)"
    elif len(cls.port_names) > 1:
        ports += (
            f" (default: `{cls.port_names[0]}` when it is the target of a connection, "
            f"`{cls.port_names[-1]}` when it is the source)"
        )
    lines = [f"### `{kind}` — {cls.__name__}", "", summary, ""]
    lines += [p + "\n" for p in body if p.strip()]
    args = ", ".join(f"{k.key}=…" for k in key_docs(cls))
    lines += [f'DSL: `{cls.__name__}("{example.name}"{", " + args if args else ""})`', ""]
    docs = key_docs(cls)
    if docs:
        lines += ["| key | type | unit | default | meaning |", "|---|---|---|---|---|"]
        lines += [
            f"| `{d.key}` | {d.type} | {d.unit or '—'} | {d.default} | "
            f"{d.meaning.replace('|', '/')} |"
            for d in docs
        ]
    else:
        lines.append("Keys: none besides `kind`.")
    lines += ["", f"Ports: {ports}."]
    modes = example.modes()
    if modes:
        lines.append(
            f"Modes (of the example below): {', '.join(f'`{m}`' for m in modes)}; "
            f"default here `{example.default_mode()}`."
        )
    else:
        lines.append("Modes: none.")
    params = [f"`{_generic(p, example.name)}`" for p in example.parameters()]
    inputs = [
        f"`{_generic(ld.param, example.name)}`"
        for ld in example.loads()
        if ld.kind == "torque" and ld.param is not None
    ]
    lines.append(
        "Parameters (symbols, with every key of the example given): "
        + (", ".join(params) or "none")
        + "."
    )
    if inputs:
        lines.append(f"Inputs: {', '.join(inputs)} [N·m].")
    lines += ["", "```toml", KIND_EXAMPLES[kind].rstrip(), "```", ""]
    return lines


def reference_markdown() -> str:
    """The whole reference as markdown (deterministic: no dates, no paths)."""
    lines = [
        "# Driveline DSL and TOML reference",
        "",
        "<!-- Generated by `python -m drivelines.model.reference > docs/reference.md` from",
        "     drivelines/model/blocks.py and drivelines/model/topology.py;"
        " do not edit by hand. -->",
        "",
        "A topology is blocks plus connections. In Python: `Topology(name)`, `add(Block(...))`, "
        "`connect(a, b)` / `chain(a, b, c)`, `add_mode(name, {block: state})`, "
        "`add_reduction(Reduction(...))`, `prefer_states(*blocks)`; in TOML the keys below "
        "(`drivelines.model.toml_file.load_topology`). `Topology.to_toml()` writes the TOML back.",
        "",
        "Conventions: SI units; a ratio `i` gives `w_out = w_in / i` and multiplies torque; "
        "planetary `w_sun + gamma w_ring = (1 + gamma) w_carrier`. A connection goes from the "
        "side nearer the mover (`from`) to the side nearer the wheel (`to`). Parameter symbols "
        "are `<quantity>_<block name>`; in this reference `<name>` stands for the block name.",
        "",
        "## Top-level keys",
        "",
        "| key | meaning |",
        "|---|---|",
    ]
    lines += [f"| `{k}` | {v.replace('|', '/')} |" for k, v in TOML_TOP_LEVEL_KEYS.items()]
    lines += [
        "",
        "### `[[connect]]`",
        "",
        "| key | meaning |",
        "|---|---|",
        "| `from` | `block` or `block.port`, nearer the mover (a source's default port is "
        "its last) |",
        "| `to` | `block` or `block.port`, nearer the wheel (a target's default port is its "
        "first) |",
        "",
        "Several connections into one port form a torque junction (parallel hybrids). "
        "A planetary always needs the port (`pg.sun`, `pg.carrier`, `pg.ring`).",
        "",
        "### `[reductions.<name>]`",
        "",
        "| key | required | meaning |",
        "|---|---|---|",
    ]
    lines += [
        f"| `{k}` | {'yes' if req else 'no'} | {text} |"
        for k, (req, text) in REDUCTION_KEYS.items()
    ]
    lines += [
        "",
        "### `[modes.<name>]`",
        "",
        "A named operating mode: `block = state` for blocks that have modes (below). "
        'Blocks left out keep their defaults. Select it with `Topology.compile("ev")`, '
        "`drivelines show FILE --mode ev` (add `--mode BLOCK=STATE` pairs to override), "
        "list every combination with `drivelines modes FILE`.",
        "",
        "### A complete file",
        "",
        "```toml",
        COMPLETE_EXAMPLE.rstrip(),
        "```",
        "",
        "## Block kinds",
        "",
        "| kind | class | ports | modes | keys |",
        "|---|---|---|---|---|",
    ]
    for kind, cls in BLOCK_KINDS.items():
        example = _example_block(kind)
        modes = "gear number" if kind == "transmission" else (" / ".join(example.modes()) or "—")
        lines.append(
            f"| `{kind}` | `{cls.__name__}` | {', '.join(cls.port_names)} | {modes} | "
            f"{', '.join(cls.fields) or '—'} |"
        )
    lines.append("")
    for kind, cls in BLOCK_KINDS.items():
        lines += _kind_section(kind, cls)
    return "\n".join(lines).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    """``python -m drivelines.model.reference [-o FILE]``: print (or write) the reference."""
    import argparse

    from drivelines.fileio import write_atomic

    p = argparse.ArgumentParser(
        prog="python -m drivelines.model.reference",
        description="print the vocabulary reference (markdown)",
    )
    p.add_argument("-o", "--output", default=None, help="write to this file instead")
    args = p.parse_args(argv)
    text = reference_markdown()
    if args.output:
        write_atomic(args.output, lambda fh: fh.write(text))
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
