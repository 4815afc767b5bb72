"""The TOML vocabulary of a topology: its keys, and building a :class:`Topology` from a mapping.

``topology_from_mapping`` reads what :mod:`drivelines.model.toml_file` parsed from a file (or any
mapping of the same shape); :mod:`drivelines.model.reference` documents the same tables.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from difflib import get_close_matches

from drivelines.errors import TopologyError, suggest
from drivelines.model.blocks import BLOCK_KINDS
from drivelines.model.topology import Reduction, Topology, _close_names, reduction_problems

__all__ = ["TOML_TOP_LEVEL_KEYS", "REDUCTION_KEYS", "topology_from_mapping"]

#: Top-level keys of a TOML topology file and what each means (the reference is generated
#: from this table, and ``topology_from_mapping`` accepts exactly these keys).
TOML_TOP_LEVEL_KEYS: dict[str, str] = {
    "name": "model name used in reports (default: the file name without .toml)",
    "description": "one-line description of the topology",
    "prefer": "array of block names whose speeds are preferred as states after the wheel",
    "blocks": 'one table [blocks.<name>] per block, with kind = "<kind>" and the kind\'s keys',
    "connect": 'array of tables [[connect]] with from = "<block>[.<port>]" (nearer the mover) '
    'and to = "<block>[.<port>]" (nearer the wheel)',
    "reductions": "tables [reductions.<name>] with fast, slow, reaction (block names) and "
    'optional parameter (default "beta") and default (1.0)',
    "modes": "tables [modes.<name>]: a named operating mode, block = state for blocks with "
    'modes (clutch = "engaged" | "open", transmission = gear number)',
}
#: Keys of a ``[reductions.<name>]`` table: key -> (required, meaning).
REDUCTION_KEYS: dict[str, tuple[bool, str]] = {
    "fast": (True, "block whose speed is imposed: w_fast = parameter * w_slow"),
    "slow": (True, "block the imposed speed is proportional to"),
    "reaction": (True, "mover whose torque holds the ratio (it leaves the inputs)"),
    "parameter": (False, 'name of the ratio parameter (default "beta")'),
    "default": (False, "default value of the ratio parameter [-] (default 1.0)"),
}


_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def topology_from_mapping(data: Mapping, name: str = "topology") -> Topology:
    """Build a topology from the TOML vocabulary (``blocks`` table and ``connect`` list).

    Every problem (unknown kind or key, bad value type, bad connection entry) is collected and
    raised together as one :class:`TopologyError`, each once: a block whose kind is bad is not
    reported again as an unknown block in the connections that name it.
    """
    problems: list[str] = []
    description = data.get("description", "")
    if not isinstance(description, str):
        problems.append(f"'description' must be a string, got {description!r}")
    given = data.get("name")
    if "name" in data and not isinstance(given, str):
        problems.append(f"'name' must be a string, got {given!r}")
    topo = Topology(given if isinstance(given, str) and given else name, str(description))
    known_top = TOML_TOP_LEVEL_KEYS
    meant: set[str] = set()  # top-level keys a misspelt key stands for: no follow-ons of absence
    for key in data:
        if key not in known_top:
            problems.append(f"unknown top-level key '{key}' ({suggest(key, known_top)})")
            meant.update(k for k in _close_names(key, known_top) if k not in data)
    blocks = data.get("blocks", {})
    if not isinstance(blocks, Mapping):
        problems.append(f"'blocks' must be a table of [blocks.<name>] tables, got {blocks!r}")
        blocks = {}
    elif not blocks and "blocks" not in meant:
        problems.append("no [blocks.<name>] tables found")
    if "connect" in meant:
        topo._unread_connections += 1
    quiet: list[str] = []
    for bname, spec in blocks.items():
        quiet += _block_from_spec(topo, str(bname), spec, problems)
    _connections_from_list(topo, data.get("connect", []), problems)
    _reductions_from_table(topo, data.get("reductions", {}), problems)
    prefer = data.get("prefer", [])
    if not isinstance(prefer, list) or not all(isinstance(p, str) for p in prefer):
        problems.append(
            f"'prefer' must be an array of block names (prefer = [\"tr\"]), got {prefer!r}"
        )
    elif prefer:
        topo.prefer_states(*prefer)
    modes = data.get("modes", {})
    if not isinstance(modes, Mapping):
        problems.append(f"'modes' must be tables [modes.<name>] of block = state, got {modes!r}")
        modes = {}
    for mname, spec in modes.items():
        if not isinstance(spec, Mapping):
            problems.append(
                f"mode '{mname}': expected a table [modes.{mname}] of block = state, got {spec!r}"
            )
            continue
        topo.add_mode(str(mname), spec)
    if blocks:  # without blocks every structural problem would be a follow-on
        problems += [
            p for p in topo.problems() if p not in problems and not p.startswith(tuple(quiet))
        ]
    if problems:
        raise TopologyError(problems)
    return topo


def _block_from_spec(topo: Topology, bname: str, spec: object, problems: list[str]) -> list[str]:
    """Add the block a ``[blocks.<name>]`` table describes, or record why it cannot be built.

    Returns the prefixes of the block's follow-on problems to leave out: a misspelt key is the
    root cause of "<the key it meant> is required".
    """
    kinds = ", ".join(sorted(BLOCK_KINDS))
    kind = spec.get("kind") if isinstance(spec, Mapping) else None
    cls = BLOCK_KINDS.get(kind) if isinstance(kind, str) else None
    if not isinstance(spec, Mapping):
        problems.append(
            f"block '{bname}': expected a table ([blocks.{bname}] with kind = ...), got {spec!r}"
        )
    elif "kind" not in spec:
        near = get_close_matches("kind", [str(k) for k in spec], n=1, cutoff=0.6)
        typo = f"; is '{near[0]}' a misspelt 'kind'?" if near else ""
        problems.append(f"block '{bname}': missing 'kind' (one of {kinds}){typo}")
    elif not isinstance(kind, str):
        problems.append(f"block '{bname}': kind must be a string (one of {kinds}), got {kind!r}")
    elif cls is None:
        problems.append(f"block '{bname}': unknown kind {kind!r} ({suggest(kind, BLOCK_KINDS)})")
    if cls is None or not isinstance(spec, Mapping):  # (no cls without a table)
        topo._unbuilt.add(bname)
        return []
    kwargs: dict[str, object] = {}
    meant: set[str] = set()
    for key, value in spec.items():
        if key == "kind":
            continue
        if key not in cls.fields:
            hint = cls.keyword_hints.get(key, "")
            problems.append(
                f"{kind} '{bname}': unknown key '{key}' ("
                + (f"{hint}; " if hint else "")
                + f"{suggest(key, cls.fields)})"
            )
            meant.update(k for k in _close_names(key, cls.fields) if k not in spec)
            if key == "ratio" and "ratios" not in spec:
                meant.add("ratios")
            continue
        if key == "ratios" and isinstance(value, list):
            value = tuple(value)
        kwargs[key] = value
    block = topo.add(cls(bname, **kwargs))
    return [f"{block._where()}: {k} " for k in meant]


def _connections_from_list(topo: Topology, connections: object, problems: list[str]) -> None:
    """Add the ``[[connect]]`` entries; a malformed entry is reported once, not as follow-ons."""
    if not isinstance(connections, list):
        problems.append(
            f"'connect' must be an array of tables ([[connect]] with from and to), "
            f"got {connections!r}"
        )
        topo._unread_connections += 1
        return
    for k, entry in enumerate(connections, start=1):
        if not isinstance(entry, Mapping):
            problems.append(
                f"connection #{k}: needs a table with 'from' and 'to' ([[connect]]), got {entry!r}"
            )
            topo._unread_connections += 1
            continue
        missing = [x for x in ("from", "to") if x not in entry]
        notes = [
            f"unknown key '{x}' ({suggest(x, ('from', 'to'))})"
            for x in entry
            if x not in ("from", "to")
        ]
        if missing:
            notes.insert(0, "missing " + " and ".join(f"'{x}'" for x in missing))
            problems.append(f"connection #{k}: needs 'from' and 'to': " + "; ".join(notes))
            topo._unread_connections += 1
            continue
        if notes:
            problems.append(f"connection #{k}: " + "; ".join(notes))
        bad = [
            f'\'{x}\' must be a block name ("block" or "block.port"), got {entry[x]!r}'
            for x in ("from", "to")
            if not isinstance(entry[x], str)
        ]
        if bad:
            problems.append(f"connection #{k}: " + "; ".join(bad))
            topo._unread_connections += 1
            continue
        topo.connect(entry["from"], entry["to"])


_REDUCTION_KEYS = tuple(REDUCTION_KEYS)


def _reductions_from_table(topo: Topology, table: object, problems: list[str]) -> None:
    """Add the ``[reductions.<name>]`` tables, reporting every bad entry by name and key."""
    if not isinstance(table, Mapping):
        problems.append(
            f"'reductions' must be a table of [reductions.<name>] tables, got {table!r}"
        )
        return
    for rname, spec in table.items():
        where = f"reduction '{rname}'"
        if not isinstance(spec, Mapping):
            problems.append(f"{where}: expected a table with fast, slow and reaction, got {spec!r}")
            continue
        bad = [
            f"unknown key '{k}' ({suggest(k, _REDUCTION_KEYS)})"
            for k in spec
            if k not in _REDUCTION_KEYS
        ]
        missing = [k for k in ("fast", "slow", "reaction") if k not in spec]
        if missing:
            bad.append(f"missing {', '.join(missing)} (block names)")
        bad += reduction_problems(spec)
        parameter = spec.get("parameter", "beta")
        default = spec.get("default", 1.0)
        if bad:
            problems += [f"{where}: {b}" for b in bad]
            continue
        topo.add_reduction(
            Reduction(
                str(rname), spec["fast"], spec["slow"], spec["reaction"], parameter, float(default)
            )
        )
