"""The ``drivelines`` command: show, templates; JSON shape; exit code 2 on bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from drivelines.cli import main
from drivelines.model import templates

ROOT = Path(__file__).resolve().parents[2]


def run_cli(capsys, *args):
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("name", list(templates.TEMPLATES))
def test_show_json_for_every_template(capsys, name):
    code, out, err = run_cli(capsys, "show", name, "--json", "--symbolic")
    assert code == 0, err
    data = json.loads(out)
    for key in (
        "states",
        "inputs",
        "outputs",
        "parameters",
        "A",
        "B",
        "H",
        "C",
        "D",
        "controllable",
        "observable",
        "symbolic",
    ):
        assert key in data
    n = len(data["states"])
    assert np.array(data["A"]).shape == (n, n)
    assert np.array(data["B"]).shape == (n, len(data["inputs"]))
    assert np.array(data["H"]).shape == (n, 1)
    # the symbolic strings parse with SymPy and evaluate to the numeric matrices
    subs = {sp.Symbol(k, positive=True): v for k, v in data["parameters"].items()}
    local = {k: sp.Symbol(k, positive=True) for k in data["parameters"]}
    for key in ("A", "B", "H", "C"):
        M = (
            sp.Matrix([[sp.sympify(e, locals=local) for e in row] for row in data["symbolic"][key]])
            if data["symbolic"][key]
            else None
        )
        if M is not None and M.shape[1]:
            np.testing.assert_allclose(
                np.array(M.subs(subs), dtype=float), data[key], rtol=1e-9, atol=1e-15
            )


def test_show_modes_params_outputs(capsys):
    code, out, _ = run_cli(
        capsys,
        "show",
        "generic",
        "--mode",
        "cl=open",
        "--mode",
        "tr=3",
        "--param",
        "m=1500",
        "--output",
        "gm",
        "--json",
    )
    assert code == 0
    data = json.loads(out)
    assert data["states"] == ["w_gm", "w_wh"]
    assert data["parameters"]["m"] == 1500 and data["parameters"]["i_tr"] == 1.4
    assert data["outputs"] == ["v_veh", "w_gm"]
    assert data["controllable"] is False  # nothing drives the wheel with the clutch open


def test_show_text_prints_equations(capsys):
    code, out, _ = run_cli(capsys, "show", "generic_flexible")
    assert code == 0
    assert "dtheta_ds' = n_ds_in_tr*w_tr - w_wh" in out and "n_ds_in_tr = n_fd_tr" in out
    assert "controllable: yes (rank 3 of 3)" in out


def test_show_toml_file(capsys):
    code, out, _ = run_cli(
        capsys, "show", str(ROOT / "examples/topologies/spark_ev.toml"), "--json"
    )
    assert code == 0 and json.loads(out)["inputs"] == ["U_mot"]


def test_show_split_beta_reduction(capsys):
    code, out, _ = run_cli(capsys, "show", "split", "--reduce", "beta", "--json")
    data = json.loads(out)
    assert code == 0 and data["states"] == ["w_wh"] and data["parameters"]["beta"] == 1.0


def test_templates_listing(capsys):
    code, out, _ = run_cli(capsys, "templates", "--json")
    assert code == 0
    assert [t["name"] for t in json.loads(out)] == list(templates.TEMPLATES)


@pytest.mark.parametrize(
    "args, pattern",
    [
        (["show", "spilt"], "unknown template 'spilt' (did you mean 'split'?"),
        (["show", "generic", "--mode", "cl=half"], "mode must be engaged or open"),
        (["show", "generic", "--mode", "cl"], "--mode 'cl': expected BLOCK=STATE or a named mode"),
        (["show", "generic", "--param", "J_gm=-2"], "'J_gm': must be >= 0"),
        (["show", "generic", "--param", "mass=2"], "unknown parameter 'mass'"),
        (["show", "generic", "--output", "fdd"], "unknown block or state 'fdd'"),
        (["show", "missing.toml"], "not found"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, args, pattern):
    code, out, err = run_cli(capsys, *args)
    assert code == 2
    assert out == ""
    assert pattern in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_malformed_toml_via_subprocess(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[blocks.mot\nkind='mover'\n")
    proc = subprocess.run(
        [sys.executable, "-m", "drivelines", "show", str(bad), "--json"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert "malformed TOML" in proc.stderr and "Traceback" not in proc.stderr
