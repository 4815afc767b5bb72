"""examples/tipin_flexible.py runs as a script; its numbers agree with modal() and hand checks."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drivelines.model import templates

ROOT = Path(__file__).resolve().parents[2]


def number(pattern: str, text: str) -> float:
    match = re.search(pattern, text)
    assert match, f"{pattern!r} not in output:\n{text}"
    return float(match.group(1))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    png = tmp_path_factory.mktemp("tipin") / "tipin.png"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "tipin_flexible.py"), "--plot", str(png)],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout, png


def test_prints_the_shuffle_mode_of_modal(run):
    out, _ = run
    shuffle = templates.get("generic_flexible").compile().modal().shuffle
    assert number(r"f_n = ([\d.]+) Hz", out) == pytest.approx(shuffle.frequency_hz, abs=1e-6)
    assert number(r"w_n = ([\d.]+) rad/s", out) == pytest.approx(shuffle.omega_n_rad_s, abs=1e-6)
    assert number(r"zeta = ([\d.]+)", out) == pytest.approx(shuffle.damping_ratio, abs=1e-6)
    f_d = number(r"f_d = ([\d.]+) Hz", out)
    assert f_d == pytest.approx(shuffle.damped_frequency_hz, abs=1e-6)
    assert "[shuffle: w_tr against w_wh (shaft ds)]" in out
    # the oscillation in the simulated twist has the modal damped frequency
    assert number(r"seen in the twist: ([\d.]+) Hz", out) == pytest.approx(f_d, rel=1e-3)


def test_tip_in_figures_against_hand_checks(run):
    out, png = run
    p = templates.get("generic_flexible").compile().parameters
    ratio = p["i_tr"] * p["i_fd"]
    J1 = (p["J_gm"] * p["i_tr"] ** 2 + p["J_tr"]) * p["i_fd"] ** 2 + p["J_fd"]
    J2 = p["J_wh"] + p["m"] * p["r_wh"] ** 2
    torque = 150.0 * ratio  # at the driveshaft, N·m
    # rigid-body split (friction neglected): shaft torque accelerates the wheel side
    twist_qs = torque * J2 / (J1 + J2) / p["k_ds"]
    accel_qs = p["r_wh"] * torque / (J1 + J2)
    assert number(r"quasi-static ([\d.]+) rad", out) == pytest.approx(twist_qs, rel=5e-3)
    assert number(r"\(quasi-static ([\d.]+) m/s\^2\)", out) == pytest.approx(accel_qs, rel=5e-3)
    zeta = number(r"zeta = ([\d.]+)", out)
    overshoot = number(r"overshoot ([\d.]+) %", out)
    assert overshoot == pytest.approx(
        100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), abs=1.0
    )
    assert number(r"estimate ([\d.]+) %", out) == pytest.approx(87.99, abs=0.01)
    peak_twist = number(r"peak ([\d.]+) rad", out)
    assert peak_twist == pytest.approx(twist_qs * (1 + overshoot / 100), rel=5e-3)
    # peak jerk: an independent finite difference of the simulated acceleration
    model = templates.get("generic_flexible").compile()
    t = np.round(np.arange(0.0, 7.0 + 1e-4, 2e-4), 9)
    res = model.simulate(t, np.where((t >= 0.5) & (t < 4.5), 150.0, 0.0))
    accel = p["r_wh"] * res.acceleration("wh")
    jerk_fd = np.abs(np.diff(accel) / np.diff(t)).max()
    peak_jerk = number(r"peak jerk: ([\d.]+) m/s\^3", out)
    assert peak_jerk == pytest.approx(jerk_fd, rel=2e-3)
    assert peak_jerk == pytest.approx(
        accel_qs * 2 * math.pi * number(r"f_n = ([\d.]+)", out), rel=0.05
    )  # a_qs w_n for a lightly damped 2nd order
    assert number(r"peak vehicle acceleration: ([\d.]+)", out) == pytest.approx(
        accel.max(), rel=1e-3
    )
    assert number(r"twist reaches (-[\d.]+) rad", out) < 0  # tip-out reverses the shaft
    assert png.stat().st_size > 20_000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
