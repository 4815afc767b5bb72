"""Controllability and observability of compiled driveline models (thesis Eq. 4.31-4.36).

Three verdicts, all built from the small structured matrices of the derivation
(``M q' = -D q - K theta + G u + h l``, ``theta' = E q``, ``y = C x``), never from the expanded A:

* **numeric** (:func:`analyse`, the default): the model in *energy coordinates*
  ``z = [L^T q; sqrt(k) theta]`` (``M = L L^T``), where the conservative part of ``A`` is
  skew-symmetric, time-scaled by ``||A_z||_2``, inputs and outputs normalised; then an orthogonal
  staircase (controllability Hessenberg) reduction with the relative tolerance ``rtol``, and a PBH
  test at each eigenvalue of the controllable (observable) part for the margin. The *margin* is
  the smallest singular value the verdict relies on (relative to the scaled problem): a
  perturbation of that relative size would lose a direction. A margin below ``weak`` flags the
  verdict *weak* and names the direction that hangs on the small coupling.
* **exact** (:func:`analyse_exact`): every float parameter converted exactly to a rational,
  ``A, B, C`` assembled in rational arithmetic, exact controllable/observable subspaces (Krylov
  iteration with exact reduced row echelon bases) and exact null spaces for the lost directions.
* **generic** (:func:`analyse_symbolic`): the exact verdict at random rational parameter points;
  the generic rank is the maximum (Schwartz-Zippel: a deficiency holding for all parameters holds
  at every point, a spurious drop at a random point has probability ~0).

Directions are named in the state names, which are block speeds (``w_<block>``) and twists
(``dtheta_<shaft>``); the blocks rigidly attached to each speed state are listed too. Lost
controllability directions are functionals of the state (combinations no input can move), lost
observability directions are state directions (motions no output sees).
"""

from __future__ import annotations

import random
import weakref
from dataclasses import asdict, dataclass, field
from fractions import Fraction

import numpy as np
import sympy as sp

from drivelines.errors import ParameterError
from drivelines.model.driveline_model import DrivelineModel

#: Default relative rank tolerance of the numeric verdict (scaled problem, norm 1).
RTOL = 1e-10
#: Margins below this flag a verdict as weak (it hangs on a small coupling).
WEAK = 1e-4


def controllability_matrix(A, B):
    """``[B, AB, ..., A^(n-1) B]`` for SymPy or numpy matrices."""
    if isinstance(A, sp.MatrixBase):
        blocks, AkB = [], sp.Matrix(B)
        for _ in range(A.shape[0]):
            blocks.append(AkB)
            AkB = A * AkB
        return sp.Matrix.hstack(*blocks) if blocks else sp.zeros(0, 0)
    A, B = np.asarray(A, float), np.asarray(B, float)
    blocks, AkB = [], B
    for _ in range(A.shape[0]):
        blocks.append(AkB)
        AkB = A @ AkB
    return np.hstack(blocks) if blocks else np.zeros((0, 0))


def observability_matrix(A, C):
    """``[C; CA; ...; C A^(n-1)]`` for SymPy or numpy matrices."""
    if isinstance(A, sp.MatrixBase):
        return controllability_matrix(A.T, C.T).T
    return controllability_matrix(np.asarray(A, float).T, np.asarray(C, float).T).T


@dataclass
class Verdict:
    """Controllability and observability of one model.

    Attributes
    ----------
    controllable, observable : bool
    controllability_rank, observability_rank, order : int
    uncontrollable, unobservable : list of str
        The lost directions as combinations of state names, e.g. ``"w_ice"``.
    method : str
        How the verdict was reached (numeric with its tolerance, exact, or generic).
    groups : dict
        Speed state -> the blocks rigidly attached to it.
    controllability_margin, observability_margin : float or None
        Numeric verdict only: the smallest singular value the retained rank relies on, relative
        to the scaled problem (1 = as strong as the fastest dynamics); 0 when nothing is retained.
    controllability_residual, observability_residual : float or None
        Numeric verdict only: the largest singular value treated as zero (0 if none).
    weakly_controllable, weakly_observable : bool
        The margin is below the weak threshold: the verdict hangs on a small coupling.
    weak_uncontrollable, weak_unobservable : list of str
        The directions that would be lost without that small coupling.
    weak_controllability_reason, weak_observability_reason : str
        Why the verdict is weak: ``"carried only by friction/damping (b_x=0.002)"`` (the rank
        drops with all frictions and dampings zero; the parameters that alone restore it are
        named) or ``"margin 3e-06 < 0.0001"``.
    """

    controllable: bool
    observable: bool
    controllability_rank: int
    observability_rank: int
    order: int
    uncontrollable: list[str] = field(default_factory=list)
    unobservable: list[str] = field(default_factory=list)
    method: str = ""
    groups: dict[str, list[str]] = field(default_factory=dict)
    controllability_margin: float | None = None
    observability_margin: float | None = None
    controllability_residual: float | None = None
    observability_residual: float | None = None
    weakly_controllable: bool = False
    weakly_observable: bool = False
    weak_uncontrollable: list[str] = field(default_factory=list)
    weak_unobservable: list[str] = field(default_factory=list)
    weak_controllability_reason: str = ""
    weak_observability_reason: str = ""

    def to_dict(self) -> dict:
        return asdict(self)

    def summary(self) -> str:
        """One readable paragraph: the verdict, its margin and the lost directions."""
        def part(word, ok, rank, lost, margin, residual, weak, weak_lost, reason):
            text = f"{word}: {'yes' if ok else 'NO'} (rank {rank} of {self.order})"
            if margin is not None:
                text += f"; margin {margin:.2g}"
                if not ok and residual is not None:
                    text += f", residual {residual:.2g}"
            if lost:
                text += "; lost directions: " + ", ".join(self._describe(d) for d in lost)
            if weak:
                text += (f"\n  weakly {word}: {reason or 'hangs on a small coupling'}; "
                         "without it would lose: "
                         + (", ".join(self._describe(d) for d in weak_lost) or "a mode"))
            return text
        return (part("controllable", self.controllable, self.controllability_rank,
                     self.uncontrollable, self.controllability_margin,
                     self.controllability_residual, self.weakly_controllable,
                     self.weak_uncontrollable, self.weak_controllability_reason) + "\n"
                + part("observable", self.observable, self.observability_rank,
                       self.unobservable, self.observability_margin,
                       self.observability_residual, self.weakly_observable,
                       self.weak_unobservable, self.weak_observability_reason)
                + f"\n[{self.method}]")

    def _describe(self, direction: str) -> str:
        blocks = self.groups.get(direction)
        return f"{direction} (blocks {', '.join(blocks)})" if blocks else direction


def _direction_text(vec, names) -> str:
    vec = np.asarray(vec, float)
    big = np.abs(vec)
    k = int(np.flatnonzero(big >= big.max() * (1 - 1e-6))[0])   # ties: the first state wins
    vec = vec / vec[k]
    terms = [(names[j], vec[j]) for j in range(len(vec)) if abs(vec[j]) > 1e-6]
    if len(terms) == 1:
        return terms[0][0]
    out = []
    for name, c in terms:
        coef = "" if np.isclose(c, 1) else ("-" if np.isclose(c, -1) else f"{c:.4g}*")
        out.append(f"{coef}{name}")
    return " + ".join(out).replace("+ -", "- ")


def _groups(model: DrivelineModel) -> dict[str, list[str]]:
    return {s: list(g) for s, g in model.groups.items()}


# ---------------------------------------------------------------------------------------------
# the structured matrices M, D, K, E, G, C
# ---------------------------------------------------------------------------------------------

_CACHE: dict[int, dict] = {}


def _cache(model: DrivelineModel) -> dict:
    """Per-model cache (models are frozen and unhashable; entries die with the model)."""
    key = id(model)
    if key not in _CACHE:
        _CACHE[key] = {}
        weakref.finalize(model, _CACHE.pop, key, None)
    return _CACHE[key]


def _structure(model: DrivelineModel) -> tuple[sp.Matrix, ...]:
    """``(M, D, K, E, G, C)`` symbolic; K and E from the model, else recovered from A."""
    c = _cache(model)
    if "structure" not in c:
        d = model.mass_matrix.shape[0]
        n = len(model.states)
        M = model.mass_matrix
        if model.twist_matrix is not None and model.stiffness_matrix is not None:
            K, E = model.stiffness_matrix, model.twist_matrix
        else:   # models built without them: K = -M A_qtheta (slow for large models)
            E = model.A[d:, :d]
            K = (-(M * model.A[:d, d:])).applyfunc(sp.cancel) if n > d else sp.zeros(d, 0)
        c["structure"] = (M, model.damping_matrix, K, E, model.input_matrix, model.C)
    return c["structure"]


def _numeric_structure(model: DrivelineModel, values: dict[str, float]):
    c = _cache(model)
    mats = _structure(model)
    if "lambdified" not in c:
        c["lambdified"] = sp.lambdify(list(model.symbols.values()), list(mats),
                                      modules="numpy")  # small entries: cse costs more
    arrays = c["lambdified"](*values.values())
    return tuple(np.array(a, dtype=float).reshape(m.shape)
                 for a, m in zip(arrays, mats, strict=True))


def _dissipative_parameters(model: DrivelineModel) -> list[str]:
    """Parameters that enter only the damping matrix (frictions ``b_*``, dampings ``c_*``)."""
    c = _cache(model)
    if "dissipative" not in c:
        M, D, K, E, G, C = _structure(model)
        other = set().union(*(X.free_symbols for X in (M, K, E, G, C)))
        names = {v: k for k, v in model.symbols.items()}
        c["dissipative"] = sorted(names[s] for s in D.free_symbols - other
                                  if s in names and names[s].startswith(("b", "c_")))
    return c["dissipative"]


@dataclass
class _Scaled:
    """The model in scaled energy coordinates (see :func:`_energy_coordinates`)."""

    A: np.ndarray          # time-scaled A_z
    A0: np.ndarray         # the same without damping (all frictions and dampings zero)
    B: np.ndarray
    C: np.ndarray
    f_to_x: np.ndarray     # functional f_z -> f_x = T^-T f_z
    v_to_x: np.ndarray     # vector v_z -> v_x = T v_z
    Linv: np.ndarray       # L^-1 with M = L L^T
    rho: float             # the time scale: A_z was divided by it

    def with_damping(self, D: np.ndarray) -> np.ndarray:
        """The scaled ``A_z`` for another damping matrix ``D`` (same scaling)."""
        d = D.shape[0]
        A = self.A0.copy()
        A[:d, :d] = -(self.Linv @ D @ self.Linv.T) / self.rho
        return A


def _energy_coordinates(model: DrivelineModel, values: dict[str, float]) -> _Scaled:
    """The scaled model in energy coordinates ``z = T^-1 x``.

    ``T = blockdiag(L^-T, diag(1/sqrt(k)))`` with ``M = L L^T``: ``|z|^2 / 2`` is the stored
    energy, the conservative part of ``A_z`` is skew-symmetric and the damping part symmetric.
    ``A_z`` is divided by its 2-norm, ``B_z`` and ``C_z`` have unit columns/rows and norm 1.
    """
    M, D, K, E, G, C = _numeric_structure(model, values)
    d, nf = M.shape[0], E.shape[0]
    try:
        L = np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        raise ParameterError(f"model '{model.name}': these parameters leave a degree of "
                             "freedom without inertia (the reduced inertia matrix is "
                             "singular); give its blocks an inertia J > 0") from None
    Linv = np.linalg.solve(L, np.eye(d))
    # spring constants from the columns k_j E_j^T of K
    k = np.array([K[:, j] @ E[j] / (E[j] @ E[j]) if E[j].any() else 1.0 for j in range(nf)])
    if np.any(~np.isfinite(k)) or np.any(k <= 0):
        raise ParameterError(f"model '{model.name}': a flexible shaft has no stiffness > 0")
    sk = np.sqrt(k)
    S = sk[:, None] * (E @ Linv.T)
    n = d + nf
    A0 = np.zeros((n, n))
    A0[:d, d:] = -S.T
    A0[d:, :d] = S
    A = A0.copy()
    A[:d, :d] = -(Linv @ D @ Linv.T)
    rho = _norm2(A) or 1.0
    A, A0 = A / rho, A0 / rho
    Bz = np.zeros((n, G.shape[1]))
    Bz[:d] = Linv @ G
    Cz = np.hstack([C[:, :d] @ Linv.T, C[:, d:] / sk]) if nf else C @ Linv.T
    T = np.zeros((n, n))
    T[:d, :d] = Linv.T
    T[d:, d:] = np.diag(1 / sk)
    Tinv_T = np.zeros((n, n))
    Tinv_T[:d, :d] = L
    Tinv_T[d:, d:] = np.diag(sk)
    return _Scaled(A, A0, _normalise(Bz, axis=0), _normalise(Cz, axis=1), Tinv_T, T, Linv,
                   rho)


def _norm2(X: np.ndarray) -> float:
    return float(np.linalg.svd(X, compute_uv=False)[0]) if X.size else 0.0


def _normalise(X: np.ndarray, axis: int) -> np.ndarray:
    """Unit rows/columns, then unit 2-norm: ranks unchanged, singular values relative."""
    norms = np.sqrt((X * X).sum(axis=axis, keepdims=True))
    X = X / np.where(norms > 0, norms, 1.0)
    total = _norm2(X)
    return X / total if total > 0 else X


# ---------------------------------------------------------------------------------------------
# numeric: staircase + PBH
# ---------------------------------------------------------------------------------------------

def _staircase(A: np.ndarray, B: np.ndarray, tol: float):
    """Orthogonal controllability staircase of ``(A, B)``.

    Returns ``(r, Q, accepted, rejected)``: the first ``r`` columns of the orthogonal ``Q`` span
    the controllable subspace, ``accepted`` the smallest singular value kept at each step,
    ``rejected`` the largest one treated as zero (0 if none).
    """
    n = A.shape[0]
    A = A.copy()
    Q = np.eye(n)
    r, accepted, rejected = 0, [], 0.0
    Z = B
    while r < n and Z.shape[1]:
        U, s, _ = np.linalg.svd(Z[r:], full_matrices=True)
        k = int(np.sum(s > tol))
        if k < len(s):
            rejected = max(rejected, float(s[k]))
        if k == 0:
            break
        accepted.append(float(s[k - 1]))
        P = np.eye(n)
        P[r:, r:] = U
        A = P.T @ A @ P
        Q = Q @ P
        Z = A[:, r:r + k]
        r += k
    return r, Q, accepted, rejected


def _pbh_margin(A: np.ndarray, B: np.ndarray):
    """``min over eigenvalues lambda of A of sigma_min([A - lambda I, B])`` and its left
    singular vector (a near-uncontrollable functional), or ``(inf, None)`` for empty ``A``."""
    r = A.shape[0]
    if r == 0:
        return np.inf, None
    best, vec = np.inf, None
    for lam in np.linalg.eigvals(A):
        W = np.hstack([A - lam * np.eye(r), B.astype(complex)])
        U, s, _ = np.linalg.svd(W)
        if s[-1] < best:
            best, vec = float(s[-1]), U[:, -1]
    return best, vec


@dataclass
class _Part:
    """One side (controllability, or observability via the dual) of the numeric verdict."""

    rank: int
    lost: list            # lost vectors (scaled coordinates)
    margin: float
    residual: float
    weak_lost: list       # vectors lost without the weak coupling
    weak_reason: str      # "" when not weak; "damping" or "margin"


def _extra_lost(Q_w, r_w, Q, r) -> list:
    """Columns of ``Q_w[:, r_w:]`` not already in ``Q[:, r:]`` (orthonormal basis)."""
    extra = Q_w[:, r_w:]
    if r < Q.shape[1]:
        extra = extra - Q[:, r:] @ (Q[:, r:].T @ extra)
    u, s, _ = np.linalg.svd(extra, full_matrices=False)
    return [u[:, j] for j in range(int(np.sum(s > 0.5)))]


def _numeric_part(A, A0, B, rtol, weak) -> _Part:
    n = A.shape[0]
    r, Q, accepted, rejected = _staircase(A, B, rtol)
    lost = [Q[:, j] for j in range(r, n)]
    Qc = Q[:, :r]
    pbh, pbh_vec = _pbh_margin(Qc.T @ A @ Qc, Qc.T @ B)
    margin = min([*accepted, pbh]) if r else 0.0
    weak_lost, reason = [], ""
    r0, Q0, _, _ = _staircase(A0, B, rtol)
    if r0 < r:      # the rank needs friction or damping: a small, dissipative coupling
        weak_lost, reason = _extra_lost(Q0, r0, Q, r), "damping"
    elif r and margin < weak:
        reason = "margin"
        r_w, Q_w, _, _ = _staircase(A, B, weak)
        if r_w < r:
            weak_lost = _extra_lost(Q_w, r_w, Q, r)
        elif pbh_vec is not None:
            f = Qc @ pbh_vec
            weak_lost = [f.real if np.linalg.norm(f.real) >= np.linalg.norm(f.imag) else f.imag]
    return _Part(r, lost, float(margin), float(rejected), weak_lost, reason)


def _canonical(vectors, names, rel: float = 1e-8) -> list[str]:
    """Name a subspace by its reduced row echelon basis (pivots in state order)."""
    if not vectors:
        return []
    V = np.array([np.asarray(v, float) for v in vectors])
    V = V / np.abs(V).max(axis=1, keepdims=True)
    rows, col = [], 0
    R = V.copy()
    for row in range(R.shape[0]):
        while col < R.shape[1]:
            piv = row + int(np.argmax(np.abs(R[row:, col])))
            if abs(R[piv, col]) > rel:
                break
            col += 1
        if col == R.shape[1]:
            break
        R[[row, piv]] = R[[piv, row]]
        R[row] /= R[row, col]
        for other in range(R.shape[0]):
            if other != row:
                R[other] -= R[other, col] * R[row]
        rows.append(row)
        col += 1
    R[np.abs(R) < rel] = 0.0
    return [_direction_text(R[k], names) for k in rows]


def analyse(model: DrivelineModel, params=None, *, rtol: float = RTOL,
            weak: float = WEAK) -> Verdict:
    """Numeric controllability and observability verdict at a parameter set.

    The model is taken to energy coordinates and time-scaled (see the module docstring), then
    reduced to controllability/observability staircase form by orthogonal transformations.

    Parameters
    ----------
    model : DrivelineModel
    params : mapping, optional
        Parameter overrides (SI units).
    rtol : float
        Rank tolerance: a singular value below ``rtol`` of the scaled problem (norm 1) counts as
        zero.
    weak : float
        Margin below which a verdict is flagged weak (it hangs on a small coupling).

    Returns
    -------
    Verdict
        With margins, residuals and the weak flags.
    """
    if not 0 < rtol < weak < 1:
        raise ParameterError(f"analyse: need 0 < rtol < weak < 1, got rtol={rtol:g}, "
                             f"weak={weak:g}")
    values = model.resolve_parameters(params)
    z = _energy_coordinates(model, values)
    names = model.states
    n = len(names)
    ctrl = _numeric_part(z.A, z.A0, z.B, rtol, weak)
    obs = _numeric_part(z.A.T, z.A0.T, z.C.T, rtol, weak)
    reasons = [_weak_reason(model, values, z, part, weak, side, rtol)
               for part, side in ((ctrl, "c"), (obs, "o"))]
    return Verdict(
        ctrl.rank == n, obs.rank == n, ctrl.rank, obs.rank, n,
        _canonical([z.f_to_x @ v for v in ctrl.lost], names),
        _canonical([z.v_to_x @ v for v in obs.lost], names),
        f"numeric (energy coordinates, staircase + PBH, rtol={rtol:g}, weak<{weak:g})",
        _groups(model),
        controllability_margin=ctrl.margin, observability_margin=obs.margin,
        controllability_residual=ctrl.residual, observability_residual=obs.residual,
        weakly_controllable=bool(ctrl.weak_reason), weakly_observable=bool(obs.weak_reason),
        weak_uncontrollable=_canonical([z.f_to_x @ v for v in ctrl.weak_lost], names),
        weak_unobservable=_canonical([z.v_to_x @ v for v in obs.weak_lost], names),
        weak_controllability_reason=reasons[0], weak_observability_reason=reasons[1])


def _weak_reason(model, values, z: _Scaled, part: _Part, weak: float, side: str,
                 rtol: float) -> str:
    """Readable cause of a weak verdict; for damping, the parameters that alone carry it."""
    if part.weak_reason == "margin":
        return f"margin {part.margin:.2g} < {weak:g}"
    if part.weak_reason != "damping":
        return ""
    diss = _dissipative_parameters(model)
    c = _cache(model)
    if "damping" not in c:
        c["damping"] = sp.lambdify(list(model.symbols.values()), _structure(model)[1],
                                   modules="numpy")
    carriers = []
    for name in diss:
        if not values[name]:
            continue
        only = [0.0 if k in diss and k != name else v for k, v in values.items()]
        A = z.with_damping(np.array(c["damping"](*only), dtype=float))
        A, B = (A, z.B) if side == "c" else (A.T, z.C.T)
        if _staircase(A, B, rtol)[0] == part.rank:
            carriers.append(f"{name}={values[name]:g}")
    return ("carried only by friction/damping"
            + (f" ({', '.join(carriers)})" if carriers else ""))


# ---------------------------------------------------------------------------------------------
# exact: rational arithmetic at a point
# ---------------------------------------------------------------------------------------------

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
    return [[_evaluate(M[i, j], point, memo) for j in range(M.shape[1])]
            for i in range(M.shape[0])]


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
        raise ParameterError(f"model '{model.name}': these parameters leave a degree of "
                             "freedom without inertia (the reduced inertia matrix is "
                             "singular); give its blocks an inertia J > 0") from None
    n = d + nf
    zero = Fraction(0)
    A = [[-v for v in sol[i][:d + nf]] for i in range(d)] + [Ex[j] + [zero] * nf
                                                             for j in range(nf)]
    B = [sol[i][d + nf:] for i in range(d)] + [[zero] * m for _ in range(nf)]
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
                w = [sum((v[i] * A[i][j] for i in range(n) if v[i]), Fraction(0))
                     for j in range(n)]
            else:
                w = [sum((A[i][j] * v[j] for j in range(n) if v[j]), Fraction(0))
                     for i in range(n)]
            if space.add(w):
                nxt.append(w)
        frontier = nxt
    return space


def _exact_verdict(model: DrivelineModel, values: dict[str, Fraction], method: str) -> Verdict:
    A, B, C = _exact_abc(model, values)
    n = len(A)
    names = model.states
    reach = _krylov(A, [[B[i][j] for i in range(n)] for j in range(len(B[0]) if B else 0)],
                    left=False)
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
    return {"controllable": verdict.controllable, "observable": verdict.observable,
            "ranks": {"controllability": verdict.controllability_rank,
                      "observability": verdict.observability_rank, "order": verdict.order},
            "uncontrollable": list(verdict.uncontrollable),
            "unobservable": list(verdict.unobservable)}


def exact_text(summary: dict) -> str:
    """Two readable lines of an :func:`exact_summary`."""
    ranks, n = summary["ranks"], summary["ranks"]["order"]
    lines = []
    for word, key, lost in (("controllable", "controllability", "uncontrollable"),
                            ("observable", "observability", "unobservable")):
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
            best.controllability_rank, best.uncontrollable = v.controllability_rank, \
                v.uncontrollable
        if v.observability_rank > best.observability_rank:
            best.observability_rank, best.unobservable = v.observability_rank, v.unobservable
    assert best is not None   # points >= 1 was checked above
    try:
        here = _exact_verdict(model, {k: _fraction(v) for k, v in model.parameters.items()},
                              method)
    except ParameterError:     # defaults without inertia somewhere: keep the random points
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


__all__ = [
    "RTOL",
    "WEAK",
    "controllability_matrix",
    "observability_matrix",
    "Verdict",
    "analyse",
    "analyse_exact",
    "exact_summary",
    "exact_text",
    "analyse_symbolic",
    "symbolic_kalman",
]
