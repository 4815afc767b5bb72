"""The verdict type of the controllability/observability analyses, and what they share.

:class:`Verdict` (one model's controllability and observability, with the lost directions named
in state names), the Kalman matrices, and the structured matrices ``M, D, K, E, G, C`` of a
compiled model (cached per model) that the numeric (:mod:`drivelines.model.analysis`) and the
exact and generic verdicts (:mod:`drivelines.model.analysis_exact`) are built from.
"""

from __future__ import annotations

import weakref
from dataclasses import asdict, dataclass, field

import numpy as np
import sympy as sp

from drivelines.model.driveline_model import DrivelineModel

__all__ = ["Verdict", "controllability_matrix", "observability_matrix"]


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
                text += (
                    f"\n  weakly {word}: {reason or 'hangs on a small coupling'}; "
                    "without it would lose: "
                    + (", ".join(self._describe(d) for d in weak_lost) or "a mode")
                )
            return text

        return (
            part(
                "controllable",
                self.controllable,
                self.controllability_rank,
                self.uncontrollable,
                self.controllability_margin,
                self.controllability_residual,
                self.weakly_controllable,
                self.weak_uncontrollable,
                self.weak_controllability_reason,
            )
            + "\n"
            + part(
                "observable",
                self.observable,
                self.observability_rank,
                self.unobservable,
                self.observability_margin,
                self.observability_residual,
                self.weakly_observable,
                self.weak_unobservable,
                self.weak_observability_reason,
            )
            + f"\n[{self.method}]"
        )

    def _describe(self, direction: str) -> str:
        blocks = self.groups.get(direction)
        return f"{direction} (blocks {', '.join(blocks)})" if blocks else direction


def _direction_text(vec, names) -> str:
    vec = np.asarray(vec, float)
    big = np.abs(vec)
    k = int(np.flatnonzero(big >= big.max() * (1 - 1e-6))[0])  # ties: the first state wins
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
        else:  # models built without them: K = -M A_qtheta (slow for large models)
            E = model.A[d:, :d]
            K = (-(M * model.A[:d, d:])).applyfunc(sp.cancel) if n > d else sp.zeros(d, 0)
        c["structure"] = (M, model.damping_matrix, K, E, model.input_matrix, model.C)
    return c["structure"]
