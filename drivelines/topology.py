"""The topology builder: blocks plus connections, validated as a whole before compiling.

>>> from drivelines.topology import Topology
>>> from drivelines.blocks import Mover, Gear, Wheel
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

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from drivelines.blocks import BLOCK_KINDS, Block, Ground, Mover, Planetary, Wheel
from drivelines.errors import TopologyError, suggest

#: Top-level keys of a TOML topology file and what each means (the reference is generated
#: from this table, and ``topology_from_mapping`` accepts exactly these keys).
TOML_TOP_LEVEL_KEYS: dict[str, str] = {
    "name": "model name used in reports (default: the file name without .toml)",
    "description": "one-line description of the topology",
    "prefer": "array of block names whose speeds are preferred as states after the wheel",
    "blocks": "one table [blocks.<name>] per block, with kind = \"<kind>\" and the kind's keys",
    "connect": "array of tables [[connect]] with from = \"<block>[.<port>]\" (nearer the mover) "
               "and to = \"<block>[.<port>]\" (nearer the wheel)",
    "reductions": "tables [reductions.<name>] with fast, slow, reaction (block names) and "
                  "optional parameter (default \"beta\") and default (1.0)",
    "modes": "tables [modes.<name>]: a named operating mode, block = state for blocks with "
             "modes (clutch = \"engaged\" | \"open\", transmission = gear number)",
}
#: Keys of a ``[reductions.<name>]`` table: key -> (required, meaning).
REDUCTION_KEYS: dict[str, tuple[bool, str]] = {
    "fast": (True, "block whose speed is imposed: w_fast = parameter * w_slow"),
    "slow": (True, "block the imposed speed is proportional to"),
    "reaction": (True, "mover whose torque holds the ratio (it leaves the inputs)"),
    "parameter": (False, "name of the ratio parameter (default \"beta\")"),
    "default": (False, "default value of the ratio parameter [-] (default 1.0)"),
}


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
        self._problems: list[str] = []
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
        elif not block.name or "." in block.name:
            self._problems.append(f"block name {block.name!r} is invalid (non-empty, no dots)")
        else:
            self._blocks[block.name] = block
        return block

    def connect(self, source: str, target: str) -> Topology:
        """Connect ``source`` (nearer the mover) to ``target`` (nearer the wheel)."""
        self._connections.append(Connection(str(source), str(target)))
        return self

    def chain(self, *endpoints: str) -> Topology:
        """Connect each endpoint to the next: ``chain("mot", "fd", "wh")``."""
        for a, b in zip(endpoints, endpoints[1:]):
            self.connect(a, b)
        return self

    def add_reduction(self, reduction: Reduction) -> Topology:
        """Register a named model reduction, selectable with ``compile(reduction=name)``."""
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
            self._problems.append(f"mode '{name}': expected a table of block = state, "
                                  f"got {mapping!r}")
        else:
            self._modes[name] = dict(mapping)
        return self

    def prefer_states(self, *blocks: str) -> Topology:
        """Prefer these blocks' speeds as states (after the wheel), e.g. ``tr`` as in Eq. 4.15."""
        self.state_preference = tuple(blocks)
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

    def mode_mapping(self, mode: str | Mapping[str, object] | None = None,
                     overrides: Mapping[str, object] | None = None) -> dict[str, object]:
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
                raise TopologyError(f"topology '{self.name}': unknown mode '{mode}' "
                                    f"({suggest(mode, self._modes)})")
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
        """The topology as TOML text (:mod:`drivelines.toml_writer`); also written to ``path``
        atomically when given. Loading it back compiles to the same model."""
        from drivelines.toml_writer import topology_to_toml

        text = topology_to_toml(self)
        if path is not None:
            from drivelines.fileio import write_atomic

            write_atomic(path, lambda fh: fh.write(text))
        return text

    def draw(self, path: str, mode: str | Mapping[str, object] | None = None) -> None:
        """Draw the topology to a ``.svg``, ``.png`` or ``.pdf`` (:mod:`drivelines.draw`)."""
        from drivelines.draw import draw_topology

        draw_topology(self, path, mode=mode)

    # -- validation --------------------------------------------------------------------------
    def _wheel_problems(self, wheels: list[Wheel]) -> list[str]:
        # Several wheel blocks are fine (they roll on one body); each needs its own driven
        # path, which _reachability_problems checks.
        if not wheels:
            return [f"topology '{self.name}' has no wheel: add a block of kind 'wheel'"]
        return []

    def _resolve_endpoint(self, text: str, side: str, problems: list[str]) -> tuple[str, str] | None:
        name, _, port = text.partition(".")
        block = self._blocks.get(name)
        if block is None:
            problems.append(f"connection '{text}': unknown block '{name}' "
                            f"({suggest(name, self._blocks)})")
            return None
        if not port:
            if isinstance(block, Planetary):
                problems.append(f"connection '{text}': planetary '{name}' needs a port: "
                                + ", ".join(f"{name}.{p}" for p in block.port_names))
                return None
            if side == "source" and isinstance(block, Wheel):
                problems.append(f"connection '{text}': wheel '{name}' has no downstream side; "
                                "it must be the last block (use it as 'to')")
                return None
            port = block.port_names[-1] if side == "source" else block.port_names[0]
        elif port not in block.port_names:
            problems.append(f"connection '{text}': {block.kind} '{name}' has no port '{port}' "
                            f"({suggest(port, block.port_names)})")
            return None
        return name, port

    def resolved_connections(self, problems: list[str] | None = None) -> list[ResolvedConnection]:
        """Connections with explicit ports; unresolvable ones are reported in ``problems``."""
        own = [] if problems is None else problems
        out = []
        for c in self._connections:
            a = self._resolve_endpoint(c.source, "source", own)
            b = self._resolve_endpoint(c.target, "target", own)
            if a and b:
                if a[0] == b[0]:
                    own.append(f"connection '{c}': block '{a[0]}' is connected to itself")
                    continue
                out.append(ResolvedConnection(a[0], a[1], b[0], b[1], str(c)))
        if problems is None and own:
            raise TopologyError(own)
        return out

    def problems(self) -> list[str]:
        """Every structural problem of the topology (empty when it can be compiled)."""
        problems = list(self._problems) + self._named_mode_problems()
        for block in self._blocks.values():
            problems += block.problems()
        wheels = self.wheels()
        problems += self._wheel_problems(wheels)
        connections = self.resolved_connections(problems)

        touched: dict[str, set[str]] = {n: set() for n in self._blocks}
        neighbours: dict[str, set[str]] = {n: set() for n in self._blocks}
        for c in connections:
            touched[c.source].add(c.source_port)
            touched[c.target].add(c.target_port)
            if not isinstance(self._blocks[c.source], Ground) and not isinstance(
                    self._blocks[c.target], Ground):
                neighbours[c.source].add(c.target)
                neighbours[c.target].add(c.source)
        for name, block in self._blocks.items():
            if not touched[name] and len(self._blocks) > 1:
                problems.append(f"{block.kind} '{name}' is not connected to anything")
            if isinstance(block, Planetary):
                members = [p for p in block.port_names if p in touched[name]]
                if len(members) < 2:
                    got = ", ".join(members) if members else "none"
                    problems.append(f"planetary '{name}' needs at least two connected members "
                                    f"(sun, carrier, ring), got {got}")
        if wheels:
            problems += self._reachability_problems([w.name for w in wheels], neighbours,
                                                    touched)
        for red in self._reductions.values():
            for role, blk in (("fast", red.fast), ("slow", red.slow), ("reaction", red.reaction)):
                if blk not in self._blocks:
                    problems.append(f"reduction '{red.name}': unknown {role} block '{blk}' "
                                    f"({suggest(blk, self._blocks)})")
            if red.reaction in self._blocks and not isinstance(self._blocks[red.reaction], Mover):
                problems.append(f"reduction '{red.name}': reaction block '{red.reaction}' "
                                "must be a mover")
        return problems

    def _reachability_problems(self, wheels: list[str], neighbours, touched) -> list[str]:
        """Movers that reach no wheel, unless their group is declared decoupled; with several
        wheel blocks also every wheel that no mover drives (each needs its own driven path).

        The rolling constraint that ties the wheels is not an edge here: a mover must reach a
        wheel through the driveline.
        """
        problems = []
        seen: set[str] = set()
        several = len(wheels) > 1
        target = (f"a wheel ({', '.join(wheels)})" if several else f"the wheel '{wheels[0]}'")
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
            movers = [n for n in group if isinstance(self._blocks[n], Mover)]
            ordered = [n for n in self._blocks if n in group]
            reached = [w for w in wheels if w in group]
            if reached:
                if several and not any(not self._blocks[n].decoupled for n in movers):
                    problems.append(
                        f"wheel '{reached[0]}' has no driven path: no mover reaches it (its "
                        f"group: {', '.join(ordered)}); connect a mover to it, or put an "
                        "undriven axle's inertia and mass share into a driven wheel block")
                continue
            if any(self._blocks[n].decoupled for n in movers):
                continue
            if movers:
                for n in [m for m in ordered if m in movers]:
                    problems.append(
                        f"mover '{n}' cannot reach {target} (its group: "
                        f"{', '.join(ordered)}); connect it, or set decoupled = true on a mover "
                        "of an auxiliary unit such as an APU")
            else:
                problems.append(f"blocks {', '.join(ordered)} are not linked to {target} "
                                "nor to any mover")
        return problems

    def _named_mode_problems(self) -> list[str]:
        """One message per bad key of a named mode, naming the mode and the key."""
        problems = []
        choices = self.mode_choices()
        for mname, mapping in self._modes.items():
            for key, value in mapping.items():
                block = self._blocks.get(key)
                where = f"mode '{mname}', key '{key}'"
                if block is None:
                    problems.append(f"{where}: unknown block '{key}' "
                                    f"({suggest(str(key), choices)})")
                elif not block.modes():
                    problems.append(f"{where}: {block.kind} '{key}' has no modes (blocks with "
                                    f"modes: {', '.join(choices) or 'none'})")
                else:
                    try:
                        block.parse_mode(value)
                    except ValueError as exc:
                        problems.append(f"{where}: {exc} ({suggest(str(value), block.modes())})")
        return problems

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
            block = self._blocks.get(name)
            if block is None:
                problems.append(f"mode '{name}={value}': unknown block '{name}' "
                                f"({suggest(name, self.mode_choices())})")
            elif not block.modes():
                problems.append(f"mode '{name}={value}': {block.kind} '{name}' has no modes "
                                f"(blocks with modes: {', '.join(self.mode_choices()) or 'none'})")
            else:
                try:
                    parsed[name] = block.parse_mode(value)
                except ValueError as exc:
                    problems.append(f"mode '{name}={value}': {exc}")
        if problems:
            raise TopologyError(problems)
        for name, block in self._blocks.items():
            if block.modes() and name not in parsed:
                parsed[name] = block.parse_mode(block.default_mode())
        return parsed

    # -- compiling ---------------------------------------------------------------------------
    def compile(self, mode: str | Mapping[str, object] | None = None, *,
                outputs: Iterable[str] = (), reduction: str | Reduction | None = None,
                prefer: Iterable[str] = ()):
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
        from drivelines.compiler import compile_topology

        self.validate()
        parsed = self.parse_mode(self.mode_mapping(mode) if isinstance(mode, str) else mode)
        if isinstance(reduction, str):
            if reduction not in self._reductions:
                raise TopologyError(f"topology '{self.name}': unknown reduction '{reduction}' "
                                    f"({suggest(reduction, self._reductions)})")
            reduction = self._reductions[reduction]
        preference = tuple(prefer) or self.state_preference
        return compile_topology(self, parsed, tuple(outputs), reduction, preference)


def topology_from_mapping(data: Mapping, name: str = "topology") -> Topology:
    """Build a topology from the TOML vocabulary (``blocks`` table and ``connect`` list).

    Every problem (unknown kind or key, bad value type, bad connection entry) is collected and
    raised together as one :class:`TopologyError`.
    """
    problems: list[str] = []
    topo = Topology(str(data.get("name") or name), str(data.get("description", "")))
    known_top = TOML_TOP_LEVEL_KEYS
    for key in data:
        if key not in known_top:
            problems.append(f"unknown top-level key '{key}' ({suggest(key, known_top)})")
    blocks = data.get("blocks", {})
    if not isinstance(blocks, Mapping) or not blocks:
        problems.append("no [blocks.<name>] tables found")
        blocks = {}
    for bname, spec in blocks.items():
        if not isinstance(spec, Mapping):
            problems.append(f"block '{bname}': expected a table, got {spec!r}")
            continue
        kind = spec.get("kind")
        cls = BLOCK_KINDS.get(kind) if isinstance(kind, str) else None
        if cls is None:
            problems.append(f"block '{bname}': unknown kind {kind!r} "
                            f"({suggest(str(kind), BLOCK_KINDS)})")
            continue
        kwargs = {}
        for key, value in spec.items():
            if key == "kind":
                continue
            if key not in cls.fields:
                problems.append(f"{kind} '{bname}': unknown key '{key}' "
                                f"({suggest(key, cls.fields)})")
                continue
            if key == "ratios" and isinstance(value, list):
                value = tuple(value)
            kwargs[key] = value
        topo.add(cls(str(bname), **kwargs))
    connections = data.get("connect", [])
    if not isinstance(connections, list):
        problems.append("'connect' must be an array of tables ([[connect]])")
        connections = []
    for k, entry in enumerate(connections, start=1):
        if not isinstance(entry, Mapping) or "from" not in entry or "to" not in entry:
            problems.append(f"connection #{k}: needs 'from' and 'to', got {entry!r}")
            continue
        extra = set(entry) - {"from", "to"}
        if extra:
            problems.append(f"connection #{k}: unknown keys {', '.join(sorted(extra))}")
        topo.connect(str(entry["from"]), str(entry["to"]))
    for rname, spec in (data.get("reductions") or {}).items():
        for key in (spec if isinstance(spec, Mapping) else ()):
            if key not in REDUCTION_KEYS:
                problems.append(f"reduction '{rname}': unknown key '{key}' "
                                f"({suggest(key, REDUCTION_KEYS)})")
        try:
            topo.add_reduction(Reduction(str(rname), str(spec["fast"]), str(spec["slow"]),
                                         str(spec["reaction"]), str(spec.get("parameter", "beta")),
                                         float(spec.get("default", 1.0))))
        except (KeyError, TypeError, ValueError, AttributeError):
            problems.append(f"reduction '{rname}': needs fast, slow and reaction block names")
    prefer = data.get("prefer", [])
    if prefer:
        topo.prefer_states(*[str(p) for p in prefer])
    modes = data.get("modes", {})
    if not isinstance(modes, Mapping):
        problems.append("'modes' must be tables [modes.<name>] of block = state")
        modes = {}
    for mname, spec in modes.items():
        if not isinstance(spec, Mapping):
            problems.append(f"mode '{mname}': expected a table [modes.{mname}] of block = state, "
                            f"got {spec!r}")
            continue
        topo.add_mode(str(mname), spec)
    problems += [p for p in topo.problems() if p not in problems]
    if problems:
        raise TopologyError(problems)
    return topo
