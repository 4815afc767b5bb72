"""examples/mpc_antijerk.py runs as a script (quick grid); its printed figures hold the goals
it claims: zero violations and fallbacks, the MPC's jerk below half the open loop's under the
settling-time budget, the shuffle overshoot gone, the figure written."""

from __future__ import annotations

import re

from _shared import run_example


def _row(out: str, kind: str) -> list[float]:
    m = re.search(rf"^{kind}\s+([\d.]+) m/s3\s+(\d+) ms\s+(\d+) ms\s+(-?[\d.]+) %", out, re.M)
    assert m, out
    return [float(g) for g in m.groups()]


def test_mpc_antijerk_example(tmp_path):
    png = tmp_path / "aj.png"
    out = run_example(
        "mpc_antijerk.py", "--quick", "--budget", "settling_time_s", "--plot", str(png)
    )
    ol, rl, mpc = (_row(out, k) for k in ("open_loop", "rate_limited", "mpc"))
    assert mpc[0] <= 0.5 * ol[0]  # peak jerk halved
    assert mpc[2] <= 1.2 * ol[2]  # settling within the budget
    assert ol[3] > 50.0 and mpc[3] < 5.0  # twist overshoot
    assert "violations 0; fallbacks 0" in out
    assert png.stat().st_size > 10_000
