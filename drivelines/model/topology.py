"""The topology builder: blocks plus connections, validated as a whole before compiling.

>>> from drivelines.model.topology import Topology
>>> from drivelines.model.blocks import Mover, Gear, Wheel
>>> t = Topology("mini")
>>> _ = t.add(Mover("mot", J=0.2)); _ = t.add(Gear("fd", ratio=3.87, J=0.2))
>>> _ = t.add(Wheel("wh", radius=0.297, mass=1300, J=0.6))
>>> _ = t.chain("mot", "fd", "wh")
>>> t.compile().states
('w_wh',)

A connection goes from the side nearer the mover to the side nearer the wheel. Endpoints are
``block`` (its default port: downstream when it is the source, upstream when it is the target) or
``block.port`` (required for a planetary: ``pg.sun``, ``pg.carrier``, ``pg.ring``). Several
connections into one port form a torque junction (parallel hybrids).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from itertools import pairwise
from typing import TYPE_CHECKING, Any

from drivelines.errors import TopologyError, suggest
from drivelines.model.argument_types import (
    compile_argument_problems,
    prefer_problems,
    reduction_problems,
)
from drivelines.model.blocks import Block, Ground, Mover, Planetary, Wheel


@dataclass(frozen=True)
class Connection:
    """A rigid joint between two ports: ``source`` is nearer the mover, ``target`` the wheel."""

    source: str
    target: str

    def __str__(self) -> str:
        return f"{self.source} -> {self.target}"


@dataclass(frozen=True)
class Reduction:
    """A named model reduction: impose ``w_fast = ratio * w_slow`` held by a reacting mover.

    The reacting mover's torque becomes whatever enforces the speed ratio, so it leaves the
    inputs; the equations are projected onto the directions its torque does no work on (the
    thesis' beta-reduction of the split hybrid, Eq. 4.46).
    """

    name: str
    fast: str
    slow: str
    reaction: str
    parameter: str = "beta"
    default: float = 1.0


@dataclass(frozen=True)
class ResolvedConnection:
    """A connection with both ports made explicit."""

    source: str
    source_port: str
    target: str
    target_port: str
    text: str


class Topology:
    """A driveline topology: named blocks and the connections between their ports.

    Parameters
    ----------
    name : str
        Name used in reports (a template or file name).
    description : str
        One-line description.
    """

    def __init__(self, name: str = "topology", description: str = ""):
        self.name = name
        self.description = description
        self._blocks: dict[str, Block] = {}
        self._connections: list[Connection] = []
        self._problems: list[str] = [
            f"topology {what} must be a string, got {value!r}"
            for what, value in (("name", name), ("description", description))
            if not isinstance(value, str)
        ]
        # Blocks declared (in a file) but not built, and connection entries that could not be
        # read: their problem is already reported, so no follow-on "unknown block"/"not connected".
        self._unbuilt: set[str] = set()
        self._unread_connections = 0
        self._reductions: dict[str, Reduction] = {}
        self._modes: dict[str, dict[str, object]] = {}
        self.state_preference: tuple[str, ...] = ()

    # -- building ----------------------------------------------------------------------------
    def add(self, block: Block) -> Block:
        """Add a block; a duplicate name is recorded as a problem reported at validation."""
        if not isinstance(block, Block):
            self._problems.append(f"topology '{self.name}': add() expects a Block, got {block!r}")
            return block
        if block.name in self._blocks:
            self._problems.append(f"block '{block.name}' is defined twice")
        elif _name_problem(block.name):
            self._problems.append(f"{block.kind} {block.name!r}: {_name_problem(block.name)}")
            self._unbuilt.add(str(block.name))
        else:
            self._blocks[block.name] = block
        return block

    def connect(self, source: str, target: str) -> Topology:
        """Connect ``source`` (nearer the mover) to ``target`` (nearer the wheel)."""
        self._connections.append(Connection(str(source), str(target)))
        return self

    def chain(self, *endpoints: str) -> Topology:
        """Connect each endpoint to the next: ``chain("mot", "fd", "wh")``."""
        for a, b in pairwise(endpoints):
            self.connect(a, b)
        return self

    def add_reduction(self, reduction: Reduction) -> Topology:
        """Register a named model reduction, selectable with ``compile(reduction=name)``."""
        if not isinstance(reduction, Reduction):
            self._problems.append(
                f"topology '{self.name}': add_reduction() expects a Reduction, got {reduction!r}"
            )
            return self
        bad = reduction_problems(vars(reduction))
        if not isinstance(reduction.name, str) or not reduction.name:
            bad.insert(0, f"the name must be a non-empty string, got {reduction.name!r}")
        if bad:
            self._problems += [f"reduction {reduction.name!r}: {b}" for b in bad]
            return self
        self._reductions[reduction.name] = reduction
        return self

    def add_mode(self, name: str, mapping: Mapping[str, object]) -> Topology:
        """Register a named operating mode: ``add_mode("ev1", {"c1": "engaged", "tr": 2})``.

        Blocks with modes that the mapping leaves out keep their defaults. The mapping is checked
        with the topology (:meth:`problems`), so blocks may be added after the mode.

        Parameters
        ----------
        name : str
            Mode name, selectable with ``compile("ev1")`` or ``drivelines show --mode ev1``.
        mapping : mapping
            Block name -> state (clutch ``"engaged"``/``"open"``, transmission gear number).
        """
        if not isinstance(name, str) or not name or "=" in name or name != name.strip():
            self._problems.append(f"mode name {name!r} is invalid (non-empty, no '=' or spaces)")
        elif name in self._modes:
            self._problems.append(f"mode '{name}' is defined twice")
        elif not isinstance(mapping, Mapping):
            self._problems.append(
                f"mode '{name}': expected a table of block = state, got {mapping!r}"
            )
        else:
            self._modes[name] = dict(mapping)
        return self

    def prefer_states(self, *blocks: str) -> Topology:
        """Prefer these blocks' speeds as states (after the wheel), e.g. ``tr`` as in Eq. 4.15."""
        self._problems += prefer_problems(blocks)
        self.state_preference = tuple(b for b in blocks if isinstance(b, str))
        return self

    # -- reading -----------------------------------------------------------------------------
    @property
    def blocks(self) -> Mapping[str, Block]:
        return dict(self._blocks)

    @property
    def connections(self) -> tuple[Connection, ...]:
        return tuple(self._connections)

    @property
    def reductions(self) -> Mapping[str, Reduction]:
        return dict(self._reductions)

    @property
    def modes(self) -> dict[str, dict[str, object]]:
        """Named operating modes: mode name -> {block: state} as given."""
        return {k: dict(v) for k, v in self._modes.items()}

    def mode_mapping(
        self,
        mode: str | Mapping[str, object] | None = None,
        overrides: Mapping[str, object] | None = None,
    ) -> dict[str, object]:
        """The block -> state mapping of a named mode (or a mapping) with ``overrides`` on top.

        Parameters
        ----------
        mode : str or mapping, optional
            A name registered with :meth:`add_mode` / ``[modes.<name>]``, or a mapping.
        overrides : mapping, optional
            Block -> state pairs replacing the named mode's (``--mode ev1 --mode c3=engaged``).

        Raises
        ------
        TopologyError
            Unknown mode name (with the closest match).
        """
        if mode is None:
            out: dict[str, object] = {}
        elif isinstance(mode, str):
            if mode not in self._modes:
                raise TopologyError(
                    f"topology '{self.name}': unknown mode '{mode}' ({suggest(mode, self._modes)})"
                )
            out = dict(self._modes[mode])
        else:
            out = dict(mode)
        out.update(overrides or {})
        return out

    def movers(self) -> list[Mover]:
        return [b for b in self._blocks.values() if isinstance(b, Mover)]

    def wheels(self) -> list[Wheel]:
        """The wheel blocks in declaration order (front and rear axle, or one lumped wheel)."""
        return [b for b in self._blocks.values() if isinstance(b, Wheel)]

    def wheel(self) -> Wheel:
        """The first declared wheel: its speed is the state and ``v_veh = r * w`` of it."""
        wheels = self.wheels()
        if not wheels:
            raise TopologyError(self._wheel_problems(wheels))
        return wheels[0]

    def mode_choices(self) -> dict[str, tuple[str, ...]]:
        """Block name -> the mode values it accepts, for blocks that have modes."""
        return {n: b.modes() for n, b in self._blocks.items() if b.modes()}

    # -- exchange ----------------------------------------------------------------------------
    def to_toml(self, path: str | None = None) -> str:
        """The topology as TOML text (:mod:`drivelines.model.toml_writer`); also written to ``path``
        atomically when given. Loading it back compiles to the same model."""
        from drivelines.model.toml_writer import topology_to_toml

        text = topology_to_toml(self)
        if path is not None:
            from drivelines.fileio import write_atomic

            write_atomic(path, lambda fh: fh.write(text))
        return text

    def draw(self, path: str, mode: str | Mapping[str, object] | None = None) -> None:
        """Draw the topology to a ``.svg``, ``.png`` or ``.pdf`` (:mod:`drivelines.model.draw`)."""
        from drivelines.model.draw import draw_topology

        draw_topology(self, path, mode=mode)

    # -- validation --------------------------------------------------------------------------
    def _wheel_problems(self, wheels: list[Wheel]) -> list[str]:
        # Several wheel blocks are fine (they roll on one body); each needs its own driven
        # path, which _reachability_problems checks.
        if not wheels:
            return [f"topology '{self.name}' has no wheel: add a block of kind 'wheel'"]
        return []

    def _resolve_endpoint(
        self, text: str, side: str, problems: list[str], where: str | None = None
    ) -> tuple[str, str] | None:
        """``(block, port)`` of an endpoint, or None with its problem (``where``: connection)."""
        text = str(text)
        where = text if where is None else where
        name, _, port = text.partition(".")
        block = self._blocks.get(name)
        if block is None and name in self._unbuilt:
            return None  # the block's own problem (bad kind, bad name) is the root cause
        if block is None:
            problems.append(
                f"connection '{where}': unknown block '{name}' ({suggest(name, self._blocks)})"
            )
            return None
        if not port:
            if isinstance(block, Planetary):
                problems.append(
                    f"connection '{where}': planetary '{name}' needs a port: "
                    + ", ".join(f"{name}.{p}" for p in block.port_names)
                )
                return None
            if side == "source" and isinstance(block, Wheel):
                problems.append(
                    f"connection '{where}': wheel '{name}' has no downstream side; "
                    "it must be the last block (use it as 'to')"
                )
                return None
            port = block.port_names[-1] if side == "source" else block.port_names[0]
        elif port not in block.port_names:
            problems.append(
                f"connection '{where}': {block.kind} '{name}' has no port '{port}' "
                f"({suggest(port, block.port_names)})"
            )
            return None
        return name, port

    def resolved_connections(self, problems: list[str] | None = None) -> list[ResolvedConnection]:
        """Connections with explicit ports; unresolvable ones are reported in ``problems``.

        A connection repeated (also reversed: ``a -> b`` and ``b -> a`` between the same two
        ports) is reported too: it adds nothing and usually hides a connection meant elsewhere.
        """
        own = [] if problems is None else problems
        out, _ = self._resolve_all(own)
        if problems is None and own:
            raise TopologyError(own)
        return out

    def _resolve_all(self, problems: list[str]) -> tuple[list[ResolvedConnection], set[str]]:
        """Resolved connections, and the blocks a dropped connection named (or meant).

        Those blocks must not be reported as "not connected" as well: the dropped connection's
        own message is the root cause.
        """
        out: list[ResolvedConnection] = []
        excused: set[str] = set()
        seen: dict[frozenset, tuple[str, tuple[str, str]]] = {}
        # A misspelt endpoint used by several connections (``chain("mot", "fdd", "wh")``) is
        # reported once, naming all of them: messages are collected with a placeholder.
        mark = "\x00"
        uses: dict[str, list[str]] = {}
        resolved: list[tuple[Connection, tuple[str, str] | None, tuple[str, str] | None]] = []
        for c in self._connections:
            ends: list[tuple[str, str] | None] = []
            for text, side in ((c.source, "source"), (c.target, "target")):
                found: list[str] = []
                ends.append(self._resolve_endpoint(text, side, found, mark))
                for message in found:
                    uses.setdefault(message, []).append(str(c))
            resolved.append((c, ends[0], ends[1]))
        for message, conns in uses.items():
            conns = list(dict.fromkeys(conns))
            which = (
                f"connection '{conns[0]}'"
                if len(conns) == 1
                else "connections " + ", ".join(f"'{u}'" for u in conns)
            )
            problems.append(message.replace(f"connection '{mark}'", which, 1))
        for c, a, b in resolved:
            if a is None or b is None:
                for text in (c.source, c.target):
                    name = text.partition(".")[0]
                    excused.add(name)
                    if name not in self._blocks:  # a misspelt name: excuse what it meant
                        excused.update(_close_names(name, self._blocks))
                continue
            if a[0] == b[0]:
                problems.append(f"connection '{c}': block '{a[0]}' is connected to itself")
                continue
            key = frozenset((a, b))
            if key in seen:
                first, first_source = seen[key]
                how = "repeats" if first_source == a else "reverses"
                problems.append(
                    f"connection '{c}' {how} connection '{first}' (both join "
                    f"{a[0]}.{a[1]} and {b[0]}.{b[1]}); remove one"
                )
                continue
            seen[key] = (str(c), a)
            out.append(ResolvedConnection(a[0], a[1], b[0], b[1], str(c)))
        return out, excused

    def problems(self) -> list[str]:
        """Every structural problem of the topology (empty when it can be compiled)."""
        problems = list(self._problems) + self._named_mode_problems()
        for block in self._blocks.values():
            problems += block.problems()
        wheels = self.wheels()
        if wheels or not self._unbuilt:  # an unbuilt block may be the wheel: no follow-on
            problems += self._wheel_problems(wheels)
        connections, excused = self._resolve_all(problems)
        # With a connection dropped the graph is incomplete: reachability would be a follow-on.
        complete = not excused and not self._unbuilt and not self._unread_connections

        touched: dict[str, set[str]] = {n: set() for n in self._blocks}
        neighbours: dict[str, set[str]] = {n: set() for n in self._blocks}
        for c in connections:
            touched[c.source].add(c.source_port)
            touched[c.target].add(c.target_port)
            if not isinstance(self._blocks[c.source], Ground) and not isinstance(
                self._blocks[c.target], Ground
            ):
                neighbours[c.source].add(c.target)
                neighbours[c.target].add(c.source)
        for name, block in self._blocks.items():
            if name in excused or self._unread_connections:
                continue
            if not touched[name] and len(self._blocks) > 1:
                problems.append(f"{block.kind} '{name}' is not connected to anything")
            if isinstance(block, Planetary):
                problems += _planetary_member_problems(block, touched[name])
        if wheels and complete:
            problems += self._decoupled_problems([w.name for w in wheels], neighbours)
            problems += self._reachability_problems([w.name for w in wheels], neighbours, touched)
        for p in self.state_preference:
            if p not in self._blocks and p not in self._unbuilt:
                problems.append(f"prefer: unknown block '{p}' ({suggest(p, self._blocks)})")
        for red in self._reductions.values():
            for role, blk in (("fast", red.fast), ("slow", red.slow), ("reaction", red.reaction)):
                if blk not in self._blocks and blk not in self._unbuilt:
                    problems.append(
                        f"reduction '{red.name}': unknown {role} block '{blk}' "
                        f"({suggest(blk, self._blocks)})"
                    )
            if red.reaction in self._blocks and not isinstance(self._blocks[red.reaction], Mover):
                problems.append(
                    f"reduction '{red.name}': reaction block '{red.reaction}' must be a mover"
                )
        return problems

    def _decoupled_problems(self, wheels: list[str], neighbours) -> list[str]:
        """``decoupled = true`` on a mover linked to a wheel contradicts the topology.

        The flag only excuses a mover that cannot reach the wheels (an APU); a mover behind a
        clutch is linked, and the clutch's mode, not this flag, decouples it.
        """
        linked: dict[str, str] = {}  # block -> the wheel its group reaches
        for wheel in wheels:
            stack = [wheel]
            while stack:
                n = stack.pop()
                if n not in linked:
                    linked[n] = wheel
                    stack.extend(neighbours[n] - set(linked))
        return [
            f"mover '{n}': decoupled = true, but it is connected to the wheel "
            f"'{linked[n]}'; remove decoupled (it marks a mover not linked to the wheels, "
            "such as an APU; an open clutch is a mode)"
            for n, b in self._blocks.items()
            if isinstance(b, Mover) and b.decoupled is True and n in linked
        ]

    def _reachability_problems(self, wheels: list[str], neighbours, touched) -> list[str]:
        """Movers that reach no wheel, unless their group is declared decoupled; with several
        wheel blocks also every wheel that no mover drives (each needs its own driven path).

        The rolling constraint that ties the wheels is not an edge here: a mover must reach a
        wheel through the driveline.
        """
        problems = []
        seen: set[str] = set()
        several = len(wheels) > 1
        target = f"a wheel ({', '.join(wheels)})" if several else f"the wheel '{wheels[0]}'"
        for start in self._blocks:
            if start in seen or isinstance(self._blocks[start], Ground):
                continue
            group, stack = set(), [start]
            while stack:
                n = stack.pop()
                if n in group:
                    continue
                group.add(n)
                stack.extend(neighbours[n] - group)
            seen |= group
            if not any(touched[n] for n in group):
                continue
            movers = {n: b for n in group if isinstance(b := self._blocks[n], Mover)}
            ordered = [n for n in self._blocks if n in group]
            reached = [w for w in wheels if w in group]
            if reached:
                if several and not any(not m.decoupled for m in movers.values()):
                    problems.append(
                        f"wheel '{reached[0]}' has no driven path: no mover reaches it (its "
                        f"group: {', '.join(ordered)}); connect a mover to it, or put an "
                        "undriven axle's inertia and mass share into a driven wheel block"
                    )
                continue
            if any(m.decoupled for m in movers.values()):
                continue
            if movers:
                for n in [m for m in ordered if m in movers]:
                    problems.append(
                        f"mover '{n}' cannot reach {target} (its group: "
                        f"{', '.join(ordered)}); connect it, or set decoupled = true on a mover "
                        "of an auxiliary unit such as an APU"
                    )
            else:
                problems.append(
                    f"blocks {', '.join(ordered)} are not linked to {target} nor to any mover"
                )
        return problems

    def _named_mode_problems(self) -> list[str]:
        """One message per bad key of a named mode, naming the mode and the key."""
        problems = []
        for mname, mapping in self._modes.items():
            for key, value in mapping.items():
                where = f"mode '{mname}', key '{key}'"
                if key not in self._blocks and key in self._unbuilt:
                    continue  # the block's own problem (bad kind, bad name) is the root cause
                _, problem = self._mode_entry(where, str(key), value, hint_value=True)
                if problem:
                    problems.append(problem)
        return problems

    def _mode_entry(
        self, where: str, name: str, value: object, hint_value: bool = False
    ) -> tuple[object, str | None]:
        """``(parsed state, None)`` for a valid ``block = state`` entry, else
        ``(None, problem)``."""
        block = self._blocks.get(name)
        choices = self.mode_choices()
        if block is None:
            return None, f"{where}: unknown block '{name}' ({suggest(name, choices)})"
        if not block.modes():
            return None, (
                f"{where}: {block.kind} '{name}' has no modes (blocks with modes: "
                f"{', '.join(choices) or 'none'})"
            )
        try:
            return block.parse_mode(value), None
        except ValueError as exc:
            hint = f" ({suggest(str(value), block.modes())})" if hint_value else ""
            return None, f"{where}: {exc}{hint}"

    def validate(self) -> Topology:
        """Raise :class:`TopologyError` listing every problem; return ``self`` when valid."""
        problems = self.problems()
        if problems:
            raise TopologyError(problems)
        return self

    def parse_mode(self, mode: Mapping[str, object] | None) -> dict[str, object]:
        """Check a mode mapping (block -> state) and fill in defaults; report every problem."""
        mode = dict(mode or {})
        problems, parsed = [], {}
        for name, value in mode.items():
            state, problem = self._mode_entry(f"mode '{name}={value}'", name, value)
            if problem:
                problems.append(problem)
            else:
                parsed[name] = state
        if problems:
            raise TopologyError(problems)
        for name, block in self._blocks.items():
            if block.modes() and name not in parsed:
                parsed[name] = block.parse_mode(block.default_mode())
        return parsed

    # -- compiling ---------------------------------------------------------------------------
    def compile(
        self,
        mode: str | Mapping[str, object] | None = None,
        *,
        outputs: Iterable[str] = (),
        reduction: str | Reduction | None = None,
        prefer: Iterable[str] = (),
    ):
        """Derive the state-space model ``x' = A x + B u + H l, y = C x + D u``.

        Parameters
        ----------
        mode : str or mapping, optional
            Block name -> mode value: ``{"cl": "open", "tr": 3}``, or the name of a mode
            registered with :meth:`add_mode` (``"ev1"``). Defaults come from the blocks.
        outputs : iterable of str
            Extra outputs besides the vehicle speed ``v_veh`` [m/s]: block names (their output
            shaft speed [rad/s]), ``block.port`` names, or state names.
        reduction : str or Reduction, optional
            A reduction registered with :meth:`add_reduction` (``"beta"`` for the split hybrid).
        prefer : iterable of str
            Blocks whose speeds are preferred as states after the wheel.

        Returns
        -------
        DrivelineModel
        """
        from drivelines.model.compiler import compile_topology

        self.validate()
        if isinstance(outputs, str):  # one output, not its letters
            outputs = (outputs,)
        outputs, prefer = tuple(outputs), tuple(prefer)
        problems = compile_argument_problems(mode, outputs, prefer)
        if reduction is not None and not isinstance(reduction, (str, Reduction)):
            problems.append(f"reduction must be a reduction name or a Reduction, got {reduction!r}")
        if problems:
            raise TopologyError([f"topology '{self.name}': {p}" for p in problems])
        parsed = self.parse_mode(self.mode_mapping(mode) if isinstance(mode, str) else mode)
        if isinstance(reduction, str):
            if reduction not in self._reductions:
                raise TopologyError(
                    f"topology '{self.name}': unknown reduction '{reduction}' "
                    f"({suggest(reduction, self._reductions)})"
                )
            reduction = self._reductions[reduction]
        preference = prefer or self.state_preference
        return compile_topology(self, parsed, outputs, reduction, preference)


_NAME_BREAKERS = re.compile(r"[\s.=]")


def _name_problem(name: object) -> str:
    """Why a block name cannot be used ('' when it can).

    A dot separates ``block.port``, ``=`` separates ``--mode name=value`` and ``--param``, and
    whitespace splits or blurs names in the printed equations; names starting with ``__`` are the
    compiler's own (``__ground__`` is the fixed frame: a block so named would be held still).
    Other characters (``e-mot``) are accepted: the FMU export names its variables flat.
    """
    if not isinstance(name, str) or not name:
        return f"the name must be a non-empty string, got {name!r}"
    if _NAME_BREAKERS.search(name):
        return "the name must not contain spaces, dots or '=' (use letters, digits, _ or -)"
    if name.startswith("__"):
        return "names starting with '__' are reserved (the compiler's __ground__)"
    return ""


def _close_names(name: str, valid: Iterable[str]) -> list[str]:
    """The name the ``suggest`` hint would offer for a misspelt block name (if any)."""
    import difflib

    return difflib.get_close_matches(name, sorted(valid), n=1, cutoff=0.5)


def _planetary_member_problems(block: Planetary, touched: set[str]) -> list[str]:
    """Fewer than two members connected, or a third member free and massless.

    A member with neither a connection nor an inertia carries no torque, and by the Willis
    torque ratios 1 : gamma : -(1 + gamma) then neither do the other two: the set splits the
    model into two decoupled parts instead of coupling them.
    """
    name = block.name
    members = [p for p in block.port_names if p in touched]
    if len(members) < 2:
        got = ", ".join(members) if members else "none"
        return [
            f"planetary '{name}' needs at least two connected members "
            f"(sun, carrier, ring), got {got}"
        ]
    out = []
    for member, J in block._member_inertias().items():
        if member not in touched and (J is None or J == 0):
            out.append(
                f"planetary '{name}': {member} is free and massless, so the set "
                f"transmits no torque and splits the model in two; connect "
                f"{name}.{member}, ground it, or give J_{member} > 0"
            )
    return out


# The TOML vocabulary moved to drivelines.model.topology_mapping (which imports this module);
# its names stay importable from here (not in __all__), resolved on first use.
_MOVED = ("TOML_TOP_LEVEL_KEYS", "REDUCTION_KEYS", "topology_from_mapping")

if TYPE_CHECKING:  # their types, for importers of the old path
    from drivelines.model.topology_mapping import (  # noqa: F401
        REDUCTION_KEYS,
        TOML_TOP_LEVEL_KEYS,
        topology_from_mapping,
    )


def __getattr__(name: str) -> Any:
    if name in _MOVED:
        from drivelines.model import topology_mapping

        return getattr(topology_mapping, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["Connection", "Reduction", "ResolvedConnection", "Topology"]
