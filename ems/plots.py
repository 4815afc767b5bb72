"""Figures of energy-management results (matplotlib, Agg backend, written atomically in the
format the file suffix names: .png, .pdf or .svg; PNG for ``-`` and devices)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from drivelines.errors import ParameterError


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise ParameterError("plots need matplotlib (the 'plot' extra)") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path) -> None:
    from drivelines.fileio import write_atomic
    from drivelines.outputs import picture_format

    plt = _pyplot()
    fmt = picture_format(path)
    try:
        write_atomic(path, lambda fh: fig.savefig(fh, format=fmt, dpi=100), binary=True)
    finally:
        plt.close(fig)


def plot_run(res, fwd, path) -> None:
    """Schedule and forward speed, motor torque and SOC of a run (``ems run`` without an APU).

    Parameters
    ----------
    res : SimResult
        The backward run (torque and SOC).
    fwd : SimResult
        The forward run against the same schedule (driven speed).
    path : str or path-like
        Picture file (.png, .pdf, .svg), written atomically.
    """
    from drivelines.cycles.cycles import MPS_PER_MPH

    plt = _pyplot()
    fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    t = res.time_s
    ax[0].plot(t, res["speed_ref_mps"] / MPS_PER_MPH, "k-", lw=1.0, label="schedule")
    ax[0].plot(
        fwd.time_s, fwd["speed_mps"] / MPS_PER_MPH, "r--", lw=0.8, label="forward (PI driver)"
    )
    ax[0].set_ylabel("speed [mph]")
    ax[0].legend(loc="upper right", fontsize=8)
    ax[1].plot(t, res["motor_torque_nm"], "b-", lw=0.8)
    ax[1].set_ylabel("motor torque [N·m]")
    ax[2].plot(t, res["soc"], "g-", lw=1.0)
    ax[2].set_ylabel("SOC [-]")
    ax[2].set_xlabel("time [s]")
    ax[0].set_title(f"{res.vehicle} on {res.cycle} (backward)")
    fig.tight_layout()
    _save(fig, path)


def plot_runs(results: Sequence, vehicle, path) -> None:
    """SOC traces and engine speed of one or more runs, plus the engine operating points on
    the APU engine's BSFC map.

    Parameters
    ----------
    results : sequence of EmsResult
    vehicle : Vehicle
        The BEVx (its APU engine draws the map).
    path : str or path-like
        PNG file.
    """
    plt = _pyplot()
    fig = plt.figure(figsize=(11, 7))
    ax_soc = fig.add_subplot(2, 2, (1, 2))
    ax_spd = fig.add_subplot(2, 2, 3)
    ax_map = fig.add_subplot(2, 2, 4)
    for r in results:
        label = f"{r.strategy}: {r.summary['fuel_g']:.0f} g, ΔSOC {r.summary['soc_deviation_pct']:+.4f} %"
        ax_soc.plot(r.time_s, 100 * r.soc, lw=1.0, label=label)
        ax_spd.plot(r.time_s, r.speed_rpm, lw=0.8, label=r.strategy)
    ax_soc.set_ylabel("SOC [%]")
    ax_soc.set_xlabel("time [s]")
    ax_soc.legend(fontsize=8)
    ax_soc.set_title(f"{results[0].cycle}: SOC")
    ax_spd.set_ylabel("engine speed [rpm]")
    ax_spd.set_xlabel("time [s]")
    engine = vehicle.apu.engine
    w = np.linspace(engine.idle_speed_radps, engine.max_speed_radps, 80)
    t_max = engine.max_torque(w)
    T = np.linspace(0.0, 1.0, 60)[:, None] * t_max[None, :]
    W = np.broadcast_to(w, T.shape)
    bsfc = engine.bsfc(W, T)
    rpm = W * 30 / np.pi
    cs = ax_map.contour(
        rpm,
        T,
        np.where(T > 0.05 * t_max.max(), bsfc, np.nan),
        levels=[240, 250, 260, 280, 300, 350, 400, 500],
        linewidths=0.7,
    )
    ax_map.clabel(cs, fontsize=7, fmt="%d")
    ax_map.plot(w * 30 / np.pi, t_max, "k-", lw=1.2, label="max torque")
    for r in results:
        on = r.engine_torque_nm > 0
        ax_map.plot(
            r.speed_rpm[on],
            r.engine_torque_nm[on],
            "o",
            ms=3,
            alpha=0.6,
            label=f"{r.strategy} operating points",
        )
    ax_map.set_xlabel("engine speed [rpm]")
    ax_map.set_ylabel("engine torque [N·m]")
    ax_map.set_title("BSFC [g/kWh] and operating points")
    ax_map.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    _save(fig, path)


def plot_pareto(
    fuel_g: np.ndarray, soc_dev_pct: np.ndarray, chosen: Sequence[bool], path, title: str = ""
) -> None:
    """Pareto front of a tuning run: fuel against |final SOC deviation|."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    fuel_g, dev = np.asarray(fuel_g, float), np.abs(np.asarray(soc_dev_pct, float))
    mask = np.asarray(chosen, bool)
    ax.scatter(dev[~mask], fuel_g[~mask], s=10, c="0.6", label="population")
    ax.scatter(dev[mask], fuel_g[mask], s=18, c="r", label="within 0.01 % SOC")
    ax.set_xscale("symlog", linthresh=1e-3)
    ax.set_xlabel("|final SOC deviation| [%]")
    ax.set_ylabel("fuel [g]")
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)
