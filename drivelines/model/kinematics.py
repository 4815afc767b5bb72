"""Step 1 of the compiler: the kinematics of a topology in one mode.

Every block contributes speed variables and linear relations between them; connections equate
port speeds; several wheel blocks roll on one body (``r_1 w_1 = r_k w_k``). Two-term relations
(gears, rigid joints) are merged with a weighted union-find, so each group of rigidly linked
parts keeps one speed and each member a ratio to it; a loop whose ratios disagree is
over-constrained. Relations with three or more groups (planetary sets) are row-reduced, keeping
the preferred groups free. The free groups are the rigid degrees of freedom ``q``; every speed is
``w_v = N_v q``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from drivelines.errors import TopologyError
from drivelines.model.blocks import GROUND_VARIABLE, Ground, Mover, Wheel

__all__ = ["Kinematics", "kinematics"]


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
            if sp.simplify(lhs - rhs) != 0:  # consistent at the defaults only: keep checking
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

    dof_vars: list[str]  # representative speed variable of each rigid DOF
    rows: dict[str, sp.Matrix]  # speed variable -> 1 x d row
    groups: dict[str, list[str]]  # representative -> blocks in that rigid group
    loops: list | None = None  # (lhs, rhs, variable): ratios that must stay equal


def _coefficient(term, symbols) -> sp.Expr:
    _, const, param, power = term
    c = sp.nsimplify(const) if float(const).is_integer() else sp.Float(const)
    if param is not None:
        c = c * symbols[param] ** power
    return c


def kinematics(topo, mode, connections, symbols, values, preference) -> Kinematics:
    """Step 1 of the derivation (module docstring of :mod:`drivelines.model.compiler`).

    Merge the two-term relations, row-reduce the multi-term ones (planetary sets) keeping the
    preferred groups free, and write every speed variable as a row over the free speeds.

    Parameters
    ----------
    topo : Topology
        A validated topology.
    mode : dict
        Block name -> state (clutch ``open``/``closed``, ...) for this compile.
    connections : list of ResolvedConnection
        ``topo.resolved_connections()``.
    symbols : dict
        Parameter name -> SymPy symbol.
    values : dict
        Parameter name -> default value (to tell consistent loops from bad ones).
    preference : sequence of str
        Blocks whose speeds should be states, in order.

    Returns
    -------
    Kinematics

    Raises
    ------
    TopologyError
        Over-constrained kinematics (a loop of disagreeing ratios, blocks forced to stand
        still, a wheel held by the ground).
    """
    uf, owner, multi = _merge_two_term(topo, mode, connections, symbols, values)
    groups = _Groups.build(topo, mode, uf, owner, preference)
    # Multi-term relations in terms of group speeds, columns least preferred first.
    columns = sorted(groups.members, key=groups.rank, reverse=True)
    free, dependent = _eliminate(groups, columns, multi, connections)
    return _speed_rows(groups, free, dependent, uf.loops)


def _merge_two_term(topo, mode, connections, symbols, values):
    """Union-find of every connection, two-term relation and rolling constraint.

    Returns the union-find, the owner block of each speed variable and the relations with three
    or more variables, ``[(block name, {variable: coefficient})]``; raises the loop problems.
    """
    blocks = topo.blocks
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
    return uf, owner, multi


@dataclass
class _Groups:
    """The rigid groups after merging: each variable's root and ratio, each root's members."""

    blocks: dict
    mode: dict
    owner: dict[str, str]  # speed variable -> block
    roots: dict[str, tuple[str, sp.Expr]]  # speed variable -> (root, w_v / w_root)
    members: dict[str, list[str]]  # root (not the ground) -> its speed variables
    wheel: str
    movers: list[str]
    preference: tuple
    order: dict[str, int]  # block -> position in the topology

    @classmethod
    def build(cls, topo, mode, uf, owner, preference) -> _Groups:
        blocks = topo.blocks
        roots: dict[str, tuple[str, sp.Expr]] = {}
        members: dict[str, list[str]] = {}
        for v in list(uf.parent):
            if v == GROUND_VARIABLE:
                continue
            r, f = uf.find(v)
            roots[v] = (r, f)
            if r != GROUND_VARIABLE:
                members.setdefault(r, []).append(v)
        wheel = next(n for n, b in blocks.items() if isinstance(b, Wheel))
        movers = [n for n, b in blocks.items() if isinstance(b, Mover)]
        order = {name: k for k, name in enumerate(blocks)}
        return cls(blocks, mode, owner, roots, members, wheel, movers, tuple(preference), order)

    def block_names(self, r) -> list[str]:
        """The blocks of group ``r``, in topology order."""
        names = {self.owner[v] for v in self.members[r]}
        return sorted(names, key=self.order.__getitem__)

    def rank(self, r) -> tuple[int, int]:
        """Which groups become states first: the wheel, preferred blocks, movers, the rest."""
        names = self.block_names(r)
        if self.wheel in names:
            return (0, 0)
        for k, p in enumerate(self.preference):
            if p in names:
                return (1, k)
        for k, m in enumerate(self.movers):
            if m in names:
                return (2, k)
        return (3, self.order[names[0]])

    def representative(self, r) -> str:
        """The speed variable that names free group ``r``'s state."""
        names = self.block_names(r)
        choice: str | None = self.wheel if self.wheel in names else None
        if choice is None:
            choice = next((p for p in self.preference if p in names), None)
        if choice is None:
            choice = next((m for m in self.movers if m in names), names[0])
        block = self.blocks[choice]
        var = block.speed_variable(self.mode.get(choice))
        if var not in self.members[r]:
            var = next(v for v in self.members[r] if self.owner[v] == choice)
        return var


def _eliminate(groups: _Groups, columns, multi, connections):
    """Row-reduce the multi-term relations: the free groups and each dependent one's combination."""
    col_index = {r: k for k, r in enumerate(columns)}
    rows = []
    for name, coeffs in multi:
        row = [sp.Integer(0)] * len(columns)
        for v, c in coeffs.items():
            r, f = groups.roots[v]
            if r != GROUND_VARIABLE:
                row[col_index[r]] += c * f
        rows.append((name, row))

    free = list(columns)
    dependent: dict[str, dict[str, sp.Expr]] = {}
    if rows:
        P = sp.Matrix([row for _, row in rows])
        R, pivots = P.rref(simplify=True)
        for i, pc in enumerate(pivots):
            combo = {
                columns[j]: sp.cancel(-R[i, j])
                for j in range(len(columns))
                if j not in pivots and R[i, j] != 0
            }
            if not combo:
                names = ", ".join(groups.block_names(columns[pc]))
                culprits = ", ".join(sorted({n for n, _ in rows}))
                held = _ground_connections_near(
                    groups.blocks, groups.mode, connections, {n for n, _ in rows}
                )
                raise TopologyError(
                    f"over-constrained kinematics: {culprits} force blocks {names} to stand "
                    "still"
                    + (f" (through the ground connections {held})" if held else "")
                    + "; free a member or remove a connection"
                )
            dependent[columns[pc]] = combo
        free = [c for j, c in enumerate(columns) if j not in pivots]
    return free, dependent


def _speed_rows(groups: _Groups, free, dependent, loops) -> Kinematics:
    """Every speed variable as a row over the free groups' representative speeds."""
    reps = {r: groups.representative(r) for r in free}
    free.sort(key=lambda r: (groups.order[groups.owner[reps[r]]], reps[r]))
    d = len(free)
    root_rows: dict[str, sp.Matrix] = {}
    for j, r in enumerate(free):
        _, f_rep = groups.roots[reps[r]]
        row = sp.zeros(1, d)
        row[j] = 1 / f_rep
        root_rows[r] = row
    for r, combo in dependent.items():
        row = sp.zeros(1, d)
        for fr, c in combo.items():
            row += c * root_rows[fr]
        root_rows[r] = row.applyfunc(sp.cancel)
    var_rows = {GROUND_VARIABLE: sp.zeros(1, d)}
    for v, (r, f) in groups.roots.items():
        var_rows[v] = (
            sp.zeros(1, d) if r == GROUND_VARIABLE else (f * root_rows[r]).applyfunc(sp.cancel)
        )
    return Kinematics(
        [reps[r] for r in free], var_rows, {reps[r]: groups.block_names(r) for r in free}, loops
    )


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
            problems.append(
                _loop_message(
                    f"the rolling constraint of wheels '{va}' and '{vb}' (r_{va} w_{va} = "
                    f"r_{vb} w_{vb})",
                    va,
                    vb,
                    bad,
                )
            )
    return problems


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
            parent[find(port_var(c.source, c.source_port))] = find(
                port_var(c.target, c.target_port)
            )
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
        for g, (other, port) in (
            (c.target, (c.source, c.source_port)),
            (c.source, (c.target, c.target_port)),
        ):
            if isinstance(blocks[g], Ground) and not isinstance(blocks[other], Ground):
                out.append((c, g, blocks[other].port_variable(port, mode.get(other))))
    return out


def _grounded_wheel_problems(blocks, mode, connections, uf) -> list[str]:
    """A wheel rigidly tied to a ground stands still: name the connections that tie it."""
    wheels = [n for n, b in blocks.items() if isinstance(b, Wheel)]
    grounded = [
        w for w in wheels if uf.find(blocks[w].speed_variable(mode.get(w)))[0] == GROUND_VARIABLE
    ]
    if not grounded:
        return []
    group = _rigid_groups(blocks, mode, connections)
    owner = {
        v: n
        for n, b in blocks.items()
        if not isinstance(b, Ground)
        for v in b.variables(mode.get(n))
    }
    problems = []
    for w in grounded:
        root = group[blocks[w].speed_variable(mode.get(w))]
        links = [
            (c, g) for c, g, v in _ground_links(blocks, mode, connections) if group.get(v) == root
        ]
        if not links:
            continue  # held through another wheel (one body): that wheel's message names it
        held = {owner[v] for v in group if group[v] == root}
        path = ", ".join(n for n in blocks if n in held)
        which = ", ".join(f"'{c.text}' (ground '{g}')" for c, g in links)
        clutches = [n for n in blocks if n in held and blocks[n].kind == "clutch"]
        fix = (
            f"open clutch '{clutches[0]}' (mode {clutches[0]}=open)"
            if clutches
            else "put a clutch between and open it"
        )
        problems.append(
            f"wheel '{w}' is held still by the ground: connection {which} ties "
            f"the rigidly linked blocks {path} to the frame; remove it, or {fix}"
        )
    if not problems:  # not reached by the rigid links alone (defensive)
        problems.append(
            f"wheel '{grounded[0]}' is held still by the ground; free a member or "
            "remove a connection to a ground"
        )
    return problems


def _ground_connections_near(blocks, mode, connections, names) -> str:
    """The connections to a ground that hold a member of one of the named blocks."""
    group = _rigid_groups(blocks, mode, connections)
    roots = {group[v] for n in names for v in blocks[n].variables(mode.get(n)) if v in group}
    return ", ".join(
        f"'{c.text}'"
        for c, _, v in _ground_links(blocks, mode, connections)
        if group.get(v) in roots
    )


def _loop_message(where, a, b, bad) -> str:
    lhs, rhs = bad
    return (
        f"over-constrained kinematics at {where}: two kinematic paths give the speed ratio "
        f"of '{a}' as {sp.sstr(lhs)} and as {sp.sstr(rhs)}, which differ; "
        "make the ratios consistent or open a clutch"
    )
