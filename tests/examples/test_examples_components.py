"""The component-maps example runs as a script, prints its key figures and writes the PNGs."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_component_maps_example(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "component_maps.py"), "--plot", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    bsfc = float(re.search(r"min BSFC ([\d.]+) g/kWh", out).group(1))
    assert 235 <= bsfc <= 260
    gen = float(re.search(r"peak generating efficiency ([\d.]+)", out).group(1))
    assert abs(gen - 0.95) < 1e-3
    assert "2016 CHEVROLET Spark EV" in out
    assert "[0.84, 0.86, 0.88, 0.9, 0.91, 0.92, 0.94, 0.95, 0.95, 0.94, 0.93]" in out
    assert "96s2p" in out
    for name in (
        "engine_bsfc.png",
        "generator_efficiency.png",
        "motor_efficiency.png",
        "battery_ocv_r.png",
    ):
        png = tmp_path / name
        assert png.stat().st_size > 10_000, name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
