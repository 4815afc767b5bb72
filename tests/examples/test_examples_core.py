"""The driveline examples run as scripts and print what they promise."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_driveline_dsl_example(tmp_path):
    png = tmp_path / "step.png"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "driveline_dsl.py"), "--plot", str(png)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "states ('w_ice', 'w_wh', 'dtheta_ds')" in proc.stdout
    assert "states ('w_ice', 'w_em2', 'w_wh', 'dtheta_ds')" in proc.stdout  # clutch open
    assert "observable: NO" in proc.stdout  # the open-clutch engine speed
    assert png.stat().st_size > 10_000


def test_bench_compile_runs_and_meets_goals():
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "bench_compile.py"), "--repeat", "1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "compile hybrid_p0p4" in proc.stdout
    for name in (
        "two_speed_ev",
        "p2_six_speed",
        "awd_dual_motor",
        "prius_two_planetary",
        "volt_like",
    ):  # the issue-8 topologies: numeric verdict equals the exact one
        line = next(r for r in proc.stdout.splitlines() if r.startswith(name))
        assert " yes " in line, line


def test_topology_tour_example(tmp_path):
    """The five issue-8 topologies: numeric and exact verdicts agree in every named mode, the
    TOML round trip gives the same model, each is drawn."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "topology_tour.py"), "--draw", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert out.count("exact agrees: yes") == 9 and "exact agrees: NO" not in out
    assert out.count("round trip gives the same model: yes") == 5
    assert "[ev2] 5 states" in out and "O 3/5 (unobservable: w_ice, w_mg1)" in out  # volt ev1
    assert "8 of 8 mode combinations compile" in out
    for name in (
        "two_speed_ev",
        "p2_six_speed",
        "awd_dual_motor",
        "prius_two_planetary",
        "volt_like",
    ):
        assert (tmp_path / f"{name}.svg").stat().st_size > 5_000
