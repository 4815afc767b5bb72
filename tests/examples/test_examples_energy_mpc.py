"""The energy-MPC example runs on a cycle piece and prints a consistent comparison."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_energy_mpc_example(tmp_path):
    png = tmp_path / "mpc.png"
    proc = subprocess.run(
        [
            sys.executable,
            str(ROOT / "examples" / "energy_mpc.py"),
            "--seconds",
            "300",
            "--horizons",
            "10",
            "--soc-grid",
            "300",
            "--plot",
            str(png),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    rows = {}
    for line in proc.stdout.splitlines():
        m = re.match(
            r"(mpc 10s perfect|mpc 10s noisy|recms|ecms)\s+([\d.]+)\s+([+-][\d.]+)\s+([\d.]+)\s+"
            r"([\d.]+)\s+(\d+)\s+(\S+)",
            line,
        )
        if m:
            rows[m.group(1)] = m.groups()[1:]
    assert set(rows) == {"mpc 10s perfect", "mpc 10s noisy", "recms", "ecms"}, proc.stdout
    for fuel, _dev, dp_at_soc, ratio, _starts, _solve in rows.values():
        assert float(fuel) >= float(dp_at_soc) - 1e-6 and float(ratio) >= 0.999
    assert float(rows["mpc 10s perfect"][5]) > 0  # a solve time per decision
    assert rows["recms"][5] == "-"
    assert "saved" in proc.stdout and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
