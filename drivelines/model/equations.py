"""Readable equations of a compiled model: the structured form the derivation already has.

Instead of the expanded ``x' = A x + B u + H l`` (whose entries are ratios of long polynomials
once ``M^-1`` is multiplied out), print the virtual-power form of :mod:`drivelines.model.compiler`::

    M q' = -D q - K theta + G u + h l,    theta' = E q,    y = C x

with every entry written in named intermediate quantities, each defined once:

* speed ratios ``n_<var>_<state>`` (``n_<var>`` with one speed state): the speed of a loaded
  shaft per unit of a speed state, the other states held (the kinematic rows ``N_v``);
  common factors of several ratios are named too (``sympy.cse``), after the ratio they equal
  when there is one;
* reflected inertias ``J_eq_<state>`` (diagonal of ``M = sum J N^T N + m r^2 ...``) and
  couplings ``J_<state>_<state>``; likewise the reflected damping ``b_eq_<state>``,
  ``b_<state>_<state>`` of ``D = sum b N^T N + sum c E^T E``.

The structure is rebuilt from the blocks' loads stored on the model, so it is the derivation,
not a simplification of ``A``. A reduced model is the full form combined by the reduction's maps
(``q_full = V q``, ``M = P M_full V``, ...; entries ``v_``, ``p_``, ``J_red_``, ``b_red_``). A
model without stored loads (built by hand) gets its matrix entries named and their common
subexpressions ``s1, s2, ...`` pulled out by ``sympy.cse``. :meth:`StructuredEquations.matrices`
turns the form back into ``A, B, H`` (the tests check it equals the model at random parameters).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import sympy as sp

from drivelines.errors import ParameterError

#: The form every structured model follows (printed in the header and stored in the JSON).
FORM = "M q' = -D q - K theta + G u + h l,  theta' = E q,  y = C x"
_GREEK = {"gamma": r"\gamma", "beta": r"\beta", "theta": r"\theta", "omega": r"\omega"}


@dataclass(frozen=True)
class StructuredEquations:
    """The model as ``M q' = -D q - K theta + G u + h l``, ``theta' = E q``, ``y = C x``.

    Attributes
    ----------
    name : str
        Model name.
    speed_states, twist_states : tuple of str
        ``q`` (speeds [rad/s]) and ``theta`` (twists [rad]); ``x = [q; theta]``.
    inputs, outputs : tuple of str
        ``u`` (mover torques [N·m]) and ``y``; the load is ``l = F_road`` [N].
    quantities : dict
        Name -> SymPy definition, in order: each uses parameters and earlier quantities only.
    M, D, K, G, h, E, C : sympy.Matrix
        Inertia [kg·m²], damping [N·m·s/rad], stiffness [N·m/rad], input map [-], road map [m],
        twist map [-] and output map, in parameters and quantity symbols.
    parameters : tuple of str
        The model's parameter names (the other free symbols).
    reduction : str or None
        The reduction applied to the model (its matrices are then the reduced ones).
    reduction_note : str
        How the reduced matrices follow from the full ones (empty without a reduction).
    """

    name: str
    speed_states: tuple[str, ...]
    twist_states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    parameters: tuple[str, ...]
    quantities: dict[str, sp.Expr]
    M: sp.Matrix
    D: sp.Matrix
    K: sp.Matrix
    G: sp.Matrix
    h: sp.Matrix
    E: sp.Matrix
    C: sp.Matrix
    reduction: str | None = None
    reduction_note: str = ""

    # -- exact reconstruction ----------------------------------------------------------------
    def expanded_matrices(self) -> dict[str, sp.Matrix]:
        """M, D, K, G, h, E, C with every named quantity substituted (parameters only)."""
        full = _substitution(self.quantities)
        return {k: getattr(self, k).xreplace(full) for k in "M D K G h E C".split()}

    def matrices(self, params: dict[str, float]) -> dict[str, np.ndarray]:
        """Evaluate the structured form at ``params`` (every parameter, SI units).

        Returns
        -------
        dict
            ``M, D, K, G, h, E, C`` and the state space ``A, B, H`` they give
            (``A = [[-M^-1 D, -M^-1 K], [E, 0]]``, ``B = [M^-1 G; 0]``, ``H = [M^-1 h; 0]``).

        Raises
        ------
        ParameterError
            A parameter of the model has no value in ``params``.
        """
        missing = [k for k in self.parameters if k not in params]
        if missing:
            raise ParameterError(
                f"model '{self.name}': no value for parameter '{missing[0]}' "
                "(use model.resolve_parameters(...) for the defaults)"
            )
        env: dict[sp.Symbol, sp.Expr] = {
            sp.Symbol(k, positive=True): sp.Float(v) for k, v in params.items()
        }
        for name, expr in self.quantities.items():
            env[sp.Symbol(name, real=True)] = sp.Float(expr.xreplace(env))
        out = {
            k: np.array(getattr(self, k).xreplace(env), dtype=float).reshape(getattr(self, k).shape)
            for k in "M D K G h E C".split()
        }
        d, nf = len(self.speed_states), len(self.twist_states)
        Mi = np.linalg.inv(out["M"])
        A = np.zeros((d + nf, d + nf))
        A[:d, :d] = -Mi @ out["D"]
        A[:d, d:] = -Mi @ out["K"]
        A[d:, :d] = out["E"]
        B = np.zeros((d + nf, out["G"].shape[1]))
        B[:d] = Mi @ out["G"]
        H = np.zeros((d + nf, 1))
        H[:d] = Mi @ out["h"]
        out.update(A=A, B=B, H=H)
        return out

    # -- text --------------------------------------------------------------------------------
    def _rows(self, printer, var, dot, sep) -> tuple[list, list, list]:
        """(lhs, rhs) of the dynamics, twist and output rows, rendered with ``printer``."""
        q, th = self.speed_states, self.twist_states
        dyn = []
        for i in range(len(q)):
            lhs = _join([(self.M[i, j], dot(q[j])) for j in range(len(q))], printer, sep)
            rhs = _join(
                [(-self.D[i, j], var(q[j])) for j in range(len(q))]
                + [(-self.K[i, j], var(th[j])) for j in range(len(th))]
                + [(self.G[i, k], var(u)) for k, u in enumerate(self.inputs)]
                + [(self.h[i, 0], var("F_road"))],
                printer,
                sep,
            )
            dyn.append((lhs, rhs))
        twist = [
            (dot(t), _join([(self.E[j, k], var(q[k])) for k in range(len(q))], printer, sep))
            for j, t in enumerate(th)
        ]
        x = list(q) + list(th)
        out = [
            (var(o), _join([(self.C[k, j], var(x[j])) for j in range(len(x))], printer, sep))
            for k, o in enumerate(self.outputs)
        ]
        return dyn, twist, out

    def lines(self) -> list[str]:
        """The structured equations as text lines (SymPy syntax for every expression)."""
        q, th = self.speed_states, self.twist_states
        dyn, twist, out = self._rows(sp.sstr, str, lambda s: f"{s}'", "*")
        lines = [f"{FORM}", f"  q = [{', '.join(q)}]   theta = [{', '.join(th)}]"]
        lines += ["  " + part for part in self._note()]
        lines += [f"{lhs} = {rhs}" for lhs, rhs in dyn + twist + out]
        if self.quantities:
            lines.append(f"where ({self._legend()})")
            lines += [f"  {k} = {sp.sstr(v)}" for k, v in self.quantities.items()]
        return lines

    def _note(self) -> list[str]:
        if not self.reduction:
            return []
        return (self.reduction_note or f"reduction '{self.reduction}'").splitlines()

    def _legend(self) -> str:
        kinds = {
            m.group() for m in (re.match(r"[a-z]+|[A-Z]+_[a-z]+", k) for k in self.quantities) if m
        }
        out = []
        if "n" in kinds:
            out.append("n_X_Y: speed of X per unit speed state w_Y")
        if kinds & {"J_eq", "b_eq"}:
            out.append("J_eq, b_eq: inertia, damping reflected to a state")
        if kinds & {"J_red", "b_red"}:
            out.append("J_red, b_red: the same after the reduction")
        if "s" in kinds:
            out.append("s1, s2...: common subexpressions")
        return "; ".join(out)

    def latex(self) -> str:
        """A LaTeX fragment (``align`` environments; needs ``amsmath``) of the structured form."""
        names = {sp.Symbol(k, real=True): latex_name(k) for k in self.quantities}
        names.update({sp.Symbol(k, positive=True): latex_name(k) for k in self.parameters})

        def printer(e):
            return sp.latex(e, symbol_names=names)

        dyn, twist, out = self._rows(
            printer, latex_name, lambda s: _latex_dot(latex_name(s)), r"\,"
        )
        body = [f"{lhs} &= {rhs}" for lhs, rhs in dyn + twist + out]
        text = [
            f"% Structured equations of the driveline model '{self.name}' (drivelines)",
            "% " + FORM,
        ]
        text += ["% " + part for part in self._note()]
        text += [r"\begin{align}", " \\\\\n".join(body), r"\end{align}"]
        if self.quantities:
            text += [
                "where",
                r"\begin{align*}",
                " \\\\\n".join(
                    f"{latex_name(k)} &= {printer(v)}" for k, v in self.quantities.items()
                ),
                r"\end{align*}",
            ]
        return "\n".join(text) + "\n"

    def to_dict(self) -> dict:
        """JSON-ready strings (SymPy syntax): quantities in order, then every matrix."""

        def rows(M):
            return [[sp.sstr(M[i, j]) for j in range(M.shape[1])] for i in range(M.shape[0])]

        return {
            "form": FORM,
            "q": list(self.speed_states),
            "theta": list(self.twist_states),
            "u": list(self.inputs),
            "l": ["F_road"],
            "y": list(self.outputs),
            "reduction": self.reduction,
            "reduction_note": self.reduction_note,
            "quantities": {k: sp.sstr(v) for k, v in self.quantities.items()},
            **{k: rows(getattr(self, k)) for k in "M D K G h E C".split()},
        }


def latex_name(name: str) -> str:
    """LaTeX for a state, input, parameter or quantity name (``w_wh`` -> ``\\omega_{wh}``)."""
    head, _, rest = name.partition("_")
    if head == "w" and rest:
        head = r"\omega"
    elif head == "dtheta":
        head = r"\Delta\theta"
    elif head in _GREEK:
        head = _GREEK[head]
    elif len(head) > 1:
        head = r"\mathrm{" + head.replace("_", r"\_") + "}"
    if not rest:
        return head
    return head + r"_{\mathrm{" + rest.replace("_", ",") + "}}"


def _latex_dot(s: str) -> str:
    head, sep, sub = s.partition("_{")
    return r"\dot{" + head + "}" + (sep + sub if sep else "")


def _join(terms, printer, sep) -> str:
    """``c1*v1 + c2*v2 - ...`` keeping the term order, dropping zeros and unit coefficients."""
    out = []
    for c, v in terms:
        c = sp.sympify(c)
        if c == 0:
            continue
        neg = c.could_extract_minus_sign()
        a = -c if neg else c
        if a == 1:
            t = v
        else:
            s = printer(a)
            if isinstance(a, sp.Add):
                s = f"({s})" if sep == "*" else rf"\left({s}\right)"
            t = f"{s}{sep}{v}"
        out.append(("- " if neg else "+ ", t))
    if not out:
        return "0"
    first = ("-" if out[0][0] == "- " else "") + out[0][1]
    return " ".join([first] + [s + t for s, t in out[1:]])


class _Names:
    """Fresh quantity names that clash with no parameter, state, input or earlier quantity."""

    def __init__(self, taken):
        self.taken = set(taken)

    def fresh(self, base: str) -> str:
        base = re.sub(r"\W", "_", base)
        name, k = base, 2
        while name in self.taken:
            name, k = f"{base}{k}", k + 1
        self.taken.add(name)
        return name


def _symbol(name: str) -> sp.Symbol:
    return sp.Symbol(name, real=True)


def structured_equations(model) -> StructuredEquations:
    """The structured form of a compiled model (see the module docstring).

    Parameters
    ----------
    model : DrivelineModel

    Returns
    -------
    StructuredEquations
    """
    d = model.mass_matrix.shape[0]
    q = model.states[:d]
    th = model.states[d:]
    names = _Names(
        list(model.parameters)
        + list(model.states)
        + list(model.inputs)
        + list(model.outputs)
        + ["F_road"]
    )
    short = [s[2:] if s.startswith("w_") else s for s in q]
    E_model = model.twist_matrix if model.twist_matrix is not None else model.A[d:, :d]
    K_model = (
        model.stiffness_matrix
        if model.stiffness_matrix is not None
        else (-(model.mass_matrix * model.A[:d, d:])).applyfunc(sp.cancel)
    )
    if model.reduction is None and model.loads:
        quantities, M, D, K, G, h, E = _from_loads(model, model.port_rows, short, names)
        note = ""
    elif model.loads and model.reduction_maps:
        quantities, M, D, K, G, h, E, note = _reduced(model, short, names)
    else:
        quantities, M, D, K, G, h, E = _from_matrices(model, K_model, E_model, short, names)
        note = ""
    return StructuredEquations(
        name=model.name,
        speed_states=tuple(q),
        twist_states=tuple(th),
        inputs=model.inputs,
        outputs=model.outputs,
        parameters=tuple(model.parameters),
        quantities=quantities,
        M=M,
        D=D,
        K=K,
        G=G,
        h=h,
        E=E,
        C=model.C,
        reduction=model.reduction,
        reduction_note=note,
    )


def _from_loads(model, rows, short, names, name_entries=True):
    """Rebuild M, D, K, G, h, E from the loads with each kinematic ratio named once."""
    sym, d = model.symbols, len(short)
    ratio_defs: dict[str, sp.Expr] = {}
    ratio_of: dict[tuple[str, int], sp.Expr] = {}

    def n(var, j):
        entry = rows[var][j]
        if entry.is_Number:
            return entry
        if (var, j) not in ratio_of:
            name = names.fresh("n_" + var + ("" if d == 1 else "_" + short[j]))
            ratio_defs[name] = entry
            ratio_of[(var, j)] = _symbol(name)
        return ratio_of[(var, j)]

    def N(var):
        return sp.Matrix([[n(var, j) for j in range(d)]])

    springs = [ld for ld in model.loads if ld.kind == "spring"]
    M, D = sp.zeros(d, d), sp.zeros(d, d)
    K, E = sp.zeros(d, len(springs)), sp.zeros(len(springs), d)
    G_cols, h = [], sp.zeros(d, 1)
    for ld in model.loads:
        if ld.kind == "inertia":
            M += sym[ld.param] * (N(ld.var).T * N(ld.var))
        elif ld.kind == "mass":
            M += sym[ld.param] * sym[ld.param2] ** 2 * (N(ld.var).T * N(ld.var))
        elif ld.kind == "friction":
            D += sym[ld.param] * (N(ld.var).T * N(ld.var))
        elif ld.kind == "torque":
            G_cols.append(N(ld.var).T)
        elif ld.kind == "road":
            h += -sym[ld.param] * N(ld.var).T
    for j, ld in enumerate(springs):
        e = N(ld.var) - N(ld.var2)
        E[j, :] = e
        K[:, j] = sym[ld.param] * e.T
        if ld.param2 is not None:
            D += sym[ld.param2] * (e.T * e)
    G = sp.Matrix.hstack(*G_cols) if G_cols else sp.zeros(d, 0)
    quantities = _factor_ratios(ratio_defs, names)
    for X, letter in ((M, "J"), (D, "b")):
        _name_entries(X, letter, short, names, quantities)
    return quantities, M, D, K, G, h, E


def _reduced(model, short, names):
    """A reduced model as ``P (full form) V``: the full structure, then the two maps named."""
    maps = model.reduction_maps
    full_q = maps["speed_states"]
    full_short = [s[2:] if s.startswith("w_") else s for s in full_q]
    quantities, M, D, K, G, h, E = _from_loads(model, maps["rows"], full_short, names)
    P, V = maps["P"].copy(), maps["V"].copy()
    kept = [full_q.index(s) for s in model.states[: len(short)]]
    gone = [k for k in range(len(full_q)) if k not in kept]
    for i in range(V.shape[0]):  # V: q_full = V q (the constraint on the dropped state)
        for j in range(V.shape[1]):
            if not V[i, j].is_Number:
                name = names.fresh(f"v_{full_short[i]}_{short[j]}")
                quantities[name], V[i, j] = V[i, j], _symbol(name)
    # P keeps every full row but the reacting one (jr) and adds a multiple of it to each
    jr = next(
        c
        for c in range(P.shape[1])
        if P[:, [k for k in range(P.shape[1]) if k != c]] == sp.eye(P.shape[0])
    )
    own = [k for k in range(P.shape[1]) if k != jr]
    dropped = [c for c, u in enumerate(maps["inputs"]) if u not in model.inputs]
    full = _substitution(quantities)
    for i in range(P.shape[0]):
        if not P[i, jr].is_Number:
            # written in the named ratios when it is -G[k, reaction] / G[jr, reaction]
            named = [-G[own[i], c] / G[jr, c] for c in dropped if G[jr, c] != 0]
            expr = next((e for e in named if sp.cancel(e.xreplace(full) - P[i, jr]) == 0), P[i, jr])
            name = names.fresh(f"p_{full_short[own[i]]}_{full_short[jr]}")
            quantities[name], P[i, jr] = expr, _symbol(name)
    keep_u = [maps["inputs"].index(u) for u in model.inputs]
    dropped_u = [u for u in maps["inputs"] if u not in model.inputs]
    Mr, Dr = (P * M * V).applyfunc(sp.expand), (P * D * V).applyfunc(sp.expand)
    for X, letter in ((Mr, "J_red"), (Dr, "b_red")):
        _name_entries(X, letter, short, names, quantities, diag=letter + "_{}", symmetric=False)
    Gr = (P * G[:, keep_u]) if keep_u else sp.zeros(len(short), 0)
    note = (
        f"reduction '{model.reduction}': [{', '.join(full_q)}] = V q "
        f"({', '.join(full_q[k] for k in gone)} follows; v_ entries), the full rows "
        f"combined by P (p_ entries) to drop {', '.join(dropped_u) or 'no input'}:\n"
        "  M = P M_full V, D = P D_full V, K = P K_full, G = P G_full, h = P h_full, "
        "E = E_full V  (J_eq, b_eq: the full model's)"
    )
    return (
        quantities,
        Mr,
        Dr,
        (P * K).applyfunc(sp.expand),
        Gr.applyfunc(sp.expand),
        (P * h).applyfunc(sp.expand),
        (E * V).applyfunc(sp.expand),
        note,
    )


def _factor_ratios(ratio_defs, names) -> dict[str, sp.Expr]:
    """Common factors of the ratios (``sympy.cse``), named after the ratio they equal if any."""
    keys = list(ratio_defs)
    reps, reduced = sp.cse([ratio_defs[k] for k in keys], symbols=sp.numbered_symbols("_cse"))
    out: dict[str, sp.Expr] = {}
    rename: dict[sp.Symbol, sp.Symbol] = {}
    claimed = {}
    # a ratio that *is* a common factor gives it its name
    for k, r in zip(keys, reduced, strict=True):
        if isinstance(r, sp.Symbol) and r.name.startswith("_cse") and r not in claimed:
            claimed[r] = k
    for x, expr in reps:
        name = claimed.get(x) or names.fresh("n_common")
        rename[x] = _symbol(name)
        out[name] = expr.xreplace(rename)
    for k, r in zip(keys, reduced, strict=True):
        if k not in out:
            out[k] = r.xreplace(rename)
    return out


def _substitution(quantities) -> dict[sp.Symbol, sp.Expr]:
    """Quantity symbol -> its definition in parameters only."""
    full: dict[sp.Symbol, sp.Expr] = {}
    for name, expr in quantities.items():
        full[_symbol(name)] = expr.xreplace(full)
    return full


def _name_entries(X, letter, short, names, quantities, diag=None, symmetric=True) -> None:
    """Name every compound entry of ``X``: ``J_eq_<s>`` on the diagonal, ``J_<a>_<b>`` off it
    (``diag`` overrides the diagonal pattern). A symmetric ``X`` names each pair once; a reduced
    model's matrices are no longer symmetric (``symmetric=False``)."""
    d = X.shape[0]
    for i in range(d):
        for j in range(i if symmetric else 0, d):
            e = X[i, j]
            if e.is_Number or isinstance(e, sp.Symbol):
                continue
            base = (
                (diag or f"{letter}_eq_{{}}").format(short[i])
                if i == j
                else f"{letter}_{short[i]}_{short[j]}"
            )
            name = names.fresh(base)
            quantities[name] = e
            X[i, j] = _symbol(name)
            if symmetric and i != j:
                X[j, i] = X[i, j]


def _from_matrices(model, K, E, short, names):
    """Reduced models: name the entries of the stored matrices and pull out their cse."""
    M, D = model.mass_matrix.copy(), model.damping_matrix.copy()
    G, h = model.input_matrix.copy(), model.road_vector.copy()
    K, E = K.copy(), E.copy()
    mats = [M, D, K, G, h, E]
    flat = [e for X in mats for e in X]
    reps, reduced = sp.cse(flat, symbols=sp.numbered_symbols("_cse"))
    quantities: dict[str, sp.Expr] = {}
    rename: dict[sp.Symbol, sp.Symbol] = {}
    for x, expr in reps:
        name = names.fresh(f"s{len(quantities) + 1}")
        rename[x] = _symbol(name)
        quantities[name] = expr.xreplace(rename)
    k = 0
    for X in mats:
        for i in range(X.shape[0]):
            for j in range(X.shape[1]):
                X[i, j] = reduced[k].xreplace(rename)
                k += 1
    for X, letter in ((M, "J"), (D, "b")):
        _name_entries(X, letter, short, names, quantities, symmetric=False)
    return quantities, M, D, K, G, h, E
