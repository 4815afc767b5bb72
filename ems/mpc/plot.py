"""Figure of the anti-jerk comparison: request, motor torque, shaft torque, twist, acceleration
and jerk of the three controllers (matplotlib, written through drivelines.fileio)."""

from __future__ import annotations

__all__ = ["plot_antijerk"]

_LABELS = {"open_loop": "open-loop step", "rate_limited": "rate-limited request", "mpc": "MPC + KF"}


def plot_antijerk(out: dict, path: str) -> None:
    """Six stacked panels over time for :func:`ems.mpc.antijerk.run_antijerk`'s result."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drivelines.fileio import write_atomic
    from drivelines.outputs import picture_format

    runs, pb = out["runs"], out["problem"]
    fig, axes = plt.subplots(5, 1, figsize=(8, 10), sharex=True)
    t0 = runs["open_loop"]["t"]
    axes[0].plot(t0, runs["open_loop"]["request"], "k:", label="driver request")
    for kind, run in runs.items():
        axes[0].plot(run["t"], run["u"], label=_LABELS[kind])
        axes[1].plot(run["t"], run["shaft_torque"], label=_LABELS[kind])
        axes[2].plot(run["t"], 1e3 * run["twist"], label=_LABELS[kind])
        axes[3].plot(run["t"], run["accel"], label=_LABELS[kind])
        axes[4].plot(run["t"], run["jerk"], label=_LABELS[kind])
    names = ("motor torque [N·m]", f"shaft torque T_{pb.shaft} [N·m]", "shaft twist [mrad]",
             "vehicle accel. [m/s²]", "jerk [m/s³]")  # fmt: skip
    for ax, name in zip(axes, names, strict=True):
        ax.set_ylabel(name, fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time [s]")
    sc = pb.scenario
    axes[0].set_title(
        f"{pb.vehicle.name}: tip-in 0 -> {sc.torque_nm:g} N·m at {sc.speed_kph:g} km/h; MPC "
        f"dt {1e3 * sc.dt_s:g} ms, N = {sc.horizon}, {sc.solver}",
        fontsize=9,
    )
    fig.tight_layout()
    fmt = picture_format(path)
    write_atomic(path, lambda fh: fig.savefig(fh, format=fmt, dpi=100), binary=True)
    plt.close(fig)
