"""Bad values that used to crash or pass silently: one line, exit 2, nothing run.

(From the reliability review, issue 11: ``--mdt nan``, ``ems tune --seed -1``,
``--param fuel_density_kg_per_l=0``, ``--param i_fd=1e300``.)
"""

from __future__ import annotations

import re

import pytest

from _shared import run_cli
from drivelines import cli as drivelines_cli
from drivelines.errors import ParameterError
from drivelines.model import templates
from ems import cli as ems_cli


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["run", "bevx", "udds", "--strategy", "recms", "--mdt", "nan"],
            "mdt_s .* >= 0 s, got nan",
        ),
        (["run", "bevx", "udds", "--strategy", "ecms", "--mdt", "inf"], "mdt_s .* >= 0 s, got inf"),
        (
            ["run", "bevx", "udds", "--param", "fuel_density_kg_per_l=0"],
            "parameter 'fuel_density_kg_per_l': must be > 0, got 0",
        ),
        (["label", "bevx", "--param", "charger_eff=0"], "parameter 'charger_eff'"),
        (
            ["tune", "bevx", "--seed", "-1", "--pop", "4", "--gens", "1"],
            "seed must be an integer >= 0, got -1",
        ),
    ],
)
def test_ems_rejects_bad_values(capsys, argv, message):
    code, out, err = run_cli(capsys, *argv, main=ems_cli.main)
    assert code == 2
    assert out == ""
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert re.search(message, err), err


def test_overflowing_parameter_is_a_parameter_error(capsys):
    code, out, err = run_cli(
        capsys, "show", "bev", "--param", "i_fd=1e300", main=drivelines_cli.main
    )
    assert code == 2 and out == ""
    assert "overflow" in err and "Traceback" not in err
    assert "i_fd=1e+300" in err  # the message names the parameter that overflows
    with pytest.raises(ParameterError, match=r"\(i_fd=1e\+300\) overflow"):
        templates.get("bev").compile().numeric({"i_fd": 1e300})


def test_standstill_energy_report_has_no_negative_zero(capsys, tmp_path):
    """A standstill cycle's text report: no 'nan' and no '-0 Wh' (a tiny negative rounded)."""
    path = tmp_path / "still.csv"
    path.write_text("time_s,speed_mps\n0,0\n1,0\n2,0\n")
    code, out, err = run_cli(capsys, "run", "spark_ev", str(path), main=ems_cli.main)
    assert code == 0, err
    assert "regenerated 0 Wh" in out
    assert "-0 " not in out and "nan" not in out
