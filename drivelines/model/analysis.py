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
* **exact** (:func:`analyse_exact`) and **generic** (:func:`analyse_symbolic`): rational
  arithmetic at the parameter point, or at random rational points for the generic rank; see
  :mod:`drivelines.model.analysis_exact` (their names are importable from here too).

Directions are named in the state names, which are block speeds (``w_<block>``) and twists
(``dtheta_<shaft>``); the blocks rigidly attached to each speed state are listed too. Lost
controllability directions are functionals of the state (combinations no input can move), lost
observability directions are state directions (motions no output sees).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from drivelines.errors import ParameterError
from drivelines.model.analysis_exact import (
    analyse_exact,
    analyse_symbolic,
    exact_summary,
    exact_text,
    symbolic_kalman,
)
from drivelines.model.driveline_model import DrivelineModel
from drivelines.model.verdict import (
    Verdict,
    _cache,
    _direction_text,
    _groups,
    _structure,
    controllability_matrix,
    observability_matrix,
)

#: Default relative rank tolerance of the numeric verdict (scaled problem, norm 1).
RTOL = 1e-10
#: Margins below this flag a verdict as weak (it hangs on a small coupling).
WEAK = 1e-4


def _numeric_structure(model: DrivelineModel, values: dict[str, float]):
    c = _cache(model)
    mats = _structure(model)
    if "lambdified" not in c:
        c["lambdified"] = sp.lambdify(
            list(model.symbols.values()), list(mats), modules="numpy"
        )  # small entries: cse costs more
    arrays = c["lambdified"](*values.values())
    return tuple(
        np.array(a, dtype=float).reshape(m.shape) for a, m in zip(arrays, mats, strict=True)
    )


def _dissipative_parameters(model: DrivelineModel) -> list[str]:
    """Parameters that enter only the damping matrix (frictions ``b_*``, dampings ``c_*``)."""
    c = _cache(model)
    if "dissipative" not in c:
        M, D, K, E, G, C = _structure(model)
        other = set().union(*(X.free_symbols for X in (M, K, E, G, C)))
        names = {v: k for k, v in model.symbols.items()}
        c["dissipative"] = sorted(
            names[s]
            for s in D.free_symbols - other
            if s in names and names[s].startswith(("b", "c_"))
        )
    return c["dissipative"]


@dataclass
class _Scaled:
    """The model in scaled energy coordinates (see :func:`_energy_coordinates`)."""

    A: np.ndarray  # time-scaled A_z
    A0: np.ndarray  # the same without damping (all frictions and dampings zero)
    B: np.ndarray
    C: np.ndarray
    f_to_x: np.ndarray  # functional f_z -> f_x = T^-T f_z
    v_to_x: np.ndarray  # vector v_z -> v_x = T v_z
    Linv: np.ndarray  # L^-1 with M = L L^T
    rho: float  # the time scale: A_z was divided by it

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
        raise ParameterError(
            f"model '{model.name}': these parameters leave a degree of "
            "freedom without inertia (the reduced inertia matrix is "
            "singular); give its blocks an inertia J > 0"
        ) from None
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
    return _Scaled(A, A0, _normalise(Bz, axis=0), _normalise(Cz, axis=1), Tinv_T, T, Linv, rho)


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
        Z = A[:, r : r + k]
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
    lost: list  # lost vectors (scaled coordinates)
    margin: float
    residual: float
    weak_lost: list  # vectors lost without the weak coupling
    weak_reason: str  # "" when not weak; "damping" or "margin"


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
    if r0 < r:  # the rank needs friction or damping: a small, dissipative coupling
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


def analyse(
    model: DrivelineModel, params=None, *, rtol: float = RTOL, weak: float = WEAK
) -> Verdict:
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
        raise ParameterError(f"analyse: need 0 < rtol < weak < 1, got rtol={rtol:g}, weak={weak:g}")
    values = model.resolve_parameters(params)
    z = _energy_coordinates(model, values)
    names = model.states
    n = len(names)
    ctrl = _numeric_part(z.A, z.A0, z.B, rtol, weak)
    obs = _numeric_part(z.A.T, z.A0.T, z.C.T, rtol, weak)
    reasons = [
        _weak_reason(model, values, z, part, weak, side, rtol)
        for part, side in ((ctrl, "c"), (obs, "o"))
    ]
    return Verdict(
        ctrl.rank == n,
        obs.rank == n,
        ctrl.rank,
        obs.rank,
        n,
        _canonical([z.f_to_x @ v for v in ctrl.lost], names),
        _canonical([z.v_to_x @ v for v in obs.lost], names),
        f"numeric (energy coordinates, staircase + PBH, rtol={rtol:g}, weak<{weak:g})",
        _groups(model),
        controllability_margin=ctrl.margin,
        observability_margin=obs.margin,
        controllability_residual=ctrl.residual,
        observability_residual=obs.residual,
        weakly_controllable=bool(ctrl.weak_reason),
        weakly_observable=bool(obs.weak_reason),
        weak_uncontrollable=_canonical([z.f_to_x @ v for v in ctrl.weak_lost], names),
        weak_unobservable=_canonical([z.v_to_x @ v for v in obs.weak_lost], names),
        weak_controllability_reason=reasons[0],
        weak_observability_reason=reasons[1],
    )


def _weak_reason(
    model, values, z: _Scaled, part: _Part, weak: float, side: str, rtol: float
) -> str:
    """Readable cause of a weak verdict; for damping, the parameters that alone carry it."""
    if part.weak_reason == "margin":
        return f"margin {part.margin:.2g} < {weak:g}"
    if part.weak_reason != "damping":
        return ""
    diss = _dissipative_parameters(model)
    c = _cache(model)
    if "damping" not in c:
        c["damping"] = sp.lambdify(
            list(model.symbols.values()), _structure(model)[1], modules="numpy"
        )
    carriers = []
    for name in diss:
        if not values[name]:
            continue
        only = [0.0 if k in diss and k != name else v for k, v in values.items()]
        A = z.with_damping(np.array(c["damping"](*only), dtype=float))
        A, B = (A, z.B) if side == "c" else (A.T, z.C.T)
        if _staircase(A, B, rtol)[0] == part.rank:
            carriers.append(f"{name}={values[name]:g}")
    return "carried only by friction/damping" + (f" ({', '.join(carriers)})" if carriers else "")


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
