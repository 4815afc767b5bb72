"""The selection rule: one parameter set for a strategy from the archives of all tuning cycles.

The rule is the same for every strategy (:data:`RULE`): among the evaluated sets, the one with
the least total fuel over the tuning cycles that is charge sustaining (``|ΔSOC| <=
soc_tol_pct``) without SOC-window violations on *every* tuning cycle. The candidates are every
set of every cycle's archive (each cycle's NSGA-II only ran its own cycle, so a set is run on
the other tuning cycles here, with the batch evaluator) and the thesis set when it lies inside
the search bounds, so a tuned baseline is never worse in total fuel than its thesis self when
that one sustains the charge. When no set qualifies (ECMS on the plant where regeneration is
not clamped: its fixed equivalence factors cannot hold the SOC on both UDDS and HWFET), the
fallback compares the sets at equal final SOC: the least total fuel corrected at the DP's
marginal fuel per SOC point on each cycle (:mod:`ems.tuning.soc_value`, :data:`FALLBACK_RULE`);
without that price, the set with the least worst-cycle ``|ΔSOC|``. A note says which.

The former rule (per-parameter median of the kept solutions, thesis Tables 5.1 / 5.3) chose a
set that none of the runs had and could be far worse than the untuned strategy (ECMS: 469.1 g
on UDDS against 382.7 g with the thesis values).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from drivelines.errors import ParameterError
from ems.tuning.archive import Archive, pareto_mask
from ems.tuning.settings import KEPT_FROM
from ems.tuning.soc_value import soc_corrected_fuel

#: The rule, as stored in ``tuned_parameters.json`` (``selection.rule``).
RULE = (
    "the least total fuel over the tuning cycles ({cycles}) among the evaluated sets "
    "({pool}, and the thesis set when inside the bounds) that are charge sustaining "
    "(|ΔSOC| <= {tol:g} %) without SOC-window violations on every tuning cycle; each set is "
    "evaluated on every tuning cycle"
)
#: What is chosen when no set qualifies (``selection.fallback_rule``), with the DP's price
#: of the final SOC (:func:`ems.tuning.soc_value.dp_soc_value`) ...
FALLBACK_RULE = (
    "no set is charge sustaining on every tuning cycle: the least total SOC-corrected fuel "
    "(fuel - g_per_pct * ΔSOC on each cycle, g_per_pct the DP's marginal fuel per SOC point "
    "there) among the sets without SOC-window violations on every tuning cycle"
)
#: ... and without it.
FALLBACK_RULE_NO_PRICE = (
    "no set is charge sustaining on every tuning cycle: the set with the least worst-cycle "
    "|ΔSOC| (SOC-window violations last; ties: least total fuel)"
)
_POOL = {"all": "every archived set of every cycle", "front": "each cycle's Pareto-front sets"}

#: ``evaluate(cycle, X)`` -> ``fuel_g``, ``soc_deviation_pct``, ``engine_starts``,
#: ``window_violations`` per row of ``X`` (:func:`ems.tuning.evaluation.evaluate_population`).
Evaluator = Callable[[str, np.ndarray], Mapping[str, np.ndarray]]
#: The DP's fuel per SOC percentage point by cycle, or a callable computing it (only called
#: when the fallback needs it: it solves two DPs per cycle).
SocValue = Mapping[str, float] | Callable[[], Mapping[str, float]]


@dataclass
class CandidateTable:
    """Every candidate set with its results on every tuning cycle (rows: sets, columns: cycles)."""

    names: tuple
    cycles: tuple
    X: np.ndarray
    origin: list  # where each set comes from: a cycle's archive name or "thesis"
    fuel_g: np.ndarray
    soc_deviation_pct: np.ndarray
    engine_starts: np.ndarray
    window_violations: np.ndarray
    evaluated: dict = field(default_factory=dict)  # cycle -> sets run here (not archived)

    def __len__(self) -> int:
        return self.X.shape[0]

    def charge_sustaining(self, soc_tol_pct: float) -> np.ndarray:
        """Mask of the sets within the tolerance without window violations on every cycle."""
        ok = (np.abs(self.soc_deviation_pct) <= soc_tol_pct) & (self.window_violations == 0)
        return np.all(ok, axis=1)

    def row(self, i: int) -> dict:
        """The per-cycle fuel, ΔSOC, starts and window violations of set ``i``."""
        return {
            c: {
                "fuel_g": float(self.fuel_g[i, j]),
                "soc_deviation_pct": float(self.soc_deviation_pct[i, j]),
                "engine_starts": int(self.engine_starts[i, j]),
                "window_violations": int(self.window_violations[i, j]),
            }
            for j, c in enumerate(self.cycles)
        }


def _pool_mask(ar: Archive, kept_from: str) -> np.ndarray:
    if kept_from == "all":
        return np.ones(len(ar), bool)
    clean = ar.window_violations == 0
    front = np.zeros(len(ar), bool)
    if clean.any():
        front[np.flatnonzero(clean)[pareto_mask(ar.objectives[clean])]] = True
    return front


def candidate_table(
    archives: Mapping[str, Archive],
    evaluate: Evaluator | None = None,
    extra: Mapping[str, np.ndarray] | None = None,
    kept_from: str = "all",
) -> CandidateTable:
    """The candidate sets and their results on every cycle.

    Parameters
    ----------
    archives : mapping of Archive
        One archive per tuning cycle (the cycles of the table, in this order).
    evaluate : callable, optional
        ``evaluate(cycle, X)`` runs the sets ``X`` (rows) on ``cycle``; needed when a set was
        not archived on every cycle.
    extra : mapping name -> parameter vector, optional
        Further sets (e.g. ``{"thesis": [...]}``), evaluated on every cycle.
    kept_from : {"all", "front"}
        The archived sets taken: all, or only each archive's non-dominated clean ones.
    """
    if kept_from not in KEPT_FROM:
        raise ParameterError(f"kept_from must be 'front' or 'all', got {kept_from!r}")
    if not archives:
        raise ParameterError("select_parameters: no archives given")
    cycles = tuple(archives)
    names: tuple = next(iter(archives.values())).names
    for cycle, ar in archives.items():
        if ar.names != names:
            raise ParameterError(
                f"archive of '{cycle}' has parameters {ar.names}, expected {names}"
            )
        if len(ar) == 0:
            raise ParameterError(f"archive of '{cycle}' is empty")
    rows: dict[bytes, int] = {}
    X: list[np.ndarray] = []
    origin: list[str] = []
    for label, x in (extra or {}).items():
        x = np.asarray(x, float).reshape(len(names))
        if x.tobytes() not in rows:
            rows[x.tobytes()] = len(X)
            X.append(x)
            origin.append(label)
    for cycle, ar in archives.items():  # the candidates: each cycle's pool
        for k in np.flatnonzero(_pool_mask(ar, kept_from)):
            key = np.ascontiguousarray(ar.X[k], float).tobytes()
            if key not in rows:
                rows[key] = len(X)
                X.append(np.array(ar.X[k], float))
                origin.append(cycle)
    # where each candidate was archived: (row, cycle) -> archive index (the first occurrence)
    archived: dict[tuple[int, str], int] = {}
    for cycle, ar in archives.items():
        for a in range(len(ar)):
            i = rows.get(np.ascontiguousarray(ar.X[a], float).tobytes())
            if i is not None:
                archived.setdefault((i, cycle), a)
    n, m = len(X), len(cycles)
    table = CandidateTable(
        names,
        cycles,
        np.array(X, float).reshape(n, len(names)),
        origin,
        np.full((n, m), np.nan),
        np.full((n, m), np.nan),
        np.zeros((n, m), np.int64),
        np.zeros((n, m), np.int64),
    )
    for j, cycle in enumerate(cycles):
        ar = archives[cycle]
        have = np.array([archived.get((i, cycle), -1) for i in range(n)], np.int64)
        got = np.flatnonzero(have >= 0)
        table.fuel_g[got, j] = ar.fuel_g[have[got]]
        table.soc_deviation_pct[got, j] = ar.soc_deviation_pct[have[got]]
        table.engine_starts[got, j] = ar.engine_starts[have[got]]
        table.window_violations[got, j] = ar.window_violations[have[got]]
        missing = np.flatnonzero(have < 0)
        table.evaluated[cycle] = int(missing.size)
        if missing.size == 0:
            continue
        if evaluate is None:
            raise ParameterError(
                f"select_parameters: {missing.size} sets were not evaluated on '{cycle}' "
                "and no evaluator was given"
            )
        res = evaluate(cycle, table.X[missing])
        table.fuel_g[missing, j] = res["fuel_g"]
        table.soc_deviation_pct[missing, j] = res["soc_deviation_pct"]
        table.engine_starts[missing, j] = res["engine_starts"]
        table.window_violations[missing, j] = res["window_violations"]
    return table


@dataclass
class Selection:
    """Outcome of the selection rule over the archives of all cycles."""

    parameters: dict
    rule: str
    index: int  # the chosen row of ``table``
    table: CandidateTable
    qualifying: np.ndarray  # rows charge sustaining on every cycle
    fallback: bool
    kept: dict  # cycle -> archive indices within the tolerance, no window violation
    best: dict  # cycle -> archive index of the cycle's own least-fuel kept solution
    soc_tol_pct: float
    notes: list
    fallback_rule: str | None = None
    soc_value: dict | None = None  # cycle -> g per SOC point (fallback with a price)

    @property
    def chosen(self) -> dict:
        """The chosen set's fuel, ΔSOC, starts and window violations on every tuning cycle."""
        return self.table.row(self.index)

    def to_dict(self) -> dict:
        """JSON-ready: the rule, the chosen set's per-cycle results and the counts."""
        return {
            "rule": self.rule,
            "soc_tol_pct": self.soc_tol_pct,
            "fallback": self.fallback,
            "fallback_rule": self.fallback_rule,
            "soc_value_g_per_pct": self.soc_value,
            "chosen_from": self.table.origin[self.index],
            "chosen": self.chosen,
            "total_fuel_g": float(self.table.fuel_g[self.index].sum()),
            "candidates": len(self.table),
            "charge_sustaining_on_every_cycle": int(self.qualifying.sum()),
            "evaluated_for_selection": dict(self.table.evaluated),
            "kept_counts": {c: int(k.size) for c, k in self.kept.items()},
        }


def choose(
    table: CandidateTable, soc_tol_pct: float, soc_value: Mapping[str, float] | None = None
) -> tuple[int, np.ndarray, bool]:
    """The chosen row, the qualifying mask and whether the fallback was used.

    ``soc_value`` (g per SOC point by cycle) selects the priced fallback
    (:data:`FALLBACK_RULE`), else :data:`FALLBACK_RULE_NO_PRICE` applies.
    """
    qualifying = table.charge_sustaining(soc_tol_pct)
    total = table.fuel_g.sum(axis=1)
    worst = np.abs(table.soc_deviation_pct).max(axis=1)
    if qualifying.any():
        idx = np.flatnonzero(qualifying)
        # least total fuel; ties: the smaller worst |ΔSOC|, then the first row
        return int(idx[np.lexsort((worst[idx], total[idx]))[0]]), qualifying, False
    dirty = np.any(table.window_violations > 0, axis=1)
    if dirty.all():
        # a set the plant had to correct (override or derate) is never the answer
        from drivelines.errors import InfeasibleError

        raise InfeasibleError(
            f"no candidate set keeps the SOC window on its own on every cycle "
            f"({', '.join(table.cycles)}): each needed the plant's safety layer (an override "
            f"or a derate) at some step; widen the bounds or add cycles' archives"
        )
    if soc_value is None:
        return int(np.lexsort((total, worst, dirty))[0]), qualifying, True
    price = np.array([float(soc_value[c]) for c in table.cycles])
    corrected = soc_corrected_fuel(table.fuel_g, table.soc_deviation_pct, price).sum(axis=1)
    return int(np.lexsort((worst, corrected, dirty))[0]), qualifying, True


def _kept_and_best(ar: Archive, soc_tol_pct: float) -> tuple[np.ndarray, int]:
    """A cycle's kept solutions (within the tolerance, clean) and its own best: the least fuel
    among them (none kept: the least |ΔSOC|, window violations last)."""
    dev = np.abs(ar.soc_deviation_pct)
    kept = np.flatnonzero((ar.window_violations == 0) & (dev <= soc_tol_pct))
    if kept.size:
        return kept, int(kept[np.lexsort((dev[kept], ar.fuel_g[kept]))[0]])
    return kept, int(np.lexsort((ar.fuel_g, dev, ar.window_violations > 0))[0])


def select_parameters(
    archives: Mapping[str, Archive],
    soc_tol_pct: float = 0.01,
    kept_from: str = "all",
    evaluate: Evaluator | None = None,
    extra: Mapping[str, np.ndarray] | None = None,
    soc_value: SocValue | None = None,
) -> Selection:
    """Apply the selection rule (module doc) to the archives of all tuning cycles.

    Parameters
    ----------
    archives : mapping of Archive
        One archive per tuning cycle.
    soc_tol_pct : float
        Charge-sustaining tolerance on ``|ΔSOC|`` [percentage points].
    kept_from : {"all", "front"}
        Archived sets that are candidates: all (default) or each cycle's Pareto front.
    evaluate : callable, optional
        ``evaluate(cycle, X)``: runs sets not archived on a cycle (see :func:`candidate_table`).
    extra : mapping name -> parameter vector, optional
        Further candidates, e.g. ``{"thesis": [...]}``.
    soc_value : mapping cycle -> float, or a callable returning one, optional
        The DP's fuel per SOC point on each cycle, for the fallback (:data:`FALLBACK_RULE`);
        a callable is only called when no set qualifies. Without it the fallback is
        :data:`FALLBACK_RULE_NO_PRICE`.

    Returns
    -------
    Selection
        ``fallback`` is True (with a note and a ``RuntimeWarning``) when no set is charge
        sustaining on every cycle.
    """
    table = candidate_table(archives, evaluate, extra, kept_from)
    price = None
    if not table.charge_sustaining(soc_tol_pct).any() and soc_value is not None:
        price = {
            c: float(v) for c, v in (soc_value() if callable(soc_value) else soc_value).items()
        }
    index, qualifying, fallback = choose(table, soc_tol_pct, price)
    notes = []
    if fallback:
        r = table.row(index)
        how = (
            "the least total SOC-corrected fuel (DP price "
            + ", ".join(f"{c} {v:.4g} g/%" for c, v in price.items())
            + ")"
            if price is not None
            else "the set with the least worst-cycle |ΔSOC|"
        )
        note = (
            f"no set of {len(table)} is charge sustaining (|ΔSOC| <= {soc_tol_pct:g} %) on "
            f"every tuning cycle; fallback: {how}, ending "
            + ", ".join(f"{c} {v['soc_deviation_pct']:+.4g} %" for c, v in r.items())
        )
        notes.append(note)
        warnings.warn(note, RuntimeWarning, stacklevel=2)
    kept, best = {}, {}
    for cycle, ar in archives.items():
        kept[cycle], best[cycle] = _kept_and_best(ar, soc_tol_pct)
    rule = RULE.format(cycles=", ".join(table.cycles), pool=_POOL[kept_from], tol=soc_tol_pct)
    params = dict(zip(table.names, map(float, table.X[index])))
    fallback_rule = None
    if fallback:
        fallback_rule = FALLBACK_RULE if price is not None else FALLBACK_RULE_NO_PRICE
    return Selection(
        params,
        rule,
        index,
        table,
        qualifying,
        fallback,
        kept,
        best,
        float(soc_tol_pct),
        notes,
        fallback_rule,
        price,
    )


__all__ = [
    "RULE",
    "FALLBACK_RULE",
    "FALLBACK_RULE_NO_PRICE",
    "CandidateTable",
    "candidate_table",
    "choose",
    "Selection",
    "select_parameters",
]
