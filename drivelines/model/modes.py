"""Operating-mode combinations of a topology: which clutch states x gears compile, and to what.

A topology's blocks with modes (clutches: ``engaged``/``open``; transmissions: gear ``1..n``)
span a product of combinations. :func:`mode_combinations` checks each one once, through the
compiler's structural pass (kinematics and the inertia of every degree of freedom, without
inverting the inertia matrix), so a six-speed box with three clutches (48 combinations) is
listed in well under a second per combination; combinations that fail say why.

``drivelines modes FILE`` prints the result; ``--mode`` on ``drivelines show`` takes a named
mode and/or ``BLOCK=STATE`` pairs (:func:`mode_from_arguments`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from drivelines.cli_support import parse_pairs
from drivelines.errors import DrivelineError, ParameterError, TopologyError, suggest
from drivelines.model.topology import Topology

#: Default largest number of combinations :func:`mode_combinations` checks.
MAX_COMBINATIONS = 256


@dataclass(frozen=True)
class ModeCombination:
    """One combination of block modes and what it compiles to.

    Attributes
    ----------
    mode : dict
        Block -> state for every block with modes.
    states, inputs, acting_inputs : tuple of str
        States, inputs and the inputs whose torque reaches a degree of freedom (empty on failure).
    error : str or None
        Why the combination does not compile (``None`` when it does).
    named : tuple of str
        Named modes whose every given key agrees with this combination.
    """

    mode: dict[str, object]
    states: tuple[str, ...] = ()
    inputs: tuple[str, ...] = ()
    acting_inputs: tuple[str, ...] = ()
    error: str | None = None
    named: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return self.error is None

    def to_dict(self) -> dict:
        return {
            "mode": {k: v for k, v in self.mode.items()},
            "ok": self.ok,
            "n_states": len(self.states),
            "states": list(self.states),
            "inputs": list(self.inputs),
            "acting_inputs": list(self.acting_inputs),
            "named": list(self.named),
            "error": self.error,
        }


def mode_from_arguments(topo: Topology, items: Sequence[str]) -> dict[str, object]:
    """Turn ``--mode`` arguments into a block -> state mapping.

    An item without ``=`` is a named mode (at most one); ``BLOCK=STATE`` items override it.

    >>> from drivelines.model.toml_file import load_topology
    >>> t = load_topology("examples/topologies/volt_like.toml")
    >>> mode_from_arguments(t, ["ev1", "c3=engaged"])
    {'c1': 'engaged', 'c2': 'open', 'c3': 'engaged'}
    """
    names = [s.strip() for s in items if "=" not in s]
    if len(names) > 1:
        raise ParameterError(f"--mode: at most one named mode, got {', '.join(names)}")
    pairs = parse_pairs([s for s in items if "=" in s], "--mode")
    if names and names[0] not in topo.modes:
        name, blocks = names[0], topo.blocks
        if name in blocks and blocks[name].modes():
            raise ParameterError(
                f"--mode '{name}': expected BLOCK=STATE or a named mode; "
                f"'{name}' is a block ({name}={'|'.join(blocks[name].modes())})"
            )
        raise ParameterError(
            f"--mode '{name}': unknown named mode of topology '{topo.name}' "
            f"({suggest(name, topo.modes)}); or give BLOCK=STATE pairs"
        )
    return topo.mode_mapping(names[0] if names else None, pairs)


def named_matches(topo: Topology, combo: Mapping[str, object]) -> tuple[str, ...]:
    """Named modes whose every given key agrees with ``combo`` (parsed block -> state)."""
    blocks = topo.blocks
    out = []
    for name, mapping in topo.modes.items():
        if all(blocks[k].parse_mode(v) == combo.get(k) for k, v in mapping.items()):
            out.append(name)
    return tuple(out)


def mode_combinations(
    topo: Topology, fixed: Mapping[str, object] | None = None, *, limit: int = MAX_COMBINATIONS
) -> list[ModeCombination]:
    """Every combination of the topology's block modes, each checked once by the compiler.

    Parameters
    ----------
    topo : Topology
        A valid topology (validated here).
    fixed : mapping, optional
        Blocks pinned to one state (a named mode name is not accepted here; pass its mapping).
    limit : int
        Largest number of combinations to check; more raise :class:`TopologyError`.

    Returns
    -------
    list of ModeCombination
        In product order of the blocks' declaration and their mode lists.
    """
    from drivelines.model.compiler import compile_topology

    topo.validate()
    pinned = topo.parse_mode(fixed) if fixed else {}
    pinned = {k: v for k, v in pinned.items() if k in (fixed or {})}
    blocks = topo.blocks
    choices = {
        name: ([pinned[name]] if name in pinned else [blocks[name].parse_mode(v) for v in values])
        for name, values in topo.mode_choices().items()
    }
    count = math.prod(len(v) for v in choices.values())
    if count > limit:
        sizes = " x ".join(f"{n} ({len(v)})" for n, v in choices.items())
        raise TopologyError(
            f"topology '{topo.name}': {count} mode combinations ({sizes}) exceed "
            f"the limit of {limit}; pin some blocks with --mode BLOCK=STATE or "
            "raise --limit"
        )
    names = list(choices)
    out = []
    for values in itertools.product(*choices.values()):
        combo = dict(zip(names, values, strict=True))
        named = named_matches(topo, combo)
        try:
            s = compile_topology(topo, combo, (), None, topo.state_preference, structure_only=True)
        except DrivelineError as exc:
            out.append(ModeCombination(combo, error=str(exc), named=named))
            continue
        out.append(ModeCombination(combo, s.states, s.inputs, s.acting_inputs, named=named))
    return out


def modes_report(topo: Topology, combos: list[ModeCombination]) -> dict:
    """JSON-ready summary: named modes, every combination, counts by number of states."""
    by_states: dict[int, int] = {}
    for c in combos:
        if c.ok:
            by_states[len(c.states)] = by_states.get(len(c.states), 0) + 1
    return {
        "name": topo.name,
        "blocks_with_modes": {k: list(v) for k, v in topo.mode_choices().items()},
        "named_modes": topo.modes,
        "n_combinations": len(combos),
        "n_compile": sum(c.ok for c in combos),
        "n_fail": sum(not c.ok for c in combos),
        "by_n_states": {str(k): v for k, v in sorted(by_states.items())},
        "combinations": [c.to_dict() for c in combos],
    }


def format_modes(report: dict) -> str:
    """The text printed by ``drivelines modes``."""
    n = report["n_combinations"]
    lines = [
        f"{report['name']}: {n} mode combination{'s' if n != 1 else ''} "
        f"({report['n_compile']} compile, {report['n_fail']} fail)"
    ]
    if not report["blocks_with_modes"]:
        lines.append("  no block has modes (clutches and transmissions have)")
    else:
        lines.append(
            "  blocks with modes: "
            + "; ".join(f"{k} = {' | '.join(v)}" for k, v in report["blocks_with_modes"].items())
        )
    for name, mapping in report["named_modes"].items():
        lines.append(
            f"  named mode {name}: "
            + (", ".join(f"{k}={v}" for k, v in mapping.items()) or "(defaults)")
        )
    if report["by_n_states"]:
        lines.append(
            "  states per combination: "
            + ", ".join(f"{n} states x {c}" for n, c in report["by_n_states"].items())
        )
    width = max((len(_mode_text(c["mode"])) for c in report["combinations"]), default=4)
    for c in report["combinations"]:
        head = f"  {_mode_text(c['mode']):{width}s}"
        tag = f"  [{', '.join(c['named'])}]" if c["named"] else ""
        if not c["ok"]:
            lines.append(f"{head}  FAILS: {c['error']}{tag}")
            continue
        held = [u for u in c["inputs"] if u not in c["acting_inputs"]]
        inputs = ", ".join(c["acting_inputs"]) + (
            f" (no effect: {', '.join(held)})" if held else ""
        )
        lines.append(
            f"{head}  {c['n_states']} states [{', '.join(c['states'])}]  "
            f"inputs {inputs or 'none'}{tag}"
        )
    return "\n".join(lines)


def _mode_text(mode: Mapping[str, object]) -> str:
    return " ".join(f"{k}={v}" for k, v in mode.items()) or "(no modes)"


def check_limit(value: int) -> int:
    """``--limit`` must be a positive integer."""
    if value < 1:
        raise ParameterError(f"--limit: must be >= 1, got {value}")
    return value


__all__ = [
    "ModeCombination",
    "mode_combinations",
    "mode_from_arguments",
    "modes_report",
    "format_modes",
    "MAX_COMBINATIONS",
]
