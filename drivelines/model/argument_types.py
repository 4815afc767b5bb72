"""Type checks of the Python DSL's arguments, as problem messages (the TOML reader's checks of the
same fields use them too): reductions, state preferences, ``compile`` arguments.

A wrong type becomes a :class:`~drivelines.errors.TopologyError` line naming the argument and what
was found, as for a TOML file, instead of a ``TypeError`` deep inside the compiler.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping

__all__ = ["compile_argument_problems", "prefer_problems", "reduction_problems"]

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def reduction_problems(fields: Mapping[str, object]) -> list[str]:
    """The type and range problems of a reduction's ``fast``, ``slow``, ``reaction`` (block
    names), ``parameter`` (an identifier) and ``default`` (finite, > 0)."""
    bad = [
        f"{k} must be a block name, got {fields[k]!r}"
        for k in ("fast", "slow", "reaction")
        if k in fields and not isinstance(fields[k], str)
    ]
    parameter = fields.get("parameter", "beta")
    if not isinstance(parameter, str) or not _IDENTIFIER.match(parameter):
        bad.append(f"parameter must be an identifier, got {parameter!r}")
    default = fields.get("default", 1.0)
    if isinstance(default, bool) or not isinstance(default, (int, float)):
        bad.append(f"default must be a number, got {default!r}")
    elif not math.isfinite(default) or default <= 0:
        bad.append(f"default must be finite and > 0, got {default!r}")
    return bad


def prefer_problems(blocks: Iterable[object]) -> list[str]:
    """Every entry of a state preference that is not a block name."""
    return [
        f"prefer: expected block names (prefer_states('tr', 'fd')), got {b!r}"
        for b in blocks
        if not isinstance(b, str)
    ]


def compile_argument_problems(
    mode: object, outputs: Iterable[object], prefer: Iterable[object]
) -> list[str]:
    """The problems of :meth:`Topology.compile`'s ``mode``, ``outputs`` and ``prefer``."""
    problems = prefer_problems(prefer) + [
        f"output {o!r}: must be a block name, BLOCK.PORT or a state name"
        for o in outputs
        if not isinstance(o, str)
    ]
    if mode is not None and not isinstance(mode, (str, Mapping)):
        problems.append(f"mode must be a mode name or a mapping block -> state, got {mode!r}")
    return problems
