"""One simulation loop for every strategy, vectorised over a batch of parameter sets.

Causal strategies (ECMS, R-ECMS, rule-based) implement :class:`Strategy`:
``reset(problem, batch)`` then ``choose(k, soc, index, candidates, predicted, ok, starting)
-> column`` picking, for each batch member, one of the candidate engine-speed commands. The loop
has evaluated every candidate with :meth:`Plant.predict` (the strategies' prediction model: the
actual step while running, a start judged by the running point it leads to plus the start's fuel
and cranking energy); the plant then follows the chosen command with the APU's start and stop
rules (a start spends one step cranking to idle) and the actual step is accounted. Dynamic programming plans offline and is replayed
through the same loop (:class:`PlannedStrategy`), so every strategy is accounted for identically:
same energy model, same fuel, same SOC.

Shared rules applied by the loop, not by the strategies:

* candidates: engine-speed commands within the rate ``window_rpm`` [rpm/s] over the step of
  the previous command at ``resolution_rpm`` (default: the plant's options,
  :class:`~drivelines.sim.plant.PlantOptions`; thesis §5.3.2: 1000 rpm per 1 s step at
  500 rpm), and off when the engine may stop from any speed; from off: off
  or a start towards idle ... idle + window (:meth:`ApuTable.command_candidates`);
* mean dwell time (MDT, §5.4.4): after an engine start or stop the engine keeps that state for
  at least ``mdt_s`` seconds;
* the hard SOC window: infeasible candidates are never chosen while a feasible one exists; when
  none is, the candidate giving the most charge is taken; every actual step that breaks the
  window or the battery limits is counted in ``window_violations`` (tests assert it stays 0 on
  the standard cycles).
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from drivelines.errors import ParameterError
from drivelines.results import jsonable
from drivelines.sim.plant import Plant, StepResult, speed_shifts
from ems.strategies.problem import EnergyProblem


class Strategy(Protocol):
    """A causal energy-management strategy over a batch of parameter sets."""

    name: str

    def reset(self, problem: EnergyProblem, batch: int) -> None: ...

    def choose(
        self,
        k: int,
        soc: np.ndarray,
        index: np.ndarray,
        candidates: np.ndarray,
        predicted,
        ok: np.ndarray,
        starting: np.ndarray,
    ) -> np.ndarray: ...


class Summary(dict):
    """The summary of a run: a dict (``res.summary["fuel_g"]``, as always) that is also the
    :class:`drivelines.results.Result` method (``res.summary()`` gives the JSON-ready copy)."""

    def __call__(self) -> dict[str, Any]:
        return jsonable(dict(self))


def _write_json(path: str | os.PathLike, data: dict) -> Path:
    from drivelines.fileio import write_atomic

    return write_atomic(path, lambda fh: json.dump(jsonable(data), fh, indent=2))


@dataclass
class EmsResult:
    """Time series and summary of one strategy on one problem (one batch member).

    Follows :class:`drivelines.results.Result`: ``summary()`` (JSON-ready, no live objects)
    and ``to_json(path)`` (summary and series).

    Attributes
    ----------
    soc : ndarray (n_steps + 1,)
    speed_rpm : ndarray (n_steps + 1,)
        Engine speed at each sample.
    fuel_g : ndarray (n_steps,)
    apu_power_w, battery_power_w : ndarray (n_steps,)
    summary : Summary
        ``fuel_g``, ``mpg``, ``soc_initial``, ``soc_final``, ``soc_deviation_pct``,
        ``engine_starts``, ``runtime_s``, ``window_violations``, ...
    """

    strategy: str
    cycle: str
    time_s: np.ndarray
    soc: np.ndarray
    speed_rpm: np.ndarray
    fuel_g: np.ndarray
    apu_power_w: np.ndarray
    battery_power_w: np.ndarray
    engine_torque_nm: np.ndarray
    summary: Summary = field(default_factory=Summary)
    #: Demand the plant did not deliver at each step (the run's own derate, beyond the
    #: plant's static ``shortfall_w``), W.
    shortfall_w: np.ndarray | None = None

    def __setattr__(self, name: str, value: Any) -> None:
        if name == "summary" and not isinstance(value, Summary):
            value = Summary(value)
        super().__setattr__(name, value)

    def series(self) -> dict[str, np.ndarray]:
        """The time series by column name (per-step columns start at the second sample)."""
        return {
            "time_s": self.time_s,
            "soc": self.soc,
            "engine_speed_rpm": self.speed_rpm,
            "engine_torque_nm": self.engine_torque_nm,
            "fuel_g": self.fuel_g,
            "apu_power_w": self.apu_power_w,
            "battery_power_w": self.battery_power_w,
        }

    def to_json(self, path: str | os.PathLike) -> Path:
        """Write ``{"summary": ..., "series": ...}`` atomically; returns the path."""
        return _write_json(path, {"summary": self.summary(), "series": self.series()})


@dataclass
class BatchResult:
    """Per-member summaries of a batch run (parameter sweeps, tuning populations).

    Follows :class:`drivelines.results.Result` (``summary()`` lists one value per member).
    """

    fuel_g: np.ndarray
    soc_final: np.ndarray
    soc_deviation_pct: np.ndarray
    engine_starts: np.ndarray
    window_violations: np.ndarray
    runtime_s: float
    #: Steps at which the plant's safety layer overrode the strategy (another command or the
    #: APU curtailed), steps and energy [Wh] of the run's own derate, and its largest [W]
    #: (beyond the plant's static :attr:`~drivelines.sim.plant.Plant.shortfall_w`).
    overrides: np.ndarray | None = None
    derated_steps: np.ndarray | None = None
    derated_wh: np.ndarray | None = None
    derate_max_w: np.ndarray | None = None

    @property
    def interventions(self) -> np.ndarray:
        """Steps at which the plant had to correct the strategy (overrides + derated steps)."""
        zero = np.zeros(np.shape(self.fuel_g), np.int64)
        o = zero if self.overrides is None else np.asarray(self.overrides, np.int64)
        d = zero if self.derated_steps is None else np.asarray(self.derated_steps, np.int64)
        return o + d

    def summary(self) -> dict[str, Any]:
        """JSON-ready per-member values and the batch size and runtime."""
        return jsonable(
            {
                "batch": int(np.size(self.fuel_g)),
                "fuel_g": self.fuel_g,
                "soc_final": self.soc_final,
                "soc_deviation_pct": self.soc_deviation_pct,
                "engine_starts": self.engine_starts,
                "window_violations": self.window_violations,
                "overrides": self.overrides,
                "derated_steps": self.derated_steps,
                "derated_wh": self.derated_wh,
                "runtime_s": self.runtime_s,
            }
        )

    def to_json(self, path: str | os.PathLike) -> Path:
        """Write :meth:`summary` atomically; returns the path."""
        return _write_json(path, self.summary())


def candidate_shifts(problem: Plant, window_rpm: float, resolution_rpm: float) -> np.ndarray:
    """Grid-index shifts for a speed window and resolution (e.g. 1000/500 -> -2..2)."""
    return speed_shifts(problem.speed_grid_rpm, window_rpm, resolution_rpm)


# long: the reference loop, one step per iteration with the plant's safety layer, in one piece
def simulate(
    problem: Plant,
    strategy,
    *,
    batch: int = 1,
    mdt_s: float = 0.0,
    window_rpm: float | None = None,
    resolution_rpm: float | None = None,
    keep_series: bool = True,
    progress: bool = False,
    backend: str = "auto",
    check_trace: bool = True,
):
    """Run a strategy over the problem's cycle.

    Parameters
    ----------
    problem : Plant
        The plant (an :class:`EnergyProblem`); its vehicle needs an APU.
    strategy : Strategy
    batch : int
        Number of parameter sets the strategy carries (its parameters are arrays of this
        length); the loop advances all of them together.
    mdt_s : float
        Mean (minimum) dwell time of engine on/off states [s].
    window_rpm, resolution_rpm : float, optional
        Engine-speed rate [rpm/s] and resolution [rpm] of the candidates (default: the plant's
        options, :class:`~drivelines.sim.plant.PlantOptions`).
    keep_series : bool
        Return an :class:`EmsResult` (batch must be 1) instead of a :class:`BatchResult`.
    progress : bool
        Show a progress bar (numpy backend).
    backend : str
        ``"numpy"`` (this module's reference loop), ``"numba"`` (the compiled kernel of
        :mod:`ems.strategies._fast_loop`, for the built-in causal strategies) or ``"auto"`` (numba when
        available and the strategy supports it).
    check_trace : bool
        Single runs (``keep_series``): raise :class:`~drivelines.errors.InfeasibleError` when
        the derate leaves the EPA trace tolerance (:meth:`Plant.check_followable`); ``False``
        reports the derate without the check (diagnostics). Batch runs report it per member.

    Returns
    -------
    EmsResult or BatchResult
    """
    t0 = time.perf_counter()
    _check_run(problem, strategy, mdt_s)
    n = problem.n_steps
    opts = problem.options
    if window_rpm is not None or resolution_rpm is not None:
        opts = replace(
            opts,
            speed_rate_rpm_s=opts.speed_rate_rpm_s if window_rpm is None else window_rpm,
            speed_resolution_rpm=(
                opts.speed_resolution_rpm if resolution_rpm is None else resolution_rpm
            ),
        )
    dt = problem.dt_s
    shifts = opts.shifts(max(1.0, float(np.max(dt))))
    rate = _SpeedRate(opts, problem)
    stop_any = opts.stop_from_any_speed
    decide = opts.decisions(dt)
    strategy.reset(problem, batch)
    if _use_compiled(strategy, backend):
        return _simulate_fast(
            problem, strategy, batch, mdt_s, shifts, keep_series, t0, check_trace, rate, decide
        )
    soc = np.full(batch, problem.soc_initial)
    index = np.zeros(batch, dtype=np.intp)
    since_switch = np.full(batch, np.inf)
    fuel_total = np.zeros(batch)
    starts = np.zeros(batch, dtype=np.int64)
    violations = np.zeros(batch, dtype=np.int64)
    overrides, d_steps = np.zeros(batch, dtype=np.int64), np.zeros(batch, dtype=np.int64)
    d_j, d_max = np.zeros(batch), np.zeros(batch)
    rows = np.arange(batch)
    if keep_series:
        short_s = np.zeros(n)
        soc_s, idx_s = np.empty(n + 1), np.empty(n + 1, dtype=np.intp)
        fuel_s, papu_s, pbat_s = np.empty(n), np.empty(n), np.empty(n)
        soc_s[0], idx_s[0] = soc[0], 0
    steps = range(n)
    if progress:
        from tqdm import tqdm

        steps = tqdm(steps, desc=f"{strategy.name} {problem.cycle.name}", unit="step")
    apu = problem.apu
    command = np.zeros(batch, dtype=np.intp)
    since_move = np.full(batch, np.inf)
    for k in steps:
        reach = rate.reach(k, since_move)
        # a step shorter than the 1 s window moves from the engine's speed, not its command
        base = np.where((reach < rate.window) & (index > 0), index, command)
        cand = apu.command_candidates(base[:, None], shifts[None, :], stop_any, reach)
        command = _choose(
            problem, strategy, k, soc, index, cand, since_switch, mdt_s, rows, not decide[k]
        )
        # the plant: start (rest -> idle in one step) and stop rules, actual energy
        nxt = apu.follow(index, command)
        out = problem.step(k, soc, index, nxt)
        stranded = (nxt == 0) & (out.soc_next < problem.restart_soc[k])
        if (
            not out.feasible.all() or stranded.any()
        ):  # the safety layer: the feasible choice nearest to it
            out, nxt, overridden = _override(problem, k, soc, index, cand, command, nxt, out)
            overrides += overridden
            derate = np.broadcast_to(out.shortfall_w, soc.shape)
            if derate.any():
                d_steps += derate > 0
                d_j += derate * dt[k]
                d_max = np.maximum(d_max, derate)
                if keep_series:
                    short_s[k] = derate[0]
        violations += ~out.feasible
        soc_new = out.soc_next
        fuel_total += out.fuel_g
        starts += out.start
        switched = (nxt > 0) != (index > 0)
        since_switch = np.where(switched, 0.0, since_switch + dt[k])
        since_move = np.where(nxt != index, 0.0, since_move + dt[k])
        if keep_series:
            fuel_s[k] = out.fuel_g[0]
            papu_s[k] = out.apu_power_w[0]
            pbat_s[k] = np.broadcast_to(out.battery_power_w, soc_new.shape)[0]
            soc_s[k + 1], idx_s[k + 1] = soc_new[0], nxt[0]
        soc, index = soc_new, nxt
    runtime = time.perf_counter() - t0
    dev = (soc - problem.soc_initial) * 100.0
    if not keep_series:
        return BatchResult(
            fuel_total,
            soc,
            dev,
            starts,
            violations,
            runtime,
            overrides,
            d_steps,
            d_j / 3600.0,
            d_max,
        )
    if batch != 1:
        raise ParameterError("keep_series needs batch == 1")
    series = (soc_s, idx_s, fuel_s, papu_s, pbat_s)
    return _series_result(
        problem,
        strategy,
        series,
        int(starts[0]),
        int(violations[0]),
        runtime,
        mdt_s,
        int(overrides[0]),
        short_s,
        check_trace,
    )


def _override(problem, k, soc, index, cand, command, nxt, out):
    """The plant's safety layer for the members whose chosen step ``out`` breaks the window
    (or leaves the engine off below :attr:`Plant.restart_soc`, where no start could follow).

    Every candidate's actual step is clipped into the battery's window
    (:meth:`Plant.settle`) and the best by :func:`~drivelines.components.apu_rules.override_key`
    is taken: one feasible as it is, nearest to the strategy's command; else one needing no
    derate; else the least derate. Returns the step of the whole batch, the next indices and
    the overridden members (another command, or the APU curtailed).
    """
    from drivelines.components.apu_rules import override_key

    floor = problem.restart_soc[k]
    bad = np.flatnonzero(~out.feasible | ((nxt == 0) & (out.soc_next < floor)))
    apu = problem.apu
    nxt_c = apu.follow(index[bad, None], cand[bad])
    raw = problem.step(k, soc[bad, None], index[bad, None], nxt_c)
    clip = problem.settle(k, soc[bad, None], index[bad, None], nxt_c)
    # feasible: the window kept and, with the engine off, a start still possible next step
    fine = raw.feasible & ((nxt_c > 0) | (raw.soc_next >= floor))
    key = override_key(
        fine, clip.shortfall_w, clip.curtail_w, np.abs(cand[bad] - command[bad, None]), nxt_c > 0
    )
    j = np.argmin(key, axis=1)
    r = np.arange(bad.size)
    use_raw = raw.feasible[r, j]
    shape = np.shape(soc)

    def pick(a_raw, a_clip, full):
        full = np.array(np.broadcast_to(full, shape), dtype=np.result_type(full, a_clip))
        full[bad] = np.where(use_raw, a_raw[r, j], a_clip[r, j])
        return full

    zeros = np.zeros(shape)
    new = StepResult(
        pick(raw.soc_next, clip.soc_next, out.soc_next),
        pick(np.broadcast_to(raw.fuel_g, nxt_c.shape), clip.fuel_g, out.fuel_g),
        pick(np.broadcast_to(raw.apu_power_w, nxt_c.shape), clip.apu_power_w, out.apu_power_w),
        pick(
            np.broadcast_to(raw.battery_power_w, nxt_c.shape),
            clip.battery_power_w,
            out.battery_power_w,
        ),
        pick(np.broadcast_to(raw.start, nxt_c.shape), clip.start, out.start),
        pick(raw.feasible, clip.feasible, out.feasible),
        pick(np.broadcast_to(raw.spilled_j, nxt_c.shape), clip.spilled_j, out.spilled_j),
        pick(np.zeros(nxt_c.shape), clip.shortfall_w, zeros),
        pick(np.zeros(nxt_c.shape), clip.curtail_w, zeros),
    )
    nxt_new = nxt.copy()
    nxt_new[bad] = nxt_c[r, j]
    overridden = (nxt_new != nxt) | (new.curtail_w > 0)
    return new, nxt_new, overridden


class _SpeedRate:
    """The engine-speed rate over each step (:class:`PlantOptions`, rpm/s), in grid steps.

    A step allows the whole resolution steps the rate covers over it; a step too short for
    one allows a single one once ``resolution / rate`` seconds have passed since the engine
    speed last changed, so that the rate holds at any time step (at 1 s steps: the thesis'
    ±1000 rpm per step).
    """

    def __init__(self, opts, problem: Plant) -> None:
        step = float(np.min(np.diff(opts.grid)))
        self.unit = int(round(opts.speed_resolution_rpm / step))
        self.steps = opts.reach(problem.dt_s) * self.unit  # grid steps per step
        self.move_time_s = opts.move_time_s
        self.dt = problem.dt_s
        self.window = int(np.max(opts.shifts(1.0)))  # grid steps of the 1 s window

    def reach(self, k: int, since_move: np.ndarray) -> np.ndarray:
        if self.steps[k] > 0:
            return np.full(since_move.shape, self.steps[k], dtype=np.intp)
        due = since_move + self.dt[k] >= self.move_time_s * (1 - 1e-9)
        return np.where(due, self.unit, 0).astype(np.intp)


def _check_run(problem: Plant, strategy, mdt_s: float) -> None:
    """A run needs an engine to manage and a finite, non-negative dwell time."""
    problem.require_apu(f"strategy '{getattr(strategy, 'name', strategy)}'")
    if not (isinstance(mdt_s, (int, float, np.number)) and math.isfinite(mdt_s) and mdt_s >= 0):
        raise ParameterError(
            f"mdt_s (minimum engine dwell time) must be a number >= 0 s, got {mdt_s!r}"
        )


def _use_compiled(strategy, backend: str) -> bool:
    """Whether the run takes the compiled loop (:mod:`ems.strategies._fast_loop`)."""
    if backend not in ("auto", "numpy", "numba"):
        raise ParameterError(f"backend must be auto, numpy or numba, got {backend!r}")
    if backend == "numpy" or not hasattr(strategy, "fast_spec"):
        return False
    from ems.strategies import _fast_loop

    if _fast_loop.AVAILABLE:
        return True
    if backend == "numba":
        raise ParameterError("backend 'numba' needs numba (the 'ems' extra)")
    return False


def _choose(
    problem, strategy, k, soc, index, cand, since_switch, mdt_s, rows, hold=False
) -> np.ndarray:
    """The strategy's command per batch member among the candidates ``cand`` (B, C) at step
    ``k``: feasible ones only, the dwell rule applied, the most charging one when none is.
    Between decisions (``hold``, :meth:`PlantOptions.decisions`) the engine keeps its state
    and speed where that is feasible."""
    # the strategies' view (Plant.predict): the actual step while running; a start judged by
    # the running point it leads to, charged with the start's fuel and cranking energy
    pred = problem.predict(k, soc[:, None], index[:, None], cand)
    ok = pred.feasible
    if mdt_s > 0:
        locked = (since_switch < mdt_s)[:, None] & ((cand > 0) != (index > 0)[:, None])
        ok_dwell = ok & ~locked
        # the dwell rule yields to the SOC floor: released when it leaves nothing feasible
        ok = np.where(ok_dwell.any(axis=1)[:, None], ok_dwell, ok)
    starting = (index == 0)[:, None] & (cand > 0)
    col = strategy.choose(k, soc, index, cand, pred, ok, starting)
    none_ok = ~ok[rows, col]
    if none_ok.any():  # nothing feasible: take the command that charges most
        col = np.where(none_ok, np.argmax(pred.soc_next, axis=1), col)
    if hold:
        keep = (cand == index[:, None]) & ok
        col = np.where(keep.any(axis=1), np.argmax(keep, axis=1), col)
    return cand[rows, col]


def _series_result(
    problem, strategy, series, starts, violations, runtime, mdt_s, overrides, shortfall_w, check
) -> EmsResult:
    """The :class:`EmsResult` of a single run from its recorded series."""
    soc_s, idx_s, fuel_s, papu_s, pbat_s = series
    t = np.concatenate(([0.0], np.cumsum(problem.dt_s)))
    res = EmsResult(
        strategy.name,
        problem.cycle.name,
        t,
        soc_s,
        problem.speed_grid_rpm[idx_s],
        fuel_s,
        papu_s,
        pbat_s,
        problem.apu.engine_torque_nm[idx_s],
        shortfall_w=shortfall_w,
    )
    res.summary = summarize(problem, res, starts, violations, runtime, mdt_s, overrides, check)
    return res


def _simulate_fast(problem, strategy, batch, mdt_s, shifts, keep_series, t0, check, rate, decide):
    """The same loop through the compiled kernel (see :mod:`ems.strategies._fast_loop`)."""
    from ems.strategies import _fast_loop

    kind, params, regen, best = strategy.fast_spec(batch)
    out = _fast_loop.run(
        kind,
        params,
        regen,
        problem.arrays(shifts),
        float(mdt_s),
        int(best),
        bool(keep_series),
        np.ascontiguousarray(rate.steps, np.int64),
        float(rate.move_time_s),
        int(rate.unit),
        int(rate.window),
        np.ascontiguousarray(decide, np.bool_),
    )
    fuel, soc, starts, viol, over, d_steps, d_j, d_max = out[:8]
    s_soc, s_idx, s_fuel, s_papu, s_pbat, s_short = out[8:]
    runtime = time.perf_counter() - t0
    if not keep_series:
        dev = (soc - problem.soc_initial) * 100.0
        return BatchResult(
            fuel, soc, dev, starts, viol, runtime, over, d_steps, d_j / 3600.0, d_max
        )
    if batch != 1:
        raise ParameterError("keep_series needs batch == 1")
    t = np.concatenate(([0.0], np.cumsum(problem.dt_s)))
    idx = s_idx.astype(np.intp)
    res = EmsResult(
        strategy.name,
        problem.cycle.name,
        t,
        s_soc,
        problem.speed_grid_rpm[idx],
        s_fuel,
        s_papu,
        s_pbat,
        problem.apu.engine_torque_nm[idx],
        shortfall_w=s_short,
    )
    res.summary = summarize(
        problem, res, int(starts[0]), int(viol[0]), runtime, mdt_s, int(over[0]), check
    )
    return res


def summarize(
    problem: Plant,
    res: EmsResult,
    starts: int,
    violations: int,
    runtime: float,
    mdt_s: float = 0.0,
    overrides: int = 0,
    check_trace: bool = True,
) -> Summary:
    """The JSON-ready summary of one run.

    Raises :class:`~drivelines.errors.InfeasibleError` when the run's derate (the plant's
    static one plus the run's own, ``res.shortfall_w``) leaves the EPA trace tolerance
    (:meth:`Plant.check_followable`).
    """
    derate = problem.derate(res.shortfall_w, check=check_trace)
    fuel = float(res.fuel_g.sum())
    soc0, soc1 = float(res.soc[0]), float(res.soc[-1])
    e_soc = problem.battery_energy_per_soc_j
    fuel_energy = fuel * problem.q_lhv_j_per_g
    nec = (soc1 - soc0) * e_soc
    cranking_j = starts * problem.start_energy_j
    return Summary(
        {
            "strategy": res.strategy,
            "cycle": res.cycle,
            "fuel_g": fuel,
            "mpg": problem.mpg(fuel),
            "distance_mi": problem.distance_m / 1609.344,
            "soc_initial": soc0,
            "soc_final": soc1,
            "soc_target": float(problem.soc_target),
            "soc_deviation_pct": (soc1 - soc0) * 100.0,
            "soc_min_reached": float(res.soc.min()),
            "soc_max_reached": float(res.soc.max()),
            "engine_starts": starts,
            "engine_on_s": float(np.sum((res.speed_rpm[1:] > 0) * problem.dt_s)),
            "window_violations": violations,
            "net_energy_change_wh": nec / 3600.0,
            "nec_fraction_of_fuel_energy": (abs(nec) / fuel_energy) if fuel_energy > 0 else None,
            "j1711_ok": bool(fuel_energy > 0 and abs(nec) / fuel_energy <= 0.01),
            "cranking_energy_wh": cranking_j / 3600.0,
            "start_fuel_g": starts * problem.start_fuel_g,
            "spilled_regen_wh": spilled_regen_j(problem, res) / 3600.0,
            "overrides": int(overrides),
            # steps the plant corrected the strategy: overrides + the run's own derate
            "interventions": int(overrides)
            + (0 if res.shortfall_w is None else int(np.count_nonzero(res.shortfall_w))),
            **derate,
            "mdt_s": mdt_s,
            "runtime_s": runtime,
            # why mpg and the NEC fraction are null in the JSON of a run burning no fuel
            "fuel_note": ""
            if fuel_energy > 0
            else "no fuel burnt: mpg and nec_fraction_of_fuel_energy do not apply",
        }
    )


def spilled_regen_j(problem: Plant, res: EmsResult) -> float:
    """Regeneration sent to the friction brakes because the SOC was at its ceiling [J].

    The plant's battery step (:meth:`Plant.advance`) replayed along the run (all steps at
    once): the charge that would have taken the SOC above ``soc_max``.
    """
    _, _, _, spilled = problem.advance(
        np.arange(problem.n_steps), res.soc[:-1], res.apu_power_w, res.shortfall_w
    )
    return float(np.sum(spilled))


class PlannedStrategy:
    """Replays a precomputed sequence of engine-speed grid indices (a DP plan).

    At each step the candidate equal to the planned index is taken, or, if it is not
    feasible, the nearest feasible candidate (the loop's fallback applies when none is).
    """

    def __init__(self, name: str, plan_index: np.ndarray):
        self.name = name
        self.plan = np.asarray(plan_index, dtype=np.intp)

    def reset(self, problem: EnergyProblem, batch: int) -> None:
        if self.plan.size != problem.n_steps + 1:
            raise ParameterError(
                f"plan has {self.plan.size} samples, the problem needs {problem.n_steps + 1}"
            )

    def fast_spec(self, batch: int):
        """Kernel kind and inputs for :mod:`ems.strategies._fast_loop` (the plan rides in ``regen``)."""
        from ems.strategies._fast_loop import PLAN_KIND

        planned = np.repeat(self.plan[1:, None].astype(float), batch, axis=1)
        return PLAN_KIND, np.zeros((batch, 1)), planned, 0

    def choose(self, k, soc, index, candidates, predicted, ok, starting):
        from ems.strategies.costs import plan_cost

        distance = plan_cost(candidates, self.plan[k + 1])
        return np.argmin(np.where(ok, distance, np.inf), axis=1)


__all__ = [
    "Strategy",
    "Summary",
    "EmsResult",
    "BatchResult",
    "candidate_shifts",
    "simulate",
    "summarize",
    "spilled_regen_j",
    "PlannedStrategy",
]
