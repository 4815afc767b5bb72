"""EPA test procedures for a battery electric vehicle: cycle consumption, the 2-cycle label.

The label follows SAE J1634 / EPA practice in simplified form (one full depletion per cycle,
the "multi-cycle test" idea):

1. **Full-depletion test** (:func:`depletion_test`): starting from a full battery
   (``battery.full_soc``: the highest SOC the battery model accepts charge at), the cycle is repeated back to back (backward simulation, SOC carried
   over) until the SOC reaches the end-of-test level (default 5 %, thesis §2.5.3) or the
   vehicle can no longer follow the schedule (battery power at low SOC, the EPA end-of-test
   criterion), whichever comes first. The test ends at that interval; the distance driven is
   the unadjusted range.
2. **Energy from the wall**: the AC energy to recharge from the end-of-test SOC back to full
   (``battery.full_soc``, the same SOC the test started at),
   ``E_AC = E_recharge,DC / charger_eff``; ``E_recharge,DC`` integrates the terminal voltage of
   a CC-CV charge over the charge pushed in, ``Q dSOC / eta_c`` (coulombic efficiency on
   charge). The unadjusted consumption is ``E_AC / distance`` [Wh/mi].
3. **MPGe** = 33 705 Wh/gal / consumption. **Adjusted** = 0.7 x unadjusted (the optional
   derived 5-cycle adjustment factor EPA allows for BEVs); city = UDDS, highway = HWFET.
   **Combined** 55 % city / 45 % highway, harmonic on MPGe (i.e. arithmetic on consumption).
4. **Range** (adjusted): the usable battery energy divided by the adjusted consumption, on a DC
   basis: for each cycle ``range_adj = 0.7 x distance of the full-depletion test``
   (= ``E_usable,DC / (wh_per_mi_dc / 0.7)``); combined range
   ``E_usable / (0.55 c_city + 0.45 c_hwy)`` i.e. ``1 / (0.55 / R_city + 0.45 / R_hwy)``.
   The arithmetic 55/45 mean of the two ranges is reported as well.

Charging losses are reported separately: charger (``E_AC - E_recharge,DC``), coulombic
(``(1/eta_c - 1)`` of the stored charge) and resistive (charging current through ``R_charge``).

**Calibration.** The Spark EV's coulombic efficiency 0.95 is not a measured loss: the thesis
(§2.5.3) found that "an efficiency of 0.95 is needed to match the SOC profile using Coulomb
counting" of a charge-depleting test against the 52 Ah rating. :func:`label` therefore reports
the label also without it (``without_calibration``: coulombic efficiency
:data:`UNCALIBRATED_COULOMBIC_EFF`, everything else unchanged).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from drivelines.cycles import Cycle, load_cycle
from drivelines.errors import ParameterError
from drivelines.sim import SimResult, backward, recharge_energy_wh
from drivelines.units import M_PER_MI, WH_PER_GALLON

__all__ = [
    "ADJUSTMENT_FACTOR",
    "CITY_SHARE",
    "WH_PER_GALLON",
    "UNCALIBRATED_COULOMBIC_EFF",
    "DepletionTest",
    "cycle_consumption",
    "depletion_test",
    "format_label",
    "label",
    "mpge",
]

#: Derived 5-cycle adjustment factor applied to BEV 2-cycle results (EPA).
ADJUSTMENT_FACTOR = 0.7
#: City share of the combined figures (EPA 55/45).
CITY_SHARE = 0.55
#: End-of-test SOC of the full-depletion test (thesis §2.5.3: "until SOC reaches ... 5.0 %").
END_OF_TEST_SOC = 0.05
_MAX_REPEATS = 200
#: Coulombic efficiency of the label "without calibration": a Li-ion cell's charge
#: throughput efficiency is above 0.999 at room temperature (0.999, not 1.0, so that the
#: charge-only loss term of the battery model stays exercised).
UNCALIBRATED_COULOMBIC_EFF = 0.999
#: The label figures repeated under ``without_calibration``.
_CALIBRATION_KEYS = (
    "udds_wh_per_mi",
    "hwfet_wh_per_mi",
    "mpge_city_adj",
    "mpge_highway_adj",
    "mpge_combined_adj",
    "range_mi_adj",
    "range_city_mi_adj",
    "range_highway_mi_adj",
)


def mpge(wh_per_mi: float) -> float:
    """Miles per gallon equivalent for a consumption in Wh/mi (33 705 Wh per gallon)."""
    if not (isinstance(wh_per_mi, (int, float)) and wh_per_mi > 0 and math.isfinite(wh_per_mi)):
        raise ParameterError(f"mpge: consumption must be a finite number > 0, got {wh_per_mi!r}")
    return WH_PER_GALLON / float(wh_per_mi)


def cycle_consumption(vehicle, cycle: Cycle | str, soc_initial: float | None = None) -> dict:
    """One backward run of a cycle: the summary of :func:`drivelines.sim.simulate.backward`.

    ``wh_per_mi`` is battery DC (terminal) energy per mile, ``wh_per_mi_ac`` the energy from
    the wall to restore the initial SOC.
    """
    cyc = load_cycle(cycle) if isinstance(cycle, str) else cycle
    return backward(vehicle, cyc, soc_initial).summary()


@dataclass(frozen=True)
class DepletionTest:
    """Result of :func:`depletion_test` (SI, with units in names where not SI)."""

    cycle: str
    repeats: int  # complete repetitions driven
    distance_mi: float  # unadjusted range
    duration_s: float
    soc_start: float
    soc_end: float
    end_reason: str  # "soc" or the shortfall that ended the test
    end_time_s: float  # time into the last repetition
    dc_energy_wh: float  # battery terminal energy delivered (net)
    recharge_dc_wh: float  # energy into the battery terminals to recharge
    wall_energy_wh: float  # from the wall (AC)
    charger_loss_wh: float
    coulombic_loss_wh: float
    charge_resistive_loss_wh: float
    soc_trace: np.ndarray = field(repr=False)
    time_trace_s: np.ndarray = field(repr=False)

    @property
    def wh_per_mi_dc(self) -> float:
        return self.dc_energy_wh / self.distance_mi

    @property
    def wh_per_mi_ac(self) -> float:
        return self.wall_energy_wh / self.distance_mi

    def to_dict(self) -> dict:
        d = {
            k: getattr(self, k)
            for k in (
                "cycle",
                "repeats",
                "distance_mi",
                "duration_s",
                "soc_start",
                "soc_end",
                "end_reason",
                "end_time_s",
                "dc_energy_wh",
                "recharge_dc_wh",
                "wall_energy_wh",
                "charger_loss_wh",
                "coulombic_loss_wh",
                "charge_resistive_loss_wh",
            )
        }
        d["wh_per_mi_dc"] = self.wh_per_mi_dc
        d["wh_per_mi_ac"] = self.wh_per_mi_ac
        return d


def _truncate(res: SimResult, soc_end: float) -> tuple[int, str]:
    """Index of the last interval of the test inside ``res`` and why it ends there."""
    soc = res.series["soc"]
    below = np.flatnonzero(soc <= soc_end)
    end = int(below[0]) if below.size else None
    reason = "soc"
    for issue in res.issues:
        # the interval before the first shortfall is the last one driven within the schedule
        k = int(np.searchsorted(res.time_s, issue.first_time_s)) - 1
        if end is None or k < end:
            end, reason = max(k, 0), issue.kind
    return (len(soc) - 1 if end is None else end), reason


def _battery_text(vehicle) -> str:
    """``the battery (battery_capacity_ah = 0.001, 0.001 Ah)`` for messages."""
    params = getattr(vehicle, "parameters", {})
    key = next((k for k in ("battery_capacity_ah", "battery_cell_capacity_ah") if k in params), "")
    named = f"{key} = {params[key]:g}, " if key else ""
    return f"the battery ({named}{vehicle.battery.capacity_ah:.4g} Ah)"


def depletion_test(
    vehicle, cycle: Cycle | str, *, soc_start: float | None = None, soc_end: float = END_OF_TEST_SOC
) -> DepletionTest:
    """Repeat a cycle from a full battery until the end-of-test SOC (or a shortfall).

    Parameters
    ----------
    vehicle : Vehicle
    cycle : Cycle or str
        Cycle or cycle name (``"udds"``, ``"hwfet"``, ...).
    soc_start : float, optional
        Initial SOC (default ``battery.full_soc``, a full battery: the highest SOC the battery
        model accepts charge at, and the SOC the recharge returns to).
    soc_end : float, optional
        End-of-test SOC (default 0.05), at least the battery's ``soc_min``.

    Returns
    -------
    DepletionTest
    """
    cyc = load_cycle(cycle) if isinstance(cycle, str) else cycle
    bat = vehicle.battery
    s0 = bat.full_soc if soc_start is None else float(soc_start)
    if not (isinstance(soc_end, (int, float)) and bat.soc_min <= soc_end < s0):
        raise ParameterError(
            f"depletion_test: soc_end must lie in [{bat.soc_min:g}, {s0:g}), got {soc_end!r}"
        )
    if cyc.distance_m <= 0:
        raise ParameterError(f"depletion_test: cycle '{cyc.name}' covers no distance")
    soc = s0
    dist_m = dc_j = 0.0
    duration = 0.0
    socs, times = [np.array([s0])], [np.array([0.0])]
    repeats = 0
    reason, end_time = "soc", 0.0
    for _ in range(_MAX_REPEATS):
        res = backward(vehicle, cyc, soc, strict=False)
        end, reason = _truncate(res, soc_end)
        finished = end < len(res.time_s) - 1 or reason != "soc" or res.soc[-1] <= soc_end
        t = res.time_s[: end + 1]
        v = res.series["speed_mps"][: end + 1]
        p = res.series["battery_power_w"][: end + 1]
        dist_m += float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(t)))
        dc_j += float(np.sum(p[1:] * np.diff(t)))
        socs.append(res.soc[1 : end + 1])
        times.append(duration + t[1:] - t[0])
        duration += float(t[-1] - t[0])
        soc = float(res.soc[end])
        if finished:
            end_time = float(t[-1] - t[0])
            break
        repeats += 1
    else:
        raise ParameterError(
            f"depletion_test: SOC did not reach {soc_end:g} within "
            f"{_MAX_REPEATS} repetitions of '{cyc.name}'"
        )
    if dist_m <= 0:  # range 0 mi: no per-mile figures; say what ended the test
        issue = next((i for i in res.issues if i.kind == reason), None)
        if issue is None or issue.kind == "soc_window":
            why = (
                f"{_battery_text(vehicle)} reaches the end-of-test SOC {soc_end:g} before the "
                f"vehicle moves"
            )
        else:
            why = (
                f"the vehicle cannot follow the cycle from its start ({issue.kind} short by up "
                f"to {issue.max_shortfall:.4g} {issue.unit}, first at t={issue.first_time_s:g} s)"
            )
        raise ParameterError(
            f"depletion_test: on '{cyc.name}' {why}: range 0 mi, no per-mile figures"
        )
    recharge = recharge_energy_wh(vehicle, soc, s0)
    stored = bat.capacity_ah * float(
        np.trapezoid(bat.ocv(np.linspace(soc, s0, 401)), np.linspace(soc, s0, 401))
    )
    coulombic = stored * (1.0 / bat.coulombic_efficiency - 1.0)
    wall = recharge / vehicle.charger_eff
    return DepletionTest(
        cycle=cyc.name,
        repeats=repeats,
        distance_mi=dist_m / M_PER_MI,
        duration_s=duration,
        soc_start=s0,
        soc_end=soc,
        end_reason=reason,
        end_time_s=end_time,
        dc_energy_wh=dc_j / 3600.0,
        recharge_dc_wh=recharge,
        wall_energy_wh=wall,
        charger_loss_wh=wall - recharge,
        coulombic_loss_wh=coulombic,
        charge_resistive_loss_wh=recharge - stored - coulombic,
        soc_trace=np.concatenate(socs),
        time_trace_s=np.concatenate(times),
    )


def label(vehicle, *, soc_end: float = END_OF_TEST_SOC, without_calibration: bool = True) -> dict:
    """EPA 2-cycle label of a BEV: consumption, MPGe (unadjusted and adjusted), range.

    Parameters
    ----------
    vehicle : Vehicle
    soc_end : float, optional
        End-of-test SOC of both depletion tests (default 0.05).
    without_calibration : bool, optional
        Also compute the label with coulombic efficiency :data:`UNCALIBRATED_COULOMBIC_EFF`
        (key ``without_calibration``), the vehicle otherwise unchanged.

    Returns
    -------
    dict
        ``udds_wh_per_mi`` / ``hwfet_wh_per_mi`` (unadjusted, from the wall, the label basis),
        ``*_wh_per_mi_dc`` (battery terminals), ``mpge_city_unadj``, ``mpge_highway_unadj``,
        ``mpge_city_adj``, ``mpge_highway_adj``, ``mpge_combined_adj``, ``range_mi_adj``
        (combined, DC usable energy / adjusted DC consumption), ``range_city_mi_adj``,
        ``range_highway_mi_adj``, ``range_mi_adj_arith``, charging losses, both depletion
        tests, ``calibration`` (what the coulombic efficiency is) and ``without_calibration``
        (the figures of :data:`_CALIBRATION_KEYS` with it replaced, and their change in %).
    """
    city = depletion_test(vehicle, "udds", soc_end=soc_end)
    hwy = depletion_test(vehicle, "hwfet", soc_end=soc_end)
    for test in (city, hwy):
        if test.repeats == 0 and test.end_reason == "soc":
            raise ParameterError(
                f"label: {_battery_text(vehicle)} reaches the end-of-test SOC {soc_end:g} after "
                f"{test.distance_mi:.3g} mi, within the first '{test.cycle}': a label needs at "
                f"least one complete cycle of each test (a larger battery)"
            )
    k = ADJUSTMENT_FACTOR
    c_city, c_hwy = city.wh_per_mi_ac, hwy.wh_per_mi_ac
    mpge_city_adj = k * mpge(c_city)
    mpge_hwy_adj = k * mpge(c_hwy)
    comb_adj = 1.0 / (CITY_SHARE / mpge_city_adj + (1 - CITY_SHARE) / mpge_hwy_adj)
    r_city, r_hwy = k * city.distance_mi, k * hwy.distance_mi
    r_comb = 1.0 / (CITY_SHARE / r_city + (1 - CITY_SHARE) / r_hwy)
    comb_wall = CITY_SHARE * c_city + (1 - CITY_SHARE) * c_hwy
    eta_c = vehicle.battery.coulombic_efficiency
    out = {
        "vehicle": vehicle.name,
        "udds_wh_per_mi": c_city,
        "hwfet_wh_per_mi": c_hwy,
        "udds_wh_per_mi_dc": city.wh_per_mi_dc,
        "hwfet_wh_per_mi_dc": hwy.wh_per_mi_dc,
        "combined_wh_per_mi_adj": comb_wall / k,
        "mpge_city_unadj": mpge(c_city),
        "mpge_highway_unadj": mpge(c_hwy),
        "mpge_city_adj": mpge_city_adj,
        "mpge_highway_adj": mpge_hwy_adj,
        "mpge_combined_adj": comb_adj,
        "range_mi_adj": r_comb,
        "range_mi_adj_arith": CITY_SHARE * r_city + (1 - CITY_SHARE) * r_hwy,
        "range_city_mi_adj": r_city,
        "range_highway_mi_adj": r_hwy,
        "range_city_mi_unadj": city.distance_mi,
        "range_highway_mi_unadj": hwy.distance_mi,
        "usable_dc_energy_wh_udds": city.dc_energy_wh,
        "usable_dc_energy_wh_hwfet": hwy.dc_energy_wh,
        "charger_eff": vehicle.charger_eff,
        "coulombic_eff": eta_c,
        "charging_loss_fraction_udds": 1.0 - city.dc_energy_wh / city.wall_energy_wh,
        "charging_loss_fraction_hwfet": 1.0 - hwy.dc_energy_wh / hwy.wall_energy_wh,
        "soc_start": city.soc_start,
        "soc_end_of_test": soc_end,
        "tests": {"udds": city.to_dict(), "hwfet": hwy.to_dict()},
        "basis": (
            "consumption: AC energy to recharge after a full-depletion test divided by "
            "its distance; adjusted = 0.7 x unadjusted MPGe; combined 55/45 harmonic; "
            "range = DC usable energy / adjusted DC consumption"
        ),
        "calibration": {
            "coulombic_eff": eta_c,
            "kind": "calibration" if eta_c < UNCALIBRATED_COULOMBIC_EFF else "none",
            "note": (
                "coulombic efficiency on every charge; for the Spark EV 0.95 is the thesis' "
                "fit of a Coulomb-counted SOC trace to the 52 Ah rating (§2.5.3), not a "
                "measured loss"
            ),
        },
    }
    if without_calibration:
        free = label(
            vehicle.with_params(coulombic_eff=UNCALIBRATED_COULOMBIC_EFF),
            soc_end=soc_end,
            without_calibration=False,
        )
        out["without_calibration"] = {
            "coulombic_eff": UNCALIBRATED_COULOMBIC_EFF,
            **{key: free[key] for key in _CALIBRATION_KEYS},
            "change_pct": {key: 100.0 * (free[key] / out[key] - 1.0) for key in _CALIBRATION_KEYS},
        }
    return out


def format_label(out: dict) -> str:
    """Plain-text label of a :func:`label` result (the ``ems label`` output)."""
    lines = [
        f"EPA 2-cycle label, {out['vehicle']} (full-depletion tests from SOC "
        f"{out['soc_start']:.4f} to {out['soc_end_of_test']:.2f})",
        f"  UDDS   {out['udds_wh_per_mi']:6.1f} Wh/mi from the wall "
        f"({out['udds_wh_per_mi_dc']:.1f} DC)   {out['mpge_city_unadj']:6.1f} MPGe "
        f"unadjusted, {out['mpge_city_adj']:6.1f} adjusted",
        f"  HWFET  {out['hwfet_wh_per_mi']:6.1f} Wh/mi from the wall "
        f"({out['hwfet_wh_per_mi_dc']:.1f} DC)   {out['mpge_highway_unadj']:6.1f} MPGe "
        f"unadjusted, {out['mpge_highway_adj']:6.1f} adjusted",
        f"  combined {out['mpge_combined_adj']:.1f} MPGe adjusted; range "
        f"{out['range_mi_adj']:.1f} mi adjusted (city {out['range_city_mi_adj']:.1f}, "
        f"highway {out['range_highway_mi_adj']:.1f})",
        f"  charging losses {100 * out['charging_loss_fraction_udds']:.1f} % of the wall "
        f"energy (charger efficiency {out['charger_eff']:.2f}, coulombic "
        f"{out['coulombic_eff']:.3g})",
    ]
    free = out.get("without_calibration")
    if free is not None and out["calibration"]["kind"] == "calibration":
        d = free["change_pct"]
        lines.append(
            f"  without the calibration (coulombic efficiency {free['coulombic_eff']:g} "
            f"instead of the calibrated {out['coulombic_eff']:g}): {free['mpge_city_adj']:.1f} / "
            f"{free['mpge_highway_adj']:.1f} / {free['mpge_combined_adj']:.1f} MPGe adjusted "
            f"({d['mpge_city_adj']:+.1f} / {d['mpge_highway_adj']:+.1f} / "
            f"{d['mpge_combined_adj']:+.1f} %), range {free['range_mi_adj']:.1f} mi "
            f"({d['range_mi_adj']:+.1f} %)"
        )
    return "\n".join(lines)
