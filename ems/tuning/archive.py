"""The archive of every evaluated individual, the Pareto mask, and the thesis selection rule.

The archived solutions within the charge-sustaining tolerance and without SOC-window
violations are *kept*; the chosen set is the per-parameter median of the kept solutions of
all cycles together (thesis Tables 5.1 and 5.3), with the box-plot figures beside it.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from drivelines.errors import ParameterError
from ems.tuning.settings import KEPT_FROM


@dataclass
class Archive:
    """Every individual evaluated on one cycle (all generations)."""

    names: tuple
    X: np.ndarray
    fuel_g: np.ndarray
    soc_deviation_pct: np.ndarray
    engine_starts: np.ndarray
    window_violations: np.ndarray
    generation: np.ndarray

    @classmethod
    def empty(cls, names) -> Archive:
        return cls(
            tuple(names),
            np.empty((0, len(names))),
            np.empty(0),
            np.empty(0),
            np.empty(0, np.int64),
            np.empty(0, np.int64),
            np.empty(0, np.int64),
        )

    def add(self, X, res: dict, generation: int) -> None:
        X = np.atleast_2d(np.asarray(X, float))
        self.X = np.vstack([self.X, X])
        self.fuel_g = np.concatenate([self.fuel_g, res["fuel_g"]])
        self.soc_deviation_pct = np.concatenate([self.soc_deviation_pct, res["soc_deviation_pct"]])
        self.engine_starts = np.concatenate([self.engine_starts, res["engine_starts"]])
        self.window_violations = np.concatenate([self.window_violations, res["window_violations"]])
        self.generation = np.concatenate(
            [self.generation, np.full(X.shape[0], generation, np.int64)]
        )

    def __len__(self) -> int:
        return self.fuel_g.size

    @property
    def objectives(self) -> np.ndarray:
        return np.column_stack([self.fuel_g, np.abs(self.soc_deviation_pct)])

    def front(self) -> np.ndarray:
        """Boolean mask of the non-dominated individuals (fuel, |ΔSOC|), duplicates kept."""
        return pareto_mask(self.objectives)

    def as_arrays(self) -> dict:
        return {
            "names": list(self.names),
            "X": self.X,
            "fuel_g": self.fuel_g,
            "soc_deviation_pct": self.soc_deviation_pct,
            "engine_starts": self.engine_starts,
            "window_violations": self.window_violations,
            "generation": self.generation,
        }

    @classmethod
    def from_arrays(cls, d: dict) -> Archive:
        return cls(
            tuple(d["names"]),
            np.asarray(d["X"], float),
            np.asarray(d["fuel_g"], float),
            np.asarray(d["soc_deviation_pct"], float),
            np.asarray(d["engine_starts"], np.int64),
            np.asarray(d["window_violations"], np.int64),
            np.asarray(d["generation"], np.int64),
        )


def pareto_mask(F: np.ndarray) -> np.ndarray:
    """Non-dominated rows of an objective matrix (minimisation); equal rows are all kept."""
    F = np.asarray(F, float)
    n = F.shape[0]
    mask = np.ones(n, bool)
    order = np.lexsort(F.T[::-1])  # by first objective, then the second ...
    Fs = F[order]
    for start in range(0, n, 512):  # blocks keep memory at 512 x n
        block = Fs[start : start + 512]
        le = np.all(Fs[None, :, :] <= block[:, None, :], axis=2)
        lt = np.any(Fs[None, :, :] < block[:, None, :], axis=2)
        mask[order[start : start + 512]] = ~np.any(le & lt, axis=1)
    return mask


def box_statistics(values: np.ndarray) -> dict:
    """The box-plot figures of thesis Tables 5.1 / 5.3 for one parameter."""
    v = np.sort(np.asarray(values, float))
    if v.size == 0:
        return {"n": 0}
    q1, med, q3 = (float(x) for x in np.percentile(v, [25, 50, 75]))
    iqr = q3 - q1
    upper = v[v <= q3 + 1.5 * iqr]
    lower = v[v >= q1 - 1.5 * iqr]
    return {
        "n": int(v.size),
        "median": med,
        "q75": q3,
        "q25": q1,
        "upper_adjacent": float(upper.max()),
        "lower_adjacent": float(lower.min()),
        "min": float(v[0]),
        "max": float(v[-1]),
    }


@dataclass
class Selection:
    """Outcome of the selection rule over the archives of all cycles."""

    parameters: dict
    kept: dict  # cycle -> indices into the archive
    fallback: dict  # cycle -> bool
    best: dict  # cycle -> index of the lowest-fuel kept solution
    statistics: dict  # parameter -> box statistics
    notes: list


def select_parameters(
    archives: dict[str, Archive],
    soc_tol_pct: float = 0.01,
    kept_from: str = "all",
    fallback_count: int = 5,
) -> Selection:
    """Apply the thesis selection rule.

    Parameters
    ----------
    archives : dict of Archive
        One archive per tuning cycle.
    soc_tol_pct : float
        Charge-sustaining tolerance on ``|ΔSOC|`` [percentage points].
    kept_from : {"all", "front"}
        ``all`` (default): every archived solution within the tolerance; ``front``: only the
        archive's non-dominated solutions within it (closer to the thesis' filtered Pareto
        fronts, but on this model the front inside 0.01 % holds one or two points sitting at
        the edge where the SOC collapses, and their median does not sustain the charge; see
        ``docs/tuning.md``). Solutions with SOC-window violations are never kept.
    fallback_count : int
        When a cycle keeps nothing: its ``fallback_count`` front solutions closest to the
        tolerance are used instead, and a note says so.

    Returns
    -------
    Selection
    """
    if kept_from not in KEPT_FROM:
        raise ParameterError(f"kept_from must be 'front' or 'all', got {kept_from!r}")
    kept, fallback, best, notes = {}, {}, {}, []
    if not archives:
        raise ParameterError("select_parameters: no archives given")
    names: tuple = next(iter(archives.values())).names
    for cycle, ar in archives.items():
        if ar.names != names:
            raise ParameterError(
                f"archive of '{cycle}' has parameters {ar.names}, expected {names}"
            )
        if len(ar) == 0:
            raise ParameterError(f"archive of '{cycle}' is empty")
        clean = ar.window_violations == 0
        front = np.zeros(len(ar), bool)  # the front of the clean solutions
        if clean.any():
            front[np.flatnonzero(clean)[pareto_mask(ar.objectives[clean])]] = True
        pool = front if kept_from == "front" else clean
        within = np.abs(ar.soc_deviation_pct) <= soc_tol_pct
        idx = np.flatnonzero(pool & within)
        fallback[cycle] = idx.size == 0
        if idx.size == 0:
            cand = np.flatnonzero(front)
            if cand.size == 0:
                cand = np.arange(len(ar))
            cand = cand[np.argsort(np.abs(ar.soc_deviation_pct[cand]), kind="stable")]
            idx = np.sort(cand[:fallback_count])
            worst = float(np.max(np.abs(ar.soc_deviation_pct[idx])))
            note = (
                f"{cycle}: no solution within |ΔSOC| <= {soc_tol_pct:g} %; falling back to "
                f"the {idx.size} front solutions closest to it (|ΔSOC| up to {worst:.4g} %)"
            )
            notes.append(note)
            warnings.warn(note, RuntimeWarning, stacklevel=2)
        kept[cycle] = idx
        best[cycle] = int(idx[np.lexsort((np.abs(ar.soc_deviation_pct[idx]), ar.fuel_g[idx]))[0]])
    pooled = np.vstack([archives[c].X[kept[c]] for c in archives])
    stats = {n: box_statistics(pooled[:, i]) for i, n in enumerate(names)}
    params = {n: stats[n]["median"] for n in names}
    return Selection(params, kept, fallback, best, stats, notes)


__all__ = ["Archive", "pareto_mask", "box_statistics", "Selection", "select_parameters"]
