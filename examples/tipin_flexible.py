"""Tip-in and tip-out on the flexible generic driveline: the shuffle mode in the time domain.

The template ``generic_flexible`` (mover -> clutch -> 5-speed box in 1st -> final drive ->
driveshaft k_ds = 6000 N·m/rad, c_ds = 30 N·m·s/rad -> wheel) is simulated as a bare topology
(no vehicle, no road load) with an exact zero-order hold: the mover torque steps 0 -> 150 N·m
at t = 0.5 s and back to 0 at t = 4.5 s. Printed: the shuffle mode from ``model.modal()``, the
shuffle frequency seen in the shaft twist, the peak vehicle acceleration and jerk, and the
twist overshoot over its quasi-static value.

Run: ``python examples/tipin_flexible.py [--plot out.png]``.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from scipy.signal import find_peaks

from drivelines.model import templates

TORQUE_NM = 150.0
T_TIP_IN_S, T_TIP_OUT_S, T_END_S, DT_S = 0.5, 4.5, 7.0, 1e-3


def tip_in(params=None) -> dict:
    """Simulate the tip-in/tip-out and return the figures (SI units) and the response."""
    model = templates.get("generic_flexible").compile()
    shuffle = model.modal(params).shuffle
    t = np.round(np.arange(0.0, T_END_S + DT_S / 2, DT_S), 9)
    u = np.where((t >= T_TIP_IN_S) & (t < T_TIP_OUT_S), TORQUE_NM, 0.0)
    res = model.simulate(t, u, params=params)
    nm = model.numeric(params)
    r_wh = nm.parameters["r_wh"]
    d = nm.mass_matrix.shape[0]
    wheel = nm.speed_map["wh"]
    accel = r_wh * res.acceleration("wh")  # m/s²
    # exact one-sided jerk: d/dt (w_wh') = wheel . (A x' + B u') with u' = 0 between samples
    jerk = r_wh * (res.xdot @ nm.A.T)[:, :d] @ wheel  # m/s³
    twist = res["dtheta_ds"]
    hold = (t >= T_TIP_IN_S) & (t < T_TIP_OUT_S)
    # quasi-static twist: the mean over the last two damped periods of the hold
    window = hold & (t >= T_TIP_OUT_S - 2.0 / shuffle.damped_frequency_hz)
    twist_qs = float(np.mean(twist[window]))
    peaks, _ = find_peaks(twist[hold])  # interior maxima of the hold only
    t_hold = t[hold]
    f_seen = (len(peaks) - 1) / (t_hold[peaks[-1]] - t_hold[peaks[0]])
    zeta = shuffle.damping_ratio
    return {
        "model": model,
        "shuffle": shuffle,
        "response": res,
        "accel": accel,
        "jerk": jerk,
        "twist": twist,
        "f_seen_hz": f_seen,
        "n_peaks": len(peaks),
        "peak_accel": float(np.max(accel)),
        "accel_qs": float(np.mean(accel[window])),
        "peak_jerk": float(np.max(np.abs(jerk))),
        "twist_peak": float(np.max(twist[hold])),
        "twist_qs": twist_qs,
        "overshoot_pct": 100.0 * (float(np.max(twist[hold])) - twist_qs) / twist_qs,
        "overshoot_2nd_order_pct": 100.0 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)),
        "twist_min_after": float(np.min(twist[t >= T_TIP_OUT_S])),
    }


def plot(out: dict, path: str) -> None:
    """Wheel speed, vehicle acceleration and shaft twist over time, written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drivelines.fileio import write_atomic

    res = out["response"]
    fig, axes = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True)
    axes[0].plot(res.t, res.speed("wh"))
    axes[0].set_ylabel("wheel speed [rad/s]")
    axes[1].plot(res.t, out["accel"])
    axes[1].axhline(out["accel_qs"], ls=":", c="grey")
    axes[1].set_ylabel("vehicle accel. [m/s²]")
    axes[2].plot(res.t, 1e3 * out["twist"])
    axes[2].axhline(1e3 * out["twist_qs"], ls=":", c="grey")
    axes[2].set_ylabel("shaft twist [mrad]")
    axes[2].set_xlabel("time [s]")
    s = out["shuffle"]
    axes[0].set_title(
        f"generic_flexible, 1st gear: tip-in 0 -> {TORQUE_NM:g} N·m and tip-out; "
        f"shuffle {s.frequency_hz:.2f} Hz, zeta {s.damping_ratio:.3f}",
        fontsize=9,
    )
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    write_atomic(path, lambda fh: fig.savefig(fh, format="png", dpi=110), binary=True)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plot", help="save the figure (PNG) here")
    args = ap.parse_args(argv)
    out = tip_in()
    m, s = out["model"], out["shuffle"]
    print(f"model {m.name} (gear 1): states {', '.join(m.states)}")
    print(
        f"shuffle mode: f_n = {s.frequency_hz:.6f} Hz (w_n = {s.omega_n_rad_s:.6f} rad/s), "
        f"zeta = {s.damping_ratio:.6f}, f_d = {s.damped_frequency_hz:.6f} Hz  [{s.name}]"
    )
    print(
        f"tip-in 0 -> {TORQUE_NM:g} N·m at t = {T_TIP_IN_S:g} s, tip-out at "
        f"t = {T_TIP_OUT_S:g} s (exact zero-order hold, dt = {DT_S * 1e3:g} ms, no road load)"
    )
    print(
        f"shuffle frequency seen in the twist: {out['f_seen_hz']:.4f} Hz ({out['n_peaks']} peaks)"
    )
    print(
        f"peak vehicle acceleration: {out['peak_accel']:.4f} m/s^2 "
        f"(quasi-static {out['accel_qs']:.4f} m/s^2)"
    )
    print(f"peak jerk: {out['peak_jerk']:.4f} m/s^3")
    print(
        f"shaft twist: peak {out['twist_peak']:.6f} rad, quasi-static {out['twist_qs']:.6f} rad, "
        f"overshoot {out['overshoot_pct']:.2f} % (second-order estimate "
        f"{out['overshoot_2nd_order_pct']:.2f} %)"
    )
    print(f"after tip-out: twist reaches {out['twist_min_after']:.6f} rad")
    if args.plot:
        plot(out, args.plot)
        print("saved", args.plot)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
