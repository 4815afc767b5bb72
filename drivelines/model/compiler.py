"""Compile a validated topology into a symbolic state-space model.

The derivation is general (thesis §4.3.1 Steps 02-05, done by virtual work instead of by hand):

1. **Kinematics** (:mod:`drivelines.model.kinematics`). Every block contributes speed
   variables and linear relations between them; connections equate port speeds; several wheel
   blocks roll on one body (``r_1 w_1 = r_k w_k``). Two-term relations (gears, rigid joints) are
   merged with a weighted union-find, so each group of rigidly linked parts keeps one speed and
   each member a ratio to it; a loop whose ratios disagree is over-constrained. Relations with
   three or more groups (planetary sets) are row-reduced, keeping the preferred groups free. The
   free groups are the rigid degrees of freedom ``q``; every speed is ``w_v = N_v q``.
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
from drivelines.model.blocks import Ground, Load, Wheel
from drivelines.model.driveline_model import DrivelineModel
from drivelines.model.kinematics import Kinematics, kinematics
from drivelines.model.symbols import parameter_symbol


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
    wheels = topo.wheels()
    several = len(wheels) > 1
    values = _parameter_values(blocks, mode, several, reduction)
    symbols = {k: parameter_symbol(k) for k in values}
    connections = topo.resolved_connections()
    kin = kinematics(topo, mode, connections, symbols, values, preference)
    row = kin.rows

    loads: list[Load] = []
    for name, block in blocks.items():
        loads += _block_loads(block, mode.get(name), several, wheels[0].name)
    springs = [ld for ld in loads if ld.kind == "spring"]
    nf = len(springs)
    M, Dm, Km, E, G, h, inputs, G_cols = _virtual_power(
        loads, springs, row, symbols, len(kin.dof_vars)
    )

    speed_states = [_state_name(v) for v in kin.dof_vars]
    reduction_maps = None
    if reduction is not None:
        full = dict(speed_states=tuple(speed_states), rows=dict(row), inputs=tuple(inputs))
        M, Dm, Km, G, h, E, row, speed_states, inputs, P, V = _reduce(
            reduction, topo, mode, M, Dm, Km, G, h, E, row, speed_states, inputs, symbols
        )
        reduction_maps = dict(full, P=P, V=V)

    _check_mass_matrix(M, values, symbols, speed_states, kin)
    if structure_only:
        return ModeStructure(
            tuple(speed_states + [f"dtheta_{ld.block}" for ld in springs]),
            tuple(inputs),
            tuple(u for u, col in zip(inputs, G_cols, strict=True) if any(c != 0 for c in col)),
        )

    A, B, H = _state_space(M, Dm, Km, G, h, E)
    states = speed_states + [f"dtheta_{ld.block}" for ld in springs]
    _check_unique_states(states)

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
        name=topo.name,
        mode=dict(mode),
        states=tuple(states),
        inputs=tuple(inputs),
        disturbances=("F_road",),
        outputs=tuple(out_names),
        parameters=dict(values),
        A=A,
        B=B,
        H=H,
        C=C,
        D=Dmat,
        mass_matrix=M,
        damping_matrix=Dm,
        input_matrix=G,
        road_vector=h,
        speed_rows=speed_map,
        port_rows=dict(row),
        groups={_state_name(v): tuple(g) for v, g in kin.groups.items()},
        wheel=wheel.name,
        wheels=tuple(w.name for w in wheels),
        reduction=None if reduction is None else reduction.name,
        loop_constraints=tuple(kin.loops or ()),
        stiffness_matrix=Km,
        twist_matrix=E,
        loads=tuple(loads),
        reduction_maps=reduction_maps,
    )


def _parameter_values(blocks, mode, several: bool, reduction) -> dict[str, float]:
    """Every block's parameter defaults (and the reduction's); a name owned twice is an error."""
    values: dict[str, float] = {}
    owner: dict[str, str] = {}
    clashes = []
    for name, block in blocks.items():
        for key, value in _block_parameters(block, mode.get(name), several).items():
            if key in owner and owner[key] != name:
                clashes.append(
                    f"parameter '{key}' would belong to both {blocks[owner[key]].kind} "
                    f"'{owner[key]}' and {block.kind} '{name}'; rename one of them"
                )
            owner.setdefault(key, name)
            values[key] = value
    if clashes:
        raise TopologyError(clashes)
    if reduction is not None:
        values[reduction.parameter] = float(reduction.default)
    return values


def _virtual_power(loads, springs, row, symbols, d):
    """Step 3: ``M``, ``D``, ``K``, ``E``, ``G``, ``h`` by virtual power over the loads.

    Returns ``(M, D, K, E, G, h, inputs, G_columns)``.
    """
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
    return M, Dm, Km, E, G, h, inputs, G_cols


def _state_space(M, Dm, Km, G, h, E):
    """Step 4: ``A = [[-M^-1 D, -M^-1 K], [E, 0]]``, ``B = [M^-1 G; 0]``, ``H = [M^-1 h; 0]``."""
    d, nf = M.shape[0], E.shape[0]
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
    return A, B, H


def _check_unique_states(states: list[str]) -> None:
    seen: dict[str, int] = {}
    for s_ in states:
        seen[s_] = seen.get(s_, 0) + 1
    dup = [s_ for s_, c in seen.items() if c > 1]
    if dup:
        raise TopologyError(
            f"state name {dup[0]!r} would name two different speeds (a block "
            "named like another block's port, e.g. 'f2_in' and 'f2.in'); "
            "rename the block"
        )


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
            f"output '{o}': unknown block or state '{name}' ({suggest(name, valid)})"
        )
    block = blocks[name]
    if port:
        if port not in block.port_names:
            raise TopologyError(
                f"output '{o}': {block.kind} '{name}' has no port '{port}' "
                f"({suggest(port, block.port_names)})"
            )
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
        raise TopologyError(
            f"reduction '{red.name}': '{red.fast}' and '{red.slow}' are already "
            "rigidly linked; nothing to reduce"
        )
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
        raise TopologyError(
            f"reduction '{red.name}': reaction block '{react}' has no input torque in this mode"
        ) from None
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
    return (M_r, D_r, K_r, G_r, h_r, E_r, row_r, states_r, [inputs[k] for k in keep_inputs], P, V)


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
        detail = "; ".join(
            f"{s} (blocks {', '.join(kin.groups.get(_var_of(s, kin), ()))})"
            for s in dict.fromkeys(names)
        )
        raise TopologyError(
            f"degree of freedom without inertia: {detail}; give one of its "
            "blocks an inertia J > 0 or connect it"
        )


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
