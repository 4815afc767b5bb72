"""The energy-MPC example runs on a cycle piece and prints a consistent comparison."""

from __future__ import annotations

import re

from _shared import run_example


def test_energy_mpc_example(tmp_path):
    png = tmp_path / "mpc.png"
    out = run_example(
        "energy_mpc.py", "--seconds", "300", "--horizons", "10", "--soc-grid", "300",
        "--plot", str(png), cwd=tmp_path,
    )  # fmt: skip
    rows = {}
    for line in out.splitlines():
        m = re.match(
            r"(mpc 10s perfect|mpc 10s noisy|recms|ecms)\s+([\d.]+)\s+([+-][\d.]+)\s+([\d.]+)\s+"
            r"([\d.]+)\s+(\d+)\s+(\S+)",
            line,
        )
        if m:
            rows[m.group(1)] = m.groups()[1:]
    assert set(rows) == {"mpc 10s perfect", "mpc 10s noisy", "recms", "ecms"}, out
    for fuel, _dev, dp_at_soc, ratio, _starts, _solve in rows.values():
        assert float(fuel) >= float(dp_at_soc) - 1e-6 and float(ratio) >= 0.999
    assert float(rows["mpc 10s perfect"][5]) > 0  # a solve time per decision
    assert rows["recms"][5] == "-"
    assert "saved" in out and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
