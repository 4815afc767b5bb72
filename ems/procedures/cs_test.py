"""The charge-sustaining test of one cycle and its accounting (thesis §5.4.3-§5.5.3).

Every procedure runs the strategies through :func:`ems.strategies.run_strategy` on an
:class:`~ems.strategies.EnergyProblem`, so fuel, SOC and the SAE J1711 check are accounted
exactly as for a single ``ems run``.

:func:`charge_sustaining_test`
    One cycle from the CS level (6.5 %) with one strategy; the summary adds the **SAE J1711**
    net-energy-change check: the test is valid when ``|NEC| <= 1 %`` of the fuel energy
    (``NEC = ΔSOC · Q · V_oc``, fuel energy = fuel mass · Q_LHV).
:func:`cs_cycles`
    The CS test on UDDS, HWFET, US06 and SC03 (the default ``ems cs`` procedure); each cycle
    with its Table 5.18 auxiliary load (A/C on, 1500 W, on SC03; 300 W otherwise).

Cycles (:func:`load_cs_cycle`): a name that :func:`drivelines.cycles.available_cycles` lists
(bundled, or in ``$DRIVELINES_CYCLE_DIR``) is loaded from there; otherwise ``cycle_dir=`` or,
by default, the workspace's shared data folder ``<repo>/../shared/data/cycles`` when that
exists (:func:`default_cycle_dir`).
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drivelines.cycles import Cycle, available_cycles, load_cycle
from drivelines.errors import InputFileError, ParameterError
from ems.procedures.cs_report import ProcedureReport
from ems.strategies import EmsResult, EnergyProblem, check_name, run_strategy

#: SAE J1711: a charge-sustaining test is valid when |NEC| <= 1 % of the fuel energy.
J1711_LIMIT = 0.01
#: Auxiliary loads of Table 5.18 [W].
AC_OFF_W = 300.0
AC_ON_W = 1500.0
#: The cycles of the CS tests (and of the 5-cycle sequence).
CS_CYCLES = ("udds", "hwfet", "us06", "sc03")
#: Auxiliary load of each cycle in the CS tests (Table 5.18).
CYCLE_AUX_W = {"udds": AC_OFF_W, "hwfet": AC_OFF_W, "us06": AC_OFF_W, "sc03": AC_ON_W}


def _listed(name: str) -> bool:
    """Whether :func:`drivelines.cycles.available_cycles` lists the cycle (bundled or in
    ``$DRIVELINES_CYCLE_DIR``)."""
    try:
        return name.lower() in available_cycles()
    except InputFileError:  # a DRIVELINES_CYCLE_DIR entry that is not a folder
        return False


def default_cycle_dir() -> Path | None:
    """The workspace's shared cycle folder (``<repo>/../shared/data/cycles``) when it exists and
    is needed: None when every CS cycle is listed by ``available_cycles()`` (bundled)."""
    if all(_listed(c) for c in CS_CYCLES):
        return None
    folder = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "cycles"
    return folder if folder.is_dir() else None


def load_cs_cycle(name: str | Cycle, cycle_dir=None) -> Cycle:
    """A cycle by name: one that ``available_cycles()`` lists (bundled, or in
    ``$DRIVELINES_CYCLE_DIR``), else ``<name>.csv`` in ``cycle_dir`` or
    :func:`default_cycle_dir`.

    Raises
    ------
    InputFileError
        The cycle is in none of those places (the message names them and the ``--cycle-dir``
        option).
    """
    if isinstance(name, Cycle):
        return name
    if cycle_dir is not None and not Path(cycle_dir).is_dir():
        raise InputFileError(f"cycle directory '{cycle_dir}' does not exist")
    try:
        return load_cycle(name, cycle_dir)  # bundled names first, then the folders
    except InputFileError:
        fallback = default_cycle_dir()
        if cycle_dir is not None or fallback is None:
            raise
    try:
        return load_cycle(name, fallback)
    except InputFileError as exc:
        raise InputFileError(
            f"{exc}; the shared folder '{fallback}' does not have it either "
            f"(give --cycle-dir DIR / cycle_dir=)"
        ) from None


def procedure_aux_w(vehicle, table_w: float | None) -> float:
    """The auxiliary load of a procedure step: the table's (Table 5.18), unless the vehicle's
    ``aux_w`` was set explicitly (``--param aux_w=...``), which then applies to every cycle; the
    vehicle's own when the table has none."""
    if table_w is None or "aux_w" in getattr(vehicle, "overridden", ()):
        return float(vehicle.parameters["aux_w"])
    return float(table_w)


def _aux_of(name: str, vehicle) -> float:
    """Table 5.18 auxiliary load of a named cycle (see :func:`procedure_aux_w`)."""
    return procedure_aux_w(vehicle, CYCLE_AUX_W.get(str(name).lower()))


def apu_best_efficiency(problem: EnergyProblem) -> float:
    """Best APU efficiency on the problem's speed grid: electrical output / fuel power [-]."""
    apu = problem.apu
    fuel_w = apu.fuel_g_per_s * problem.q_lhv_j_per_g
    eff = np.where(fuel_w > 0, apu.power_w / np.where(fuel_w > 0, fuel_w, 1.0), 0.0)
    return float(eff.max())


def corrected_fuel_g(problem: EnergyProblem, summary: dict, soc_final_ref: float) -> float:
    """Fuel of a run corrected to a reference final SOC.

    ``fuel + (soc_final_ref - soc_final) · Q · V_oc / (η_APU,best · Q_LHV)``: a run that ends
    below the reference is charged the fuel the APU needs at its best efficiency to make up the
    difference (the least it could cost); one that ends above is credited the same amount.
    Battery charging losses are ignored, which keeps the correction on the small side.
    """
    d_soc = float(soc_final_ref) - float(summary["soc_final"])
    energy_j = d_soc * problem.battery_energy_per_soc_j
    return float(summary["fuel_g"]) + energy_j / (
        apu_best_efficiency(problem) * problem.q_lhv_j_per_g
    )


def j1711(problem: EnergyProblem, summary: dict) -> dict:
    """SAE J1711 net-energy-change check of a CS run: ``|NEC| <= 1 %`` of the fuel energy."""
    nec_wh = float(summary["net_energy_change_wh"])
    fuel_wh = float(summary["fuel_g"]) * problem.q_lhv_j_per_g / 3600.0
    ratio = abs(nec_wh) / fuel_wh if fuel_wh > 0 else math.inf
    return {
        "nec_wh": nec_wh,
        "fuel_energy_wh": fuel_wh,
        "nec_ratio": ratio,
        "limit": J1711_LIMIT,
        "ok": bool(ratio <= J1711_LIMIT),
    }


def dwell_episodes(res: EmsResult) -> list[dict]:
    """Engine on/off episodes of a run: ``state`` ('on'/'off'), ``start_s``, ``duration_s``,
    ``complete`` (False for the first and the last episode, cut by the cycle's ends).

    The state of step ``k`` is the engine state at its end (``speed_rpm[k + 1] > 0``, a start
    step counts as on), the duration the sum of the step lengths.
    """
    on = np.asarray(res.speed_rpm[1:]) > 0
    dt = np.diff(np.asarray(res.time_s, float))
    if on.size == 0:
        return []
    edges = np.flatnonzero(np.diff(on.astype(np.int8))) + 1
    starts = np.concatenate(([0], edges))
    ends = np.concatenate((edges, [on.size]))
    out = []
    for i, (a, b) in enumerate(zip(starts, ends)):
        out.append(
            {
                "state": "on" if on[a] else "off",
                "start_s": float(res.time_s[a]),
                "duration_s": float(dt[a:b].sum()),
                "complete": bool(0 < i < starts.size - 1),
            }
        )
    return out


def short_dwells(res: EmsResult, mdt_s: float) -> int:
    """Complete engine episodes shorter than ``mdt_s``: each one is a safety release of the
    dwell rule (the loop lets the engine switch early only when nothing else keeps the SOC
    window and the battery limits)."""
    return sum(
        1 for e in dwell_episodes(res) if e["complete"] and e["duration_s"] < float(mdt_s) - 1e-9
    )


def _want_progress(progress: bool | None) -> bool:
    return (
        bool(progress)
        if progress is not None
        else bool(getattr(sys.stderr, "isatty", lambda: False)())
    )


def _bar(items, progress: bool | None, desc: str):
    if not _want_progress(progress):
        return items
    try:
        from tqdm import tqdm
    except ImportError:  # the 'ems' extra is not installed: no bar
        return items
    return tqdm(items, desc=desc, leave=False)


def _check_mdt(mdt_s) -> float:
    try:
        x = float(mdt_s)
    except (TypeError, ValueError):
        raise ParameterError(f"mdt must be a number of seconds, got {mdt_s!r}") from None
    if not (math.isfinite(x) and x >= 0):
        raise ParameterError(f"mdt must be a finite number of seconds >= 0, got {x:g}")
    return x


@dataclass(frozen=True)
class CSSettings:
    """Options shared by the charge-sustaining procedures: their defaults and domains, checked
    once (the procedures' keyword arguments default to these fields).

    Parameters
    ----------
    strategy : str
        ``dp``, ``ecms``, ``recms`` or ``rule``.
    mdt_s : float
        Minimum engine on/off dwell time of the causal strategies [s] (>= 0).
    params : mapping, optional
        Strategy parameter overrides.
    soc_points : int, optional
        DP SOC grid (>= 2; default the thesis' 2600).
    soc_initial : float, optional
        Initial SOC (0 < x < 1; default the CS level 0.065).
    cycle_dir : path, optional
        Directory of user cycle CSV files.
    progress : bool or None
        Progress bars (None: when stderr is a terminal).
    """

    strategy: str = "recms"
    mdt_s: float = 0.0
    params: Mapping[str, float] | None = None
    soc_points: int | None = None
    soc_initial: float | None = None
    cycle_dir: str | os.PathLike[str] | None = None
    progress: bool | None = False

    def __post_init__(self) -> None:
        check_name(self.strategy)
        object.__setattr__(self, "mdt_s", _check_mdt(self.mdt_s))  # frozen: the checked value
        n = self.soc_points
        if n is not None and (isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2):
            raise ParameterError(f"soc_points must be an integer >= 2, got {n!r}")
        x = self.soc_initial
        if x is not None and not (isinstance(x, (int, float)) and 0.0 < x < 1.0):
            raise ParameterError(f"soc_initial must lie in (0, 1), got {x!r}")
        if self.params is not None and not isinstance(self.params, Mapping):
            raise ParameterError(f"params must be a mapping name -> value, got {self.params!r}")

    def run(self, vehicle, cycle: str | Cycle, aux_w=None) -> tuple[EnergyProblem, EmsResult]:
        """The energy problem of ``cycle`` and the run of :attr:`strategy` on it."""
        cyc = load_cs_cycle(cycle, self.cycle_dir)
        problem = EnergyProblem(vehicle, cyc, soc_initial=self.soc_initial, aux_w=aux_w)
        params = dict(self.params) if self.params is not None else None
        res = run_strategy(
            problem,
            self.strategy,
            params,
            mdt_s=self.mdt_s,
            soc_points=self.soc_points,
            progress=bool(self.progress),
        )
        return problem, res


#: The defaults of the procedures' keyword arguments.
_D = CSSettings


def cs_run(
    vehicle,
    cycle,
    strategy: str = _D.strategy,
    *,
    aux_w=None,
    mdt_s: float = _D.mdt_s,
    params: Mapping[str, float] | None = _D.params,
    soc_points: int | None = _D.soc_points,
    soc_initial: float | None = _D.soc_initial,
    cycle_dir=_D.cycle_dir,
    progress: bool | None = _D.progress,
) -> tuple[EnergyProblem, EmsResult]:
    """The problem and the run behind :func:`charge_sustaining_test` (for plots and series);
    the options are those of :class:`CSSettings`."""
    s = CSSettings(strategy, mdt_s, params, soc_points, soc_initial, cycle_dir, progress)
    return s.run(vehicle, cycle, aux_w)


def charge_sustaining_test(
    vehicle,
    cycle,
    strategy: str = _D.strategy,
    aux_w=None,
    mdt_s: float = _D.mdt_s,
    *,
    params: Mapping[str, float] | None = _D.params,
    soc_points: int | None = _D.soc_points,
    soc_initial: float | None = _D.soc_initial,
    cycle_dir=_D.cycle_dir,
    progress: bool | None = _D.progress,
) -> dict:
    """One charge-sustaining test: the cycle from the CS level with one strategy.

    Parameters
    ----------
    vehicle : Vehicle
        A vehicle with an APU (``get_vehicle("bevx")``).
    cycle : str or Cycle
        Cycle name (bundled, or a CSV in ``cycle_dir``; ``sc03`` from the shared folder) or a
        :class:`~drivelines.cycles.cycles.Cycle`.
    strategy : str
        ``dp``, ``ecms``, ``recms`` or ``rule``.
    aux_w : float or array, optional
        Auxiliary load [W] (default: the vehicle's, 300 W).
    mdt_s : float
        Minimum engine on/off dwell time [s] (causal strategies).
    params : dict, optional
        Strategy parameter overrides.
    soc_points : int, optional
        DP SOC grid (default 2600).
    soc_initial : float, optional
        Initial SOC (default the CS level 0.065).
    cycle_dir : path, optional
        Directory of user cycle CSV files.

    Returns
    -------
    dict
        The run summary (:func:`ems.strategies.loop.summarize`: ``fuel_g``, ``mpg``,
        ``soc_deviation_pct``, ``engine_starts``, ``window_violations``,
        ``net_energy_change_wh``, ``j1711_ok``, ...) plus ``j1711`` (NEC, fuel energy, ratio,
        limit, ok), ``aux_w`` (mean), ``fuel_l``, ``short_dwells`` (episodes shorter than
        ``mdt_s``: safety releases) and ``trace_note``.
    """
    s = CSSettings(strategy, mdt_s, params, soc_points, soc_initial, cycle_dir, progress)
    problem, res = s.run(vehicle, cycle, aux_w)
    return ProcedureReport(_cs_summary(problem, res, s.mdt_s))


def _cs_summary(problem: EnergyProblem, res: EmsResult, mdt_s: float) -> dict:
    s = dict(res.summary)
    s["j1711"] = j1711(problem, s)
    s["aux_w"] = float(np.mean(np.asarray(problem.aux_w, float)))
    s["fuel_l"] = s["fuel_g"] / problem.fuel_density_g_per_l
    s["short_dwells"] = short_dwells(res, mdt_s) if mdt_s > 0 else 0
    s["trace_note"] = problem.trace_note
    return s


def cs_cycles(
    vehicle,
    strategy: str = _D.strategy,
    *,
    cycles: Sequence[str] = CS_CYCLES,
    mdt_s: float = _D.mdt_s,
    params: Mapping[str, float] | None = _D.params,
    soc_points: int | None = _D.soc_points,
    cycle_dir=_D.cycle_dir,
    progress: bool | None = _D.progress,
    keep_results: bool = False,
) -> dict:
    """CS tests on each cycle (default UDDS, HWFET, US06, SC03), each with its Table 5.18
    auxiliary load (SC03 A/C on, 1500 W; 300 W otherwise).

    Returns
    -------
    dict
        ``{"strategy", "mdt_s", "cycles": {name: summary}}``; with ``keep_results`` also
        ``"results"``: the :class:`EmsResult` of each cycle (not JSON-serialisable).
    """
    if not cycles:
        raise ParameterError("cs_cycles: no cycles given")
    # the bar runs over the cycles; each run shows none
    s = CSSettings(strategy, mdt_s, params, soc_points, None, cycle_dir, progress=False)
    out, results = {}, {}
    for name in _bar(list(cycles), progress, f"CS tests ({strategy})"):
        cyc = load_cs_cycle(name, cycle_dir)
        problem, res = s.run(vehicle, cyc, _aux_of(cyc.name, vehicle))
        out[cyc.name] = _cs_summary(problem, res, s.mdt_s)
        results[cyc.name] = res
    report = {
        "procedure": "cycles",
        "vehicle": vehicle.name,
        "strategy": strategy,
        "mdt_s": s.mdt_s,
        "cycles": out,
    }
    if keep_results:
        report["results"] = results
    return ProcedureReport(report)


__all__ = [
    "AC_OFF_W",
    "AC_ON_W",
    "CS_CYCLES",
    "CYCLE_AUX_W",
    "J1711_LIMIT",
    "CSSettings",
    "apu_best_efficiency",
    "charge_sustaining_test",
    "corrected_fuel_g",
    "cs_cycles",
    "cs_run",
    "default_cycle_dir",
    "dwell_episodes",
    "j1711",
    "load_cs_cycle",
    "short_dwells",
]
