"""Print the key figures of the component models; optionally save their maps as PNG.

Usage::

    python examples/component_maps.py [--plot DIR]

Prints the APU engine (peak efficiency, minimum BSFC and where, optimal operating line), the
APU generator (peak efficiency and where), the Spark EV traction motor built from the FASTSim
2.1.5 record, the Spark EV battery (voltage, energy, resistance, power limits) and the road
load from the ANL coast-down coefficients. ``--plot DIR`` writes ``engine_bsfc.png``,
``generator_efficiency.png``, ``motor_efficiency.png`` and ``battery_ocv_r.png`` into DIR
(matplotlib, Agg backend).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from drivelines.components import (
    BrakeBlending,
    ElectricMachine,
    Engine,
    apu_engine,
    apu_generator,
    load_vehicle_record,
    spark_ev_battery,
)
from drivelines.vehicle.roadload import MPH_TO_MPS, CoastdownRoadLoad

RPM = 2.0 * np.pi / 60.0


def machine_grid(
    em: ElectricMachine, n_speed: int = 220, n_torque: int = 221, generating: bool = False
):
    """Speed/torque grid over the envelope and the efficiency there."""
    w = np.linspace(1.0, em.max_speed_radps, n_speed)
    t_lim = -em.min_torque(w) if generating else em.max_torque(w)
    t = np.linspace(0.0, t_lim.max(), n_torque)
    ww, tt = np.meshgrid(w, t, indexing="ij")
    sign = -1.0 if generating else 1.0
    eta = em.efficiency(ww, sign * tt)
    eta = np.where(tt <= t_lim[:, None] * (1 + 1e-9), eta, np.nan)  # NaN only to blank plots
    return w, t, t_lim, eta


def engine_figures(eng: Engine) -> dict[str, float]:
    w = np.linspace(eng.idle_speed_radps, eng.max_speed_radps, 141)[:, None]
    t = np.linspace(0.0, 1.0, 201)[None, :] * eng.max_torque(w)
    bsfc = eng.bsfc(w, t)
    k = np.unravel_index(np.argmin(bsfc), bsfc.shape)
    return {
        "bsfc_min": float(bsfc[k]),
        "eta_max": float(eng.efficiency(w, t).max()),
        "rpm": float(w[k[0], 0] / RPM),
        "torque": float(t[k]),
        "load": float(t[k] / eng.max_torque(w[k[0], 0])),
    }


def report() -> None:
    eng = apu_engine()
    e = engine_figures(eng)
    print("APU engine (Willans + Chen-Flynn, 1.0 L, 4 cyl)")
    print(
        f"  max torque 112 N m @ 2500 rpm (bmep {float(eng.bmep_from_torque(112.0)):.2f} bar),"
        f" max power {eng.max_power_w / 1e3:.1f} kW"
    )
    print(
        f"  peak efficiency {e['eta_max']:.4f}, min BSFC {e['bsfc_min']:.1f} g/kWh at "
        f"{e['rpm']:.0f} rpm, {e['torque']:.1f} N m ({e['load']:.0%} load), "
        f"Q_LHV {eng.q_lhv_j_per_kg / 1e6:.1f} MJ/kg"
    )
    print(
        "  BSFC at 2500 rpm: "
        + ", ".join(
            f"{tq:.0f} N m {float(eng.bsfc(2500 * RPM, tq)):.0f}" for tq in (10, 30, 60, 90, 110)
        )
        + " g/kWh"
    )
    line = eng.optimal_operating_line(
        np.array([1000, 1500, 2000, 2500, 3000, 3500, 4000, 4500]) * RPM
    )
    print(
        "  optimal operating line: "
        + ", ".join(
            f"{s:.0f} rpm {tq:.0f} N m"
            for s, tq in zip(line.speed_rpm, line.torque_nm, strict=True)
        )
    )
    for p_kw in (10, 20, 30, 40):
        w, t, eta, ok = eng.best_torque_for_power(p_kw * 1e3)
        print(
            f"  best point for {p_kw} kW: {float(w) / RPM:.0f} rpm, {float(t):.1f} N m, "
            f"efficiency {float(eta):.3f}"
        )

    gen = apu_generator()
    w, t, _, eta = machine_grid(gen, generating=True)
    k = np.unravel_index(np.nanargmax(eta), eta.shape)
    print("APU generator (loss model, 325 N m / 70 kW continuous)")
    print(
        f"  peak generating efficiency {np.nanmax(eta):.4f} at {w[k[0]] / RPM:.0f} rpm, "
        f"{t[k[1]]:.0f} N m"
    )
    print(
        f"  efficiency at 1000 rpm / 325 N m: {float(gen.efficiency(1000 * RPM, -325)):.3f};"
        f" 3000 rpm / 100 N m: {float(gen.efficiency(3000 * RPM, -100)):.3f}"
    )

    rec = load_vehicle_record("spark_ev_fastsim")
    mot = ElectricMachine.from_fastsim_row(rec)
    print(f"Traction motor from FASTSim '{rec['Scenario name']}'")
    print(
        f"  {rec['mc_max_kw']} kW, 444 N m, 5000 rpm; efficiency over output-power fraction "
        f"{rec['mc_pwr_out_perc']}:"
    )
    print(f"  {rec['_derived']['mc_eff_array']}")
    for kw in (5, 20, 60, 105):
        p, _ = mot.electrical_power(300.0, kw * 1e3 / 300.0)
        print(f"  {kw:>3} kW shaft -> {float(p) / 1e3:.2f} kW electrical")

    bat = spark_ev_battery()
    print("Spark EV battery (96s2p OCV-R)")
    print(
        f"  {bat.capacity_ah:g} Ah, mean OCV {bat.nominal_voltage_v:.1f} V, "
        f"{bat.energy_wh(0, 1) / 1e3:.2f} kWh total, {bat.energy_wh() / 1e3:.2f} kWh in "
        f"SOC {bat.soc_min:g}-{bat.soc_max:g}; 52 Ah: "
        f"{spark_ev_battery(52.0).energy_wh(0, 1) / 1e3:.2f} kWh"
    )
    print(
        f"  R at SOC 0.5: discharge {float(bat.r_discharge(0.5)) * 1e3:.1f} mOhm, "
        f"charge {float(bat.r_charge(0.5)) * 1e3:.1f} mOhm"
    )
    for soc in (0.1, 0.5, 0.9):
        print(
            f"  SOC {soc}: OCV {float(bat.ocv(soc)):.1f} V, max discharge "
            f"{float(bat.max_discharge_power(soc)) / 1e3:.1f} kW, max charge "
            f"{float(bat.max_charge_power(soc)) / 1e3:.1f} kW"
        )

    road = CoastdownRoadLoad.from_epa(23.3637, 0.3946, 0.01245, 1436.0)
    a, b, c = road.coefficients
    print("Road load (ANL coast-down, thesis Table 5.13)")
    print(
        f"  A {a:.2f} N, B {b:.4f} N/(m/s), C {c:.5f} N/(m/s)^2; at 60 mph "
        f"{float(road.force(60 * MPH_TO_MPS)):.0f} N"
    )
    blend = BrakeBlending.fastsim()
    print(
        "  FASTSim regen fraction at 0/5/10/20 mph: "
        + ", ".join(f"{float(blend.factor(v * MPH_TO_MPS)):.3f}" for v in (0, 5, 10, 20))
    )


def plot(directory: Path) -> list[Path]:
    """Save the component maps as PNG files in ``directory``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory.mkdir(parents=True, exist_ok=True)
    written = []

    eng = apu_engine()
    w = np.linspace(eng.idle_speed_radps, eng.max_speed_radps, 120)
    t = np.linspace(1.0, 115.0, 120)
    ww, tt = np.meshgrid(w, t, indexing="ij")
    bsfc = np.where(tt <= eng.max_torque(ww), eng.bsfc(ww, tt), np.nan)
    line = eng.optimal_operating_line(np.linspace(eng.idle_speed_radps, eng.max_speed_radps, 60))
    fig, ax = plt.subplots(figsize=(7, 4.5))
    cs = ax.contour(
        ww / RPM, tt, bsfc, levels=[245, 250, 260, 275, 300, 350, 400, 500, 700], cmap="viridis_r"
    )
    ax.clabel(cs, fmt="%d", fontsize=7)
    ax.plot(w / RPM, eng.max_torque(w), "k-", lw=1.8, label="max torque")
    ax.plot(line.speed_rpm, line.torque_nm, "k--", lw=1.4, label="max-efficiency line")
    ax.set_xlabel("engine speed [rpm]")
    ax.set_ylabel("torque [N m]")
    ax.set_title("APU engine BSFC [g/kWh] (Willans model)")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    written.append(directory / "engine_bsfc.png")
    fig.savefig(written[-1], dpi=100)
    plt.close(fig)

    for em, title, fname, gen in (
        (
            apu_generator(),
            "APU generator efficiency (generating)",
            "generator_efficiency.png",
            True,
        ),
        (
            ElectricMachine.from_fastsim_row(),
            "Spark EV motor efficiency (FASTSim power-fraction map)",
            "motor_efficiency.png",
            False,
        ),
    ):
        w, t, t_lim, eta = machine_grid(em, generating=gen)
        fig, ax = plt.subplots(figsize=(7, 4.5))
        levels = [0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.88, 0.9, 0.92, 0.93, 0.94, 0.945, 0.95]
        cf = ax.contourf(w / RPM, t, eta.T, levels=levels, cmap="viridis", extend="both")
        fig.colorbar(cf, ax=ax, label="efficiency [-]")
        ax.plot(w / RPM, t_lim, "k-", lw=1.5, label="continuous torque")
        ax.set_xlabel("speed [rpm]")
        ax.set_ylabel("torque magnitude [N m]")
        ax.set_title(title)
        ax.legend(loc="upper right", fontsize=8)
        fig.tight_layout()
        written.append(directory / fname)
        fig.savefig(written[-1], dpi=100)
        plt.close(fig)

    bat = spark_ev_battery()
    soc = np.linspace(0.0, 1.0, 201)
    fig, ax1 = plt.subplots(figsize=(7, 4.2))
    ax1.plot(soc * 100, bat.ocv(soc), "C0-", label="OCV")
    ax1.axhline(bat.v_min, color="C0", ls=":", lw=0.8)
    ax1.axhline(bat.v_max, color="C0", ls=":", lw=0.8)
    ax1.set_xlabel("SOC [%]")
    ax1.set_ylabel("pack OCV [V]", color="C0")
    ax2 = ax1.twinx()
    ax2.plot(soc * 100, bat.r_discharge(soc) * 1e3, "C3-", label="R discharge")
    ax2.plot(soc * 100, bat.r_charge(soc) * 1e3, "C1--", label="R charge")
    ax2.set_ylabel("pack resistance [mOhm]", color="C3")
    ax1.axvspan(bat.soc_min * 100, bat.soc_max * 100, color="0.9", zorder=0)
    ax2.legend(loc="upper center", fontsize=8)
    ax1.set_title("Spark EV battery: OCV and resistance (96s2p)")
    fig.tight_layout()
    written.append(directory / "battery_ocv_r.png")
    fig.savefig(written[-1], dpi=100)
    plt.close(fig)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plot", metavar="DIR", help="directory for the PNG maps")
    args = parser.parse_args(argv)
    report()
    if args.plot:
        for path in plot(Path(args.plot)):
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
