"""Compile a validated topology into a symbolic state-space model.

The derivation is general (thesis §4.3.1 Steps 02-05, done by virtual work instead of by hand):

1. **Kinematics.** Every block contributes speed variables and linear relations between them;
   connections equate port speeds; several wheel blocks roll on one body
   (``r_1 w_1 = r_k w_k``). Two-term relations (gears, rigid joints) are merged with a
   weighted union-find, so each group of rigidly linked parts keeps one speed and each member a
   ratio to it; a loop whose ratios disagree is over-constrained. Relations with three or more
   groups (planetary sets) are row-reduced, keeping the preferred groups free. The free groups
   are the rigid degrees of freedom ``q``; every speed is ``w_v = N_v q``.
2. **States** (Step 03): one speed per rigid degree of freedom (the wheel first, then preferred
   blocks, then movers), and a twist angle per flexible shaft.
3. **Dynamics** (Step 04): by virtual power, ``M q' = -(D + Dc) q - K theta + G U + h F_road``
   with ``M = sum J N_v^T N_v`` (+ ``m r^2`` at the wheel; ``sum m_i r_i^2 N_i^T N_i`` over
   several wheel blocks, which rolling without slip ties by ``r_i N_i = r_1 N_1``),
   ``D = sum b N_v^T N_v``, spring columns ``k E^T`` and damping ``c E^T E`` for each flexible
   shaft (``E = N_in - N_out``, ``theta' = E q``), ``G`` columns ``N_mover^T`` and
   ``h = -r N_wheel^T`` (the first wheel's; every wheel gives the same ``h`` because ``r_i N_i``
   is the vehicle speed row).
4. **State space** (Step 05): ``A = [[-M^-1 D, -M^-1 K], [E, 0]]``, ``B = [M^-1 G; 0]``,
   ``H = [M^-1 h; 0]``, outputs from the kinematic map.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from drivelines.errors import TopologyError, suggest
from drivelines.model.blocks import (
    GROUND_VARIABLE,
    Ground,
    Load,
    Mover,
    Wheel,
)
from drivelines.model.driveline_model import DrivelineModel
from drivelines.model.symbols import parameter_symbol


class _WeightedUnionFind:
    """Union-find over speed variables where each member carries its ratio to the root."""

    def __init__(self, numeric_value):
        self.parent: dict[str, str] = {}
        self.factor: dict[str, sp.Expr] = {}  # w_v = factor * w_parent
        self.numeric_value = numeric_value
        self.loops: list[tuple[sp.Expr, sp.Expr, str]] = []  # ratios equal only numerically

    def add(self, v: str) -> None:
        if v not in self.parent:
            self.parent[v], self.factor[v] = v, sp.Integer(1)

    def find(self, v: str) -> tuple[str, sp.Expr]:
        path, f = [], sp.Integer(1)
        root = v
        while self.parent[root] != root:
            path.append(root)
            root = self.parent[root]
        # path compression: recompute each node's factor to the root
        for node in reversed(path):
            parent = self.parent[node]
            if parent != root:
                self.factor[node] = self.factor[node] * self.factor[parent]
                self.parent[node] = root
        f = self.factor[v] if v != root else sp.Integer(1)
        return root, f

    def union(self, a: str, b: str, ratio: sp.Expr) -> tuple[sp.Expr, sp.Expr] | None:
        """Impose ``w_a = ratio * w_b``; return the two disagreeing ratios of a bad loop."""
        ra, fa = self.find(a)
        rb, fb = self.find(b)
        if ra == rb:
            if ra == GROUND_VARIABLE:
                return None
            lhs, rhs = fa, ratio * fb
            va, vb = self.numeric_value(lhs), self.numeric_value(rhs)
            if not np.isclose(va, vb, rtol=1e-9, atol=0.0):
                return lhs, rhs
            if sp.simplify(lhs - rhs) != 0:   # consistent at the defaults only: keep checking
                self.loops.append((lhs, rhs, a))
            return None
        # keep the ground as a root so that "stands still" propagates
        if ra == GROUND_VARIABLE:
            self.parent[rb], self.factor[rb] = ra, sp.Integer(1)
        elif rb == GROUND_VARIABLE:
            self.parent[ra], self.factor[ra] = rb, sp.Integer(1)
        else:  # w_ra = w_a / fa = ratio * fb / fa * w_rb
            self.parent[ra], self.factor[ra] = rb, ratio * fb / fa
        return None


@dataclass
class Kinematics:
    """Result of the kinematic step: each speed variable as a row over the free speeds."""

    dof_vars: list[str]                  # representative speed variable of each rigid DOF
    rows: dict[str, sp.Matrix]           # speed variable -> 1 x d row
    groups: dict[str, list[str]]         # representative -> blocks in that rigid group
    loops: list | None = None            # (lhs, rhs, variable): ratios that must stay equal


def _coefficient(term, symbols) -> sp.Expr:
    _, const, param, power = term
    c = sp.nsimplify(const) if float(const).is_integer() else sp.Float(const)
    if param is not None:
        c = c * symbols[param] ** power
    return c


def _kinematics(topo, mode, connections, symbols, values, preference) -> Kinematics:
    blocks = topo.blocks
    order = {name: k for k, name in enumerate(blocks)}
    subs = {symbols[k]: v for k, v in values.items()}

    def numeric_value(expr):
        return float(sp.sympify(expr).subs(subs))

    uf = _WeightedUnionFind(numeric_value)
    uf.add(GROUND_VARIABLE)
    owner: dict[str, str] = {}
    for name, block in blocks.items():
        if isinstance(block, Ground):
            continue
        for v in block.variables(mode.get(name)):
            uf.add(v)
            owner[v] = name

    def port_var(block_name, port):
        block = blocks[block_name]
        if isinstance(block, Ground):
            return GROUND_VARIABLE
        return block.port_variable(port, mode.get(block_name))

    problems = []
    for c in connections:
        a, b = port_var(c.source, c.source_port), port_var(c.target, c.target_port)
        bad = uf.union(a, b, sp.Integer(1))
        if bad:
            problems.append(_loop_message(c.text, a, b, bad))

    multi = []
    for name, block in blocks.items():
        for rel in block.relations(mode.get(name)):
            coeffs: dict[str, sp.Expr] = {}
            for term in rel.terms:
                coeffs[term[0]] = coeffs.get(term[0], 0) + _coefficient(term, symbols)
            if len(coeffs) == 2:
                (va, ca), (vb, cb) = coeffs.items()
                bad = uf.union(va, vb, -cb / ca)
                if bad:
                    problems.append(_loop_message(f"{block.kind} '{name}'", va, vb, bad))
            else:
                multi.append((name, coeffs))
    problems += _rolling_constraints(topo, uf, symbols)
    problems += _grounded_wheel_problems(blocks, mode, connections, uf)
    if problems:
        raise TopologyError(problems)

    roots: dict[str, sp.Expr] = {}
    members: dict[str, list[str]] = {}
    for v in list(uf.parent):
        if v == GROUND_VARIABLE:
            continue
        r, f = uf.find(v)
        roots[v] = (r, f)
        if r != GROUND_VARIABLE:
            members.setdefault(r, []).append(v)
    group_roots = list(members)

    def group_blocks(r):
        names = {owner[v] for v in members[r]}
        return sorted(names, key=order.get)

    wheel = next(n for n, b in blocks.items() if isinstance(b, Wheel))
    movers = [n for n, b in blocks.items() if isinstance(b, Mover)]

    def rank(r):
        names = group_blocks(r)
        if wheel in names:
            return (0, 0)
        for k, p in enumerate(preference):
            if p in names:
                return (1, k)
        for k, m in enumerate(movers):
            if m in names:
                return (2, k)
        return (3, order[names[0]])

    # Multi-term relations in terms of group speeds, columns least preferred first.
    columns = sorted(group_roots, key=rank, reverse=True)
    col_index = {r: k for k, r in enumerate(columns)}
    rows = []
    for name, coeffs in multi:
        row = [sp.Integer(0)] * len(columns)
        for v, c in coeffs.items():
            r, f = roots[v]
            if r != GROUND_VARIABLE:
                row[col_index[r]] += c * f
        rows.append((name, row))

    free = list(columns)
    dependent: dict[str, dict[str, sp.Expr]] = {}
    if rows:
        P = sp.Matrix([row for _, row in rows])
        R, pivots = P.rref(simplify=True)
        for i, pc in enumerate(pivots):
            combo = {columns[j]: sp.cancel(-R[i, j]) for j in range(len(columns))
                     if j not in pivots and R[i, j] != 0}
            if not combo:
                names = ", ".join(group_blocks(columns[pc]))
                culprits = ", ".join(sorted({n for n, _ in rows}))
                held = _ground_connections_near(blocks, mode, connections,
                                                {n for n, _ in rows})
                raise TopologyError(
                    f"over-constrained kinematics: {culprits} force blocks {names} to stand "
                    "still" + (f" (through the ground connections {held})" if held else "")
                    + "; free a member or remove a connection")
            dependent[columns[pc]] = combo
        free = [c for j, c in enumerate(columns) if j not in pivots]

    # representative speed variable of each free group
    def representative(r):
        names = group_blocks(r)
        if wheel in names:
            choice = wheel
        else:
            choice = next((p for p in preference if p in names), None)
            if choice is None:
                choice = next((m for m in movers if m in names), names[0])
        block = blocks[choice]
        var = block.speed_variable(mode.get(choice))
        if var not in members[r]:
            var = next(v for v in members[r] if owner[v] == choice)
        return var

    reps = {r: representative(r) for r in free}
    free.sort(key=lambda r: (order[owner[reps[r]]], reps[r]))
    d = len(free)
    root_rows: dict[str, sp.Matrix] = {}
    for j, r in enumerate(free):
        _, f_rep = roots[reps[r]]
        row = sp.zeros(1, d)
        row[j] = 1 / f_rep
        root_rows[r] = row
    for r, combo in dependent.items():
        row = sp.zeros(1, d)
        for fr, c in combo.items():
            row += c * root_rows[fr]
        root_rows[r] = row.applyfunc(sp.cancel)
    var_rows = {GROUND_VARIABLE: sp.zeros(1, d)}
    for v, (r, f) in roots.items():
        var_rows[v] = sp.zeros(1, d) if r == GROUND_VARIABLE else (f * root_rows[r]).applyfunc(
            sp.cancel)
    return Kinematics([reps[r] for r in free], var_rows,
                      {reps[r]: group_blocks(r) for r in free}, uf.loops)


def _rolling_constraints(topo, uf, symbols) -> list[str]:
    """Tie every further wheel to the first: ``r_1 w_1 = r_k w_k = v`` (one body, no slip).

    Each is the two-term relation of :meth:`Wheel.rolling_relation`, merged like a gear, so a
    mechanical link between the axles (a transfer case) is checked as a kinematic loop and,
    when it only agrees at the defaults, rechecked whenever ``r_*`` or ``i_*`` change.
    """
    problems = []
    wheels = topo.wheels()
    for other in wheels[1:]:
        rel = wheels[0].rolling_relation(other)
        (va, ca), (vb, cb) = ((t[0], _coefficient(t, symbols)) for t in rel.terms)
        bad = uf.union(va, vb, -cb / ca)
        if bad:
            problems.append(_loop_message(
                f"the rolling constraint of wheels '{va}' and '{vb}' (r_{va} w_{va} = "
                f"r_{vb} w_{vb})", va, vb, bad))
    return problems


def _block_parameters(block, mode, several: bool) -> dict[str, float]:
    """A block's parameters; a wheel among several names its mass share ``m_<wheel>``."""
    if isinstance(block, Wheel):
        return block.parameters(mode, several=several)
    return block.parameters(mode)


def _block_loads(block, mode, several: bool, road_wheel: str) -> list[Load]:
    """A block's loads; ``F_road`` acts once on the body, through the first wheel."""
    if isinstance(block, Wheel):
        return block.loads(mode, several=several, road=block.name == road_wheel)
    return block.loads(mode)
def _rigid_groups(blocks, mode, connections) -> dict[str, str]:
    """Speed variable -> a representative of its rigid group, ignoring the ground.

    The same merging as the kinematic step but without the fixed frame, so that a group held
    still by the ground can be traced back to the connections that tie it there.
    """
    parent: dict[str, str] = {}

    def find(v):
        parent.setdefault(v, v)
        while parent[v] != v:
            parent[v] = parent[parent[v]]
            v = parent[v]
        return v

    def port_var(name, port):
        return blocks[name].port_variable(port, mode.get(name))

    for c in connections:
        if not isinstance(blocks[c.source], Ground) and not isinstance(blocks[c.target], Ground):
            parent[find(port_var(c.source, c.source_port))] = find(port_var(c.target,
                                                                           c.target_port))
    for name, block in blocks.items():
        if isinstance(block, Ground):
            continue
        for v in block.variables(mode.get(name)):
            find(v)
        for rel in block.relations(mode.get(name)):
            names = list(dict.fromkeys(rel.variables))
            if len(names) == 2:
                parent[find(names[0])] = find(names[1])
    return {v: find(v) for v in list(parent)}


def _ground_links(blocks, mode, connections):
    """``(connection, ground block, speed variable it holds)`` for every connection to a ground."""
    out = []
    for c in connections:
        for g, (other, port) in ((c.target, (c.source, c.source_port)),
                                 (c.source, (c.target, c.target_port))):
            if isinstance(blocks[g], Ground) and not isinstance(blocks[other], Ground):
                out.append((c, g, blocks[other].port_variable(port, mode.get(other))))
    return out


def _grounded_wheel_problems(blocks, mode, connections, uf) -> list[str]:
    """A wheel rigidly tied to a ground stands still: name the connections that tie it."""
    wheels = [n for n, b in blocks.items() if isinstance(b, Wheel)]
    grounded = [w for w in wheels
                if uf.find(blocks[w].speed_variable(mode.get(w)))[0] == GROUND_VARIABLE]
    if not grounded:
        return []
    group = _rigid_groups(blocks, mode, connections)
    owner = {v: n for n, b in blocks.items() if not isinstance(b, Ground)
             for v in b.variables(mode.get(n))}
    problems = []
    for w in grounded:
        root = group[blocks[w].speed_variable(mode.get(w))]
        links = [(c, g) for c, g, v in _ground_links(blocks, mode, connections)
                 if group.get(v) == root]
        if not links:
            continue   # held through another wheel (one body): that wheel's message names it
        held = {owner[v] for v in group if group[v] == root}
        path = ", ".join(n for n in blocks if n in held)
        which = ", ".join(f"'{c.text}' (ground '{g}')" for c, g in links)
        clutches = [n for n in blocks if n in held and blocks[n].kind == "clutch"]
        fix = (f"open clutch '{clutches[0]}' (mode {clutches[0]}=open)" if clutches
               else "put a clutch between and open it")
        problems.append(f"wheel '{w}' is held still by the ground: connection {which} ties "
                        f"the rigidly linked blocks {path} to the frame; remove it, or {fix}")
    if not problems:   # not reached by the rigid links alone (defensive)
        problems.append(f"wheel '{grounded[0]}' is held still by the ground; free a member or "
                        "remove a connection to a ground")
    return problems


def _ground_connections_near(blocks, mode, connections, names) -> str:
    """The connections to a ground that hold a member of one of the named blocks."""
    group = _rigid_groups(blocks, mode, connections)
    roots = {group[v] for n in names for v in blocks[n].variables(mode.get(n)) if v in group}
    return ", ".join(f"'{c.text}'" for c, _, v in _ground_links(blocks, mode, connections)
                     if group.get(v) in roots)


def _loop_message(where, a, b, bad) -> str:
    lhs, rhs = bad
    return (f"over-constrained kinematics at {where}: two kinematic paths give the speed ratio "
            f"of '{a}' as {sp.sstr(lhs)} and as {sp.sstr(rhs)}, which differ; "
            "make the ratios consistent or open a clutch")


def _state_name(var: str) -> str:
    return "w_" + var.replace(".", "_")


def compile_topology(topo, mode, outputs, reduction, preference, *, structure_only=False):
    """Compile ``topo`` in ``mode``; see the module docstring for the derivation.

    With ``structure_only`` the derivation stops after the checks (kinematics, inertia of every
    degree of freedom) and returns a :class:`ModeStructure` instead, without inverting the
    inertia matrix: :mod:`drivelines.model.modes` lists many mode combinations this way.

    Returns
    -------
    DrivelineModel or ModeStructure
    """
    blocks = topo.blocks
    values: dict[str, float] = {}
    owner: dict[str, str] = {}
    clashes = []
    wheels = topo.wheels()
    several = len(wheels) > 1
    for name, block in blocks.items():
        for key, value in _block_parameters(block, mode.get(name), several).items():
            if key in owner and owner[key] != name:
                clashes.append(f"parameter '{key}' would belong to both {blocks[owner[key]].kind} "
                               f"'{owner[key]}' and {block.kind} '{name}'; rename one of them")
            owner.setdefault(key, name)
            values[key] = value
    if clashes:
        raise TopologyError(clashes)
    if reduction is not None:
        values[reduction.parameter] = float(reduction.default)
    symbols = {k: parameter_symbol(k) for k in values}
    connections = topo.resolved_connections()
    kin = _kinematics(topo, mode, connections, symbols, values, preference)
    d = len(kin.dof_vars)
    row = kin.rows

    loads: list[Load] = []
    for name, block in blocks.items():
        loads += _block_loads(block, mode.get(name), several, wheels[0].name)
    springs = [ld for ld in loads if ld.kind == "spring"]
    nf = len(springs)

    M = sp.zeros(d, d)
    Dm = sp.zeros(d, d)
    Km = sp.zeros(d, nf)
    E = sp.zeros(nf, d)
    inputs, G_cols = [], []
    h = sp.zeros(d, 1)
    for ld in loads:
        N = row[ld.var]
        if ld.kind == "inertia":
            M += symbols[ld.param] * (N.T * N)
        elif ld.kind == "mass":
            M += symbols[ld.param] * symbols[ld.param2] ** 2 * (N.T * N)
        elif ld.kind == "friction":
            Dm += symbols[ld.param] * (N.T * N)
        elif ld.kind == "torque":
            inputs.append(ld.param)
            G_cols.append(N.T)
        elif ld.kind == "road":
            h += -symbols[ld.param] * N.T
    for j, ld in enumerate(springs):
        Ej = row[ld.var] - row[ld.var2]
        E[j, :] = Ej
        Km[:, j] = symbols[ld.param] * Ej.T
        if ld.param2 is not None:
            Dm += symbols[ld.param2] * (Ej.T * Ej)
    G = sp.Matrix.hstack(*G_cols) if G_cols else sp.zeros(d, 0)

    state_vars = list(kin.dof_vars)
    speed_states = [_state_name(v) for v in state_vars]
    reduction_maps = None
    if reduction is not None:
        full = dict(speed_states=tuple(speed_states), rows=dict(row), inputs=tuple(inputs))
        M, Dm, Km, G, h, E, row, speed_states, inputs, P, V = _reduce(
            reduction, topo, mode, M, Dm, Km, G, h, E, row, speed_states, inputs, symbols)
        reduction_maps = dict(full, P=P, V=V)
        d = len(speed_states)

    _check_mass_matrix(M, values, symbols, speed_states, kin)
    if structure_only:
        return ModeStructure(tuple(speed_states + [f"dtheta_{ld.block}" for ld in springs]),
                             tuple(inputs), tuple(u for u, col in zip(inputs, G_cols, strict=True)
                                                  if any(c != 0 for c in col)))

    Minv = M.inv() if d <= 3 else M.inv(method="LU")
    if d > 1:
        Minv = Minv.applyfunc(sp.cancel)
    A_qq = -(Minv * Dm)
    A_qt = -(Minv * Km)
    n = d + nf
    A = sp.zeros(n, n)
    A[:d, :d] = A_qq
    if nf:
        A[:d, d:] = A_qt
        A[d:, :d] = E
    B = sp.zeros(n, G.shape[1])
    B[:d, :] = Minv * G
    H = sp.zeros(n, 1)
    H[:d, :] = Minv * h
    if d > 1:
        A, B, H = (X.applyfunc(sp.cancel) for X in (A, B, H))

    twist_states = [f"dtheta_{ld.block}" for ld in springs]
    states = speed_states + twist_states
    seen: dict[str, int] = {}
    for s_ in states:
        seen[s_] = seen.get(s_, 0) + 1
    dup = [s_ for s_, c in seen.items() if c > 1]
    if dup:
        raise TopologyError(f"state name {dup[0]!r} would name two different speeds (a block "
                            "named like another block's port, e.g. 'f2_in' and 'f2.in'); "
                            "rename the block")

    wheel = topo.wheel()
    out_names = ["v_veh"]
    C_rows = [symbols[wheel.radius_param] * row[wheel.name].row_join(sp.zeros(1, nf))]
    for o in outputs:
        C_rows.append(_output_row(o, topo, mode, row, states, nf))
        out_names.append(_output_name(o, states))
    C = sp.Matrix.vstack(*C_rows)
    Dmat = sp.zeros(C.shape[0], B.shape[1])

    speed_map = {}
    for name, block in blocks.items():
        if isinstance(block, Ground):
            continue
        speed_map[name] = row[block.speed_variable(mode.get(name))]
    return DrivelineModel(
        name=topo.name, mode=dict(mode), states=tuple(states), inputs=tuple(inputs),
        disturbances=("F_road",), outputs=tuple(out_names), parameters=dict(values),
        A=A, B=B, H=H, C=C, D=Dmat, mass_matrix=M, damping_matrix=Dm, input_matrix=G,
        road_vector=h, speed_rows=speed_map, port_rows=dict(row),
        groups={_state_name(v): tuple(g) for v, g in kin.groups.items()},
        wheel=wheel.name, wheels=tuple(w.name for w in wheels),
        reduction=None if reduction is None else reduction.name,
        loop_constraints=tuple(kin.loops or ()), stiffness_matrix=Km, twist_matrix=E,
        loads=tuple(loads), reduction_maps=reduction_maps)


@dataclass(frozen=True)
class ModeStructure:
    """What a mode combination compiles to, short of the matrices.

    ``acting_inputs`` are the inputs whose torque reaches a degree of freedom (a mover locked to
    the ground by an engaged clutch does not).
    """

    states: tuple[str, ...]
    inputs: tuple[str, ...]
    acting_inputs: tuple[str, ...]


def _output_name(o: str, states) -> str:
    return o if o in states else _state_name(o)


def _output_row(o, topo, mode, row, states, nf):
    blocks = topo.blocks
    if o in states:
        r = sp.zeros(1, len(states))
        r[states.index(o)] = 1
        return r
    name, _, port = o.partition(".")
    if name not in blocks:
        valid = list(blocks) + list(states)
        raise TopologyError(
            f"output '{o}': unknown block or state '{name}' ({suggest(name, valid)})")
    block = blocks[name]
    if port:
        if port not in block.port_names:
            raise TopologyError(f"output '{o}': {block.kind} '{name}' has no port '{port}' "
                                f"({suggest(port, block.port_names)})")
        var = block.port_variable(port, mode.get(name))
    else:
        var = block.speed_variable(mode.get(name))
    base = row[var] if var in row else sp.zeros(1, len(states) - nf)
    return base.row_join(sp.zeros(1, nf))


def _reduce(red, topo, mode, M, Dm, Km, G, h, E, row, speed_states, inputs, symbols):
    """Impose ``w_fast = beta * w_slow`` held by the reacting mover; project out its torque.

    ``q_full = V q`` and the reduced equations are ``P`` times the full ones, so
    ``M_r = P M V``, ``D_r = P D V``, ``K_r = P K``, ``G_r = P G``, ``h_r = P h``, ``E_r = E V``.
    """
    blocks = topo.blocks
    beta = symbols[red.parameter]
    fast = row[blocks[red.fast].speed_variable(mode.get(red.fast))]
    slow = row[blocks[red.slow].speed_variable(mode.get(red.slow))]
    constraint = fast - beta * slow
    d = M.shape[0]
    if all(sp.simplify(c) == 0 for c in constraint):
        raise TopologyError(f"reduction '{red.name}': '{red.fast}' and '{red.slow}' are already "
                            "rigidly linked; nothing to reduce")
    # eliminate a state the constraint involves; the wheel speed stays a state when it can
    wheel_state = _state_name(blocks[topo.wheel().name].speed_variable())
    involved = [k for k in range(d) if sp.simplify(constraint[k]) != 0]
    others = [k for k in involved if speed_states[k] != wheel_state]
    j = others[-1] if others else involved[-1]
    V = sp.zeros(d, d - 1)
    keep = [k for k in range(d) if k != j]
    for col, k in enumerate(keep):
        V[k, col] = 1
        V[j, col] = sp.cancel(-constraint[k] / constraint[j])
    react = red.reaction
    try:
        gcol = G[:, inputs.index(f"U_{react}")]
    except ValueError:
        raise TopologyError(f"reduction '{red.name}': reaction block '{react}' has no input "
                            "torque in this mode") from None
    jr = max((k for k in range(d) if sp.simplify(gcol[k]) != 0), default=None)
    if jr is None:
        raise TopologyError(f"reduction '{red.name}': '{react}' does no work on the model")
    P = sp.zeros(d - 1, d)
    for r_, k in enumerate(k for k in range(d) if k != jr):
        P[r_, k] = 1
        P[r_, jr] = sp.cancel(-gcol[k] / gcol[jr])
    cancel = lambda X: X.applyfunc(sp.cancel)  # noqa: E731
    M_r, D_r, K_r = cancel(P * M * V), cancel(P * Dm * V), cancel(P * Km)
    keep_inputs = [k for k, u in enumerate(inputs) if u != f"U_{react}"]
    G_r = cancel(P * G[:, keep_inputs]) if keep_inputs else sp.zeros(d - 1, 0)
    h_r = cancel(P * h)
    E_r = cancel(E * V)
    row_r = {v: cancel(r * V) for v, r in row.items()}
    states_r = [s for k, s in enumerate(speed_states) if k != j]
    return (M_r, D_r, K_r, G_r, h_r, E_r, row_r, states_r, [inputs[k] for k in keep_inputs],
            P, V)


def _check_mass_matrix(M, values, symbols, states, kin):
    """A rigid degree of freedom without inertia makes the model singular: name it."""
    if M.shape[0] == 0:
        raise TopologyError("the topology has no degree of freedom: everything stands still")
    Mn = np.array(M.subs({symbols[k]: v for k, v in values.items()}), dtype=float)
    w, V = np.linalg.eigh(Mn)
    scale = max(abs(w).max(), 1e-300)
    bad = [V[:, k] for k in range(len(w)) if w[k] <= 1e-12 * scale]
    if bad:
        names = []
        for vec in bad:
            for k in np.flatnonzero(np.abs(vec) > 1e-6):
                names.append(states[k])
        detail = "; ".join(f"{s} (blocks {', '.join(kin.groups.get(_var_of(s, kin), ()))})"
                           for s in dict.fromkeys(names))
        raise TopologyError(f"degree of freedom without inertia: {detail}; give one of its "
                            "blocks an inertia J > 0 or connect it")


def _var_of(state: str, kin) -> str:
    for v in kin.groups:
        if _state_name(v) == state:
            return v
    return state


__all__ = [
    "parameter_symbol",
    "Kinematics",
    "compile_topology",
    "ModeStructure",
]
