"""Exact and generic controllability/observability verdicts (rational arithmetic).

* **exact** (:func:`analyse_exact`): every float parameter converted exactly to a rational,
  ``A, B, C`` assembled in rational arithmetic, exact controllable/observable subspaces (Krylov
  iteration with exact reduced row echelon bases) and exact null spaces for the lost directions.
* **generic** (:func:`analyse_symbolic`): the exact verdict at random rational parameter points;
  the generic rank is the maximum (Schwartz-Zippel: a deficiency holding for all parameters holds
  at every point, a spurious drop at a random point has probability ~0).

The numeric verdict is :func:`drivelines.model.analysis.analyse`; all are importable from
:mod:`drivelines.model.analysis`.
"""

from __future__ import annotations

import random
from fractions import Fraction

import sympy as sp

from drivelines.errors import ParameterError
from drivelines.model.driveline_model import DrivelineModel
from drivelines.model.verdict import (
    Verdict,
    _direction_text,
    _groups,
    _structure,
    controllability_matrix,
    observability_matrix,
)

__all__ = ["analyse_exact", "analyse_symbolic", "exact_summary", "exact_text", "symbolic_kalman"]


def _fraction(x) -> Fraction:
    """A float as the decimal it prints as (``0.04`` -> 1/25), exactly; SymPy numbers exactly.

    The shortest round-tripping decimal is the value the user wrote. Reading the binary double
    instead (``Fraction(0.04)``) adds representation errors of ~1e-17 that can break an exact
    symmetry: with ``J_mg1 + J_ring = 0.04 + 0.02`` against ``J_mg2 = 0.06`` the binary values
    differ and a decoupled planetary mode would count as observable.
    """
    if isinstance(x, sp.Rational):
        return Fraction(int(x.p), int(x.q))
    if isinstance(x, sp.Float):
        x = float(x)
    if isinstance(x, float):
        return Fraction(repr(x))
    return Fraction(x)


def _evaluate(expr: sp.Expr, point: dict, memo: dict) -> Fraction:
    """Exact value of a rational expression in the parameters at a rational point."""
    hit = memo.get(expr)
    if hit is not None:
        return hit
    if expr.is_Symbol:
        val = point[expr]
    elif expr.is_Number:
        val = _fraction(expr)
    elif expr.is_Add:
        val = sum((_evaluate(a, point, memo) for a in expr.args), Fraction(0))
    elif expr.is_Mul:
        val = Fraction(1)
        for a in expr.args:
            val *= _evaluate(a, point, memo)
    elif expr.is_Pow and expr.exp.is_Integer:
        base = _evaluate(expr.base, point, memo)
        if base == 0 and expr.exp < 0:
            raise ZeroDivisionError(str(expr))
        val = base ** int(expr.exp)
    else:
        raise ValueError(f"cannot evaluate {expr} exactly (not a rational function)")
    memo[expr] = val
    return val


def _exact_matrix(M: sp.Matrix, point: dict, memo: dict) -> list[list[Fraction]]:
    return [[_evaluate(M[i, j], point, memo) for j in range(M.shape[1])] for i in range(M.shape[0])]


def _solve(M: list[list[Fraction]], X: list[list[Fraction]]) -> list[list[Fraction]]:
    """``M^-1 X`` by exact Gauss-Jordan elimination; ZeroDivisionError when singular."""
    n = len(M)
    W = [list(M[i]) + list(X[i]) for i in range(n)]
    for c in range(n):
        piv = next((r for r in range(c, n) if W[r][c] != 0), None)
        if piv is None:
            raise ZeroDivisionError("singular mass matrix")
        W[c], W[piv] = W[piv], W[c]
        inv = 1 / W[c][c]
        W[c] = [v * inv for v in W[c]]
        for r in range(n):
            if r != c and W[r][c] != 0:
                f = W[r][c]
                W[r] = [a - f * b for a, b in zip(W[r], W[c], strict=True)]
    return [row[n:] for row in W]


def _exact_abc(model: DrivelineModel, values: dict[str, Fraction]):
    """Exact ``A, B, C`` (lists of Fractions) at a rational parameter point."""
    M, D, K, E, G, C = _structure(model)
    point = {model.symbols[k]: v for k, v in values.items()}
    memo: dict = {}
    Mx, Dx, Kx, Ex, Gx, Cx = (_exact_matrix(X, point, memo) for X in (M, D, K, E, G, C))
    d, nf, m = len(Mx), len(Ex), G.shape[1]
    try:
        sol = _solve(Mx, [Dx[i] + Kx[i] + Gx[i] for i in range(d)])
    except ZeroDivisionError:
        raise ParameterError(
            f"model '{model.name}': these parameters leave a degree of "
            "freedom without inertia (the reduced inertia matrix is "
            "singular); give its blocks an inertia J > 0"
        ) from None
    n = d + nf
    zero = Fraction(0)
    A = [[-v for v in sol[i][: d + nf]] for i in range(d)] + [
        Ex[j] + [zero] * nf for j in range(nf)
    ]
    B = [sol[i][d + nf :] for i in range(d)] + [[zero] * m for _ in range(nf)]
    assert all(len(row) == n for row in A)
    return A, B, Cx


class _Echelon:
    """A subspace of Q^n held as an exact reduced row echelon basis."""

    def __init__(self, n: int):
        self.n = n
        self.rows: list[list[Fraction]] = []
        self.pivots: list[int] = []

    def add(self, v: list[Fraction]) -> bool:
        """Add ``v``; True if it enlarged the subspace."""
        v = list(v)
        for row, p in zip(self.rows, self.pivots, strict=True):
            if v[p] != 0:
                f = v[p]
                v = [a - f * b for a, b in zip(v, row, strict=True)]
        pivot = next((j for j in range(self.n) if v[j] != 0), None)
        if pivot is None:
            return False
        p = pivot
        inv = 1 / v[p]
        v = [a * inv for a in v]
        for k, row in enumerate(self.rows):
            if row[p] != 0:
                f = row[p]
                self.rows[k] = [a - f * b for a, b in zip(row, v, strict=True)]
        self.rows.append(v)
        self.pivots.append(p)
        return True

    def complement(self) -> list[list[Fraction]]:
        """Reduced row echelon basis of ``{w : w . v = 0 for all v in the subspace}``."""
        out = _Echelon(self.n)
        for free in (j for j in range(self.n) if j not in self.pivots):
            w = [Fraction(0)] * self.n
            w[free] = Fraction(1)
            for row, p in zip(self.rows, self.pivots, strict=True):
                w[p] = -row[free]
            out.add(w)
        order = sorted(range(len(out.rows)), key=out.pivots.__getitem__)
        return [out.rows[k] for k in order]


def _krylov(A: list[list[Fraction]], start: list[list[Fraction]], left: bool) -> _Echelon:
    """Smallest subspace containing ``start`` invariant under ``v -> A v`` (or ``v -> v A``)."""
    n = len(A)
    space = _Echelon(n)
    frontier = [v for v in start if space.add(v)]
    while frontier and len(space.rows) < n:
        nxt = []
        for v in frontier:
            if left:
                w = [sum((v[i] * A[i][j] for i in range(n) if v[i]), Fraction(0)) for j in range(n)]
            else:
                w = [sum((A[i][j] * v[j] for j in range(n) if v[j]), Fraction(0)) for i in range(n)]
            if space.add(w):
                nxt.append(w)
        frontier = nxt
    return space


def _exact_verdict(model: DrivelineModel, values: dict[str, Fraction], method: str) -> Verdict:
    A, B, C = _exact_abc(model, values)
    n = len(A)
    names = model.states
    reach = _krylov(
        A, [[B[i][j] for i in range(n)] for j in range(len(B[0]) if B else 0)], left=False
    )
    seen = _krylov(A, [list(row) for row in C], left=True)
    # uncontrollable functionals: annihilate the reachable subspace; unobservable states:
    # annihilated by every row of the observability row space
    lost_c = [_direction_text([float(x) for x in w], names) for w in reach.complement()]
    lost_o = [_direction_text([float(x) for x in w], names) for w in seen.complement()]
    rc, ro = len(reach.rows), len(seen.rows)
    return Verdict(rc == n, ro == n, rc, ro, n, lost_c, lost_o, method, _groups(model))


def analyse_exact(model: DrivelineModel, params=None) -> Verdict:
    """Exact controllability and observability verdict at a parameter set.

    Every parameter value is converted exactly to the rational of its shortest decimal form
    (the value as written: ``0.002`` is 1/500), the structured matrices are evaluated in rational
    arithmetic and ``A, B, C`` assembled from them; ranks and lost directions come from exact
    controllable and observable subspaces.

    Parameters
    ----------
    model : DrivelineModel
    params : mapping, optional
        Parameter overrides (SI units).

    Returns
    -------
    Verdict
        With ``method = "exact (rational arithmetic at the parameter point)"`` and no margins.
    """
    values = {k: _fraction(v) for k, v in model.resolve_parameters(params).items()}
    return _exact_verdict(model, values, "exact (rational arithmetic at the parameter point)")


def exact_summary(verdict: Verdict) -> dict:
    """The JSON form ``{"controllable", "observable", "ranks", ...}`` of an exact verdict."""
    return {
        "controllable": verdict.controllable,
        "observable": verdict.observable,
        "ranks": {
            "controllability": verdict.controllability_rank,
            "observability": verdict.observability_rank,
            "order": verdict.order,
        },
        "uncontrollable": list(verdict.uncontrollable),
        "unobservable": list(verdict.unobservable),
    }


def exact_text(summary: dict) -> str:
    """Two readable lines of an :func:`exact_summary`."""
    ranks, n = summary["ranks"], summary["ranks"]["order"]
    lines = []
    for word, key, lost in (
        ("controllable", "controllability", "uncontrollable"),
        ("observable", "observability", "unobservable"),
    ):
        ok = summary[word]
        text = f"exact: {word}: {'yes' if ok else 'NO'} (rank {ranks[key]} of {n})"
        if summary[lost]:
            text += "; lost directions: " + ", ".join(summary[lost])
        lines.append(text)
    return "\n".join(lines)


def analyse_symbolic(model: DrivelineModel, points: int = 3, seed: int = 1) -> Verdict:
    """Generic-rank verdict: the exact verdict at ``points`` random rational parameter points.

    Returns
    -------
    Verdict
        With ``method = "symbolic (generic rank, exact)"``; the ranks are the maxima over the
        points. The lost directions are those at the model's parameter values when these reach
        the generic ranks (their coefficients then mean something to the user), else those of
        the first random point reaching them.
    """
    if points < 1:
        raise ParameterError(f"analyse_symbolic: points must be >= 1, got {points}")
    method = "symbolic (generic rank, exact)"
    rng = random.Random(seed)
    best: Verdict | None = None
    for _ in range(points):
        values = {k: Fraction(rng.randint(2, 97), rng.randint(2, 97)) for k in model.parameters}
        v = _exact_verdict(model, values, method)
        if best is None:
            best = v
            continue
        if v.controllability_rank > best.controllability_rank:
            best.controllability_rank, best.uncontrollable = (
                v.controllability_rank,
                v.uncontrollable,
            )
        if v.observability_rank > best.observability_rank:
            best.observability_rank, best.unobservable = v.observability_rank, v.unobservable
    assert best is not None  # points >= 1 was checked above
    try:
        here = _exact_verdict(model, {k: _fraction(v) for k, v in model.parameters.items()}, method)
    except ParameterError:  # defaults without inertia somewhere: keep the random points
        here = None
    if here is not None and here.controllability_rank == best.controllability_rank:
        best.uncontrollable = here.uncontrollable
    if here is not None and here.observability_rank == best.observability_rank:
        best.unobservable = here.unobservable
    best.controllable = best.controllability_rank == best.order
    best.observable = best.observability_rank == best.order
    return best


def symbolic_kalman(model: DrivelineModel) -> tuple[sp.Matrix, sp.Matrix]:
    """The symbolic controllability and observability matrices (entries simplified).

    Slow for planetary models (the entries grow quickly); verdicts do not use it.
    """
    Cm = controllability_matrix(model.A, model.B).applyfunc(sp.cancel)
    Om = observability_matrix(model.A, model.C).applyfunc(sp.cancel)
    return Cm, Om
