"""The DP as the reference of a causal run: solved to the run's own final SOC.

A causal strategy that ends below the charge-sustaining target has used battery energy the DP
(solved to the target) has not; pricing that difference needs an efficiency for the APU, the
charge path and the battery, and any single number favours one side (issue 10: a correction at
the APU's best efficiency let 14 of 20 000 random R-ECMS parameter sets "beat" the DP). The
comparison here needs no price: the DP is solved to the run's final SOC
(:func:`ems.dp.strategy.run_dp` with ``final_soc``, final SOC in ``[s, s + tol]``), on the same
plant with the same options, and the two fuels are compared directly.
"""

from __future__ import annotations

from typing import Any

from drivelines.errors import InfeasibleError
from ems.dp.strategy import THESIS_SOC_POINTS, run_dp
from ems.strategies.problem import EnergyProblem

__all__ = ["dp_at_final_soc", "compare_with_dp"]


def dp_at_final_soc(
    problem: EnergyProblem,
    soc_final: float,
    soc_points: int = THESIS_SOC_POINTS,
    progress: bool = False,
    final_tol: float = 1.0e-4,
) -> dict[str, Any]:
    """The DP optimum of ``problem`` ending at (or just above) ``soc_final``.

    Parameters
    ----------
    problem : EnergyProblem
    soc_final : float
        The final SOC to reach (a fraction); clipped to the DP's SOC range.
    soc_points : int
        SOC nodes over the charge-sustaining window.
    progress : bool
        Show the DP's progress bar.
    final_tol : float
        Width of the final window ``[soc_final, soc_final + tol]``.

    Returns
    -------
    dict
        ``fuel_g``, ``soc_final``, ``engine_starts``, ``final_soc_window``, ``relaxed_by``
        (0, or ``final_tol`` when the window had to start one tolerance lower), ``solve_s``.
    """
    target = min(max(float(soc_final), problem.soc_min), float(problem.soc_reach_max))
    relaxed = 0.0
    try:
        res = run_dp(problem, soc_points, final_tol, final_soc=target, progress=progress)
    except InfeasibleError:
        # a run can end on the very edge of the reachable set (at the CS level when its last
        # braking begins), which the DP's interpolated level set cannot certify: one
        # tolerance lower
        relaxed = final_tol
        res = run_dp(problem, soc_points, final_tol, final_soc=target - relaxed, progress=progress)
    s = res.summary
    return {
        "fuel_g": float(s["fuel_g"]),
        "soc_final": float(s["soc_final"]),
        "engine_starts": int(s["engine_starts"]),
        "final_soc_window": list(s["dp_final_soc_window"]),
        "relaxed_by": relaxed,
        "solve_s": float(s["dp_solve_s"]),
    }


def compare_with_dp(
    problem: EnergyProblem,
    summary: dict,
    soc_points: int = THESIS_SOC_POINTS,
    progress: bool = False,
) -> dict[str, Any]:
    """A causal run's fuel against the DP solved to the run's final SOC.

    Parameters
    ----------
    problem : EnergyProblem
        The plant the run was made on.
    summary : dict
        The run's summary (``fuel_g``, ``soc_final``).
    soc_points : int
        SOC nodes of the DP over the charge-sustaining window.
    progress : bool
        Show the DP's progress bar.

    Returns
    -------
    dict
        ``dp`` (:func:`dp_at_final_soc`), ``fuel_ratio`` = run fuel / DP fuel (≥ 1 when the DP
        is the lower bound it should be), ``basis``.
    """
    dp = dp_at_final_soc(problem, float(summary["soc_final"]), soc_points, progress)
    fuel = float(summary["fuel_g"])
    out = {
        "dp": dp,
        "fuel_ratio": fuel / dp["fuel_g"] if dp["fuel_g"] > 0 else None,
        "basis": "the DP solved to the run's final SOC (final SOC in [s, s + tol]) on the "
        "same plant with the same options; no SOC correction",
    }
    if out["fuel_ratio"] is None:
        out["fuel_ratio_note"] = (
            f"no ratio: the DP burns no fuel to reach this final SOC (the run burns {fuel:.3g} g)"
        )
    return out
