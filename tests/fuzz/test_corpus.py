"""The regression corpus of issue 11: every case the issue lists (and every new failure the fuzz
suite found, ``/work/wt/FUZZ_FINDINGS.md``), each with its expected answer.

Each :class:`Case` is run in-process in a fresh temporary directory and must (a) keep the
contract (:mod:`contract`) and (b) give its expected answer: ``message`` (exit 2 and a regex on
the stderr line), ``check`` (exit 0 and a property of the JSON / the directory), or both
(``either``: whichever the fix chose, the answer must be the good one).

The cases that still fail on ``main`` carry ``open=True`` and the owner's name: they are
``xfail(strict=True)`` while the owner is in :data:`known.PENDING`. After merging a helper's
branch, remove its name there (the one place to flip); a case still failing then shows.
"""

from __future__ import annotations

import json
import os
import pickle
import re
import stat
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import inputs
import pytest
from contract import assert_contract
from known import PENDING

from drivelines import cli as drivelines_cli
from ems import cli as ems_cli

MAINS = {"ems": ems_cli.main, "drivelines": drivelines_cli.main}
TRIP = inputs.short_trip(300, 20.0)
FILES = {
    "trip.csv": TRIP,
    "hill.csv": inputs.climb(seconds=200),
    "three.csv": inputs.three_hour_steps(),
    "still.csv": inputs.standstill(),
    "down.csv": inputs.short_trip(36, 15.0, -0.3),
}


@dataclass(frozen=True)
class Case:
    """One corpus case: ``cli argv`` in a directory holding ``files``."""

    id: str
    owner: str
    argv: tuple[str, ...]
    message: str | None = None  # exit 2 with this regex on stderr
    check: Callable | None = None  # exit 0 with check(data, cwd, outcome) -> problem or None
    cli: str = "ems"
    files: dict = field(default_factory=dict)
    setup: Callable | None = None  # setup(cwd) before the run (symlinks, devices, pickles)
    always: Callable | None = None  # always(cwd, outcome) -> problem or None, on either exit
    open: bool = False  # fails on main (until the owner's branch is merged)
    timeout_s: float = 60.0

    def param(self):
        marks = []
        if self.open and self.owner in PENDING:
            marks.append(pytest.mark.xfail(strict=True, reason=f"issue 11: {self.owner}"))
        return pytest.param(self, id=self.id, marks=marks)


# -- properties of a good exit 0 -----------------------------------------------------------------
def _json(outcome):
    try:
        return json.loads(outcome.out)
    except ValueError:
        return None


def derate_reported(data, cwd, outcome):
    """SOC held inside the window (the contract checks it); the shortfall is reported."""
    if not (data.get("derated_wh", 0) > 0 or data.get("trace_note")):
        return "exit 0 without a reported derate/shortfall"
    return None


def no_dash_file(data, cwd, outcome):
    if (cwd / "-").exists():
        return "a file named '-' was created"
    if "time_s" not in outcome.out:
        return "the CSV did not go to standard output"
    return None


def symlink_kept(data, cwd, outcome):
    if not (cwd / "link.csv").is_symlink():
        return "the symlink was replaced by a regular file"
    if not (cwd / "real" / "target.csv").read_text().startswith("time_s"):
        return "the symlink's target was not written"
    return None


def pdf_written(data, cwd, outcome):
    if not (cwd / "x.pdf").read_bytes().startswith(b"%PDF"):
        return "x.pdf does not hold PDF bytes"
    return None


def top_speed_physical(data, cwd, outcome):
    if not data["top_speed_kph"] < 250:
        return f"top speed {data['top_speed_kph']:.0f} km/h"
    return None


def listing_has_good(data, cwd, outcome):
    if not any(r.get("name") == "good" for r in data):
        return "the good user cycle is missing from the listing"
    return None


def good_cycle_listed(cwd, outcome):
    """The listing is not broken by a bad file: the good user cycle is printed either way."""
    return None if "good" in outcome.out else "the good user cycle is not listed"


def finite_label(data, cwd, outcome):
    return None  # the contract's finite-number check is the property


def tune_in_window(data, cwd, outcome):
    bad = {k: r["window_violations"] for k, r in data["results"].items() if r["window_violations"]}
    return f"chosen set violates the window: {bad}" if bad else None


# -- setups ---------------------------------------------------------------------------------------
def _symlink(cwd: Path) -> None:
    (cwd / "real").mkdir()
    (cwd / "real" / "target.csv").write_text("")
    (cwd / "link.csv").symlink_to(cwd / "real" / "target.csv")


def _device(cwd: Path) -> None:
    if os.geteuid() != 0:
        pytest.skip("needs root to make a character device (mknod)")
    os.mknod(cwd / "full", stat.S_IFCHR | 0o666, os.makedev(1, 7))  # a private /dev/full


class _Touch:
    """A pickle payload: unpickling it creates ``path`` (a harmless stand-in for any code)."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self):
        return (Path.touch, (self.path,))


def _evil_checkpoint(cwd: Path) -> None:
    (cwd / "ckpt.pkl").write_bytes(pickle.dumps(_Touch(cwd / "PWNED")))


def _cycle_dir(cwd: Path) -> None:
    (cwd / "user").mkdir()
    (cwd / "user" / "good.csv").write_text(TRIP)
    (cwd / "user" / "bad.csv").write_text("time_s;speed_mps\n0;0\n1;1\n")


RUN = ("run", "bevx")
SHORT_TUNE = ("--pop", "4", "--gens", "1", "--check-cycles", "", "--cycles", "trip.csv")
CASES = [
    # -- Wrong results: SOC window (window) -------------------------------------------------------
    *(
        Case(
            f"soc-hill-{s}",
            "window",
            (*RUN, "hill.csv", "--strategy", s, "--json", "--csv", "out.csv"),
            message=r"(?i)infeasib|short",
            check=derate_reported,
            open=True,
        )
        for s in ("recms", "ecms", "rule")
    ),
    Case(
        "soc-aux-60kw",
        "window",
        (*RUN, "trip.csv", "--param", "aux_w=60000", "--json"),
        message=r"(?i)infeasib|short|aux_w",
        check=derate_reported,
        open=True,
    ),
    Case(
        "soc-capacity-0.01ah",
        "window",
        (*RUN, "trip.csv", "--param", "battery_capacity_ah=0.01", "--json"),
        message=r"(?i)infeasib|short|battery_capacity_ah",
        check=derate_reported,
        open=True,
    ),
    Case(
        "soc-3600s-steps",
        "window",
        (*RUN, "three.csv", "--json"),
        message=r"(?i)infeasib|short|step",
        check=derate_reported,
        open=True,
    ),
    Case(
        "soc-start-at-floor",
        "window",
        (
            *RUN,
            "trip.csv",
            "--soc0",
            "0.05",
            "--target-soc",
            "0.06",
            "--strategy",
            "rule",
            "--json",
        ),
        check=lambda d, c, o: None,
        open=True,
    ),
    Case(
        "soc-rule-never-starts",
        "window",
        (*RUN, "trip.csv", "--strategy", "rule", "--set", "soc_on=0", "--json"),
        r"(?i)infeasib|short|soc_on",
        check=lambda d, c, o: None,
        open=True,
    ),
    Case(
        "tune-picks-violating-set",
        "window",
        ("tune", "bevx", *SHORT_TUNE[:-1], "hill.csv", "--json"),
        message=r"(?i)infeasib|short|window|unreachable",
        check=tune_in_window,
    ),
    # F3: no fuel burnt -> "inf mpg", JSON nulls
    Case("zero-fuel-mpg", "window", (*RUN, "down.csv"), check=lambda d, c, o: None, open=False),
    Case(
        "zero-fuel-mpg-json",
        "window",
        (*RUN, "down.csv", "--json"),
        check=lambda d, c, o: None,
        open=True,
    ),
    Case(
        "zero-fuel-vs-dp-ratio",
        "window",
        (
            *RUN,
            "c5.csv",
            "--strategy",
            "ecms",
            "--vs-dp",
            "--soc-grid",
            "200",
            "--param",
            "aux_w=0",
            "--json",
        ),
        check=lambda d, c, o: None,
        files={"c5.csv": inputs.short_trip(5, 5.0, -0.05, 0.5)},
        open=True,
    ),
    # -- Wrong results: strategy settings are checked (window; fixed before issue 11) ------------
    Case("set-r_dis-nan", "window", (*RUN, "trip.csv", "--set", "r_dis=nan"), r"r_dis.*domain"),
    Case("set-r_dis-negative", "window", (*RUN, "trip.csv", "--set", "r_dis=-5"), r"r_dis.*domain"),
    Case(
        "set-soc_on-nan",
        "window",
        (*RUN, "trip.csv", "--strategy", "rule", "--set", "soc_on=nan"),
        r"soc_on.*domain",
    ),
    Case(
        "set-s_dis-inf",
        "window",
        (*RUN, "trip.csv", "--strategy", "ecms", "--set", "s_dis=inf"),
        r"s_dis.*domain",
    ),
    Case("mdt-nan", "window", (*RUN, "trip.csv", "--strategy", "recms", "--mdt", "nan"), r"mdt"),
    Case("mdt-inf", "window", (*RUN, "trip.csv", "--strategy", "ecms", "--mdt", "inf"), r"mdt"),
    # -- Wrong results: parameters (limits) -------------------------------------------------------
    Case(
        "perf-negative-road-a",
        "limits",
        ("perf", "spark_ev", "--param", "road_a_lbf=-1000", "--json"),
        r"road_a_lbf",
        top_speed_physical,
        cli="drivelines",
        open=True,
    ),
    Case(
        "standstill-nan-wh-per-mi",
        "limits",
        ("run", "spark_ev", "still.csv"),
        r"(?i)distance|standstill|moves",
        check=lambda d, c, o: None,
        open=True,
    ),
    Case(
        "standstill-json",
        "limits",
        ("run", "spark_ev", "still.csv", "--json"),
        r"(?i)distance|standstill|moves",
        check=lambda d, c, o: None,
        open=True,
    ),
    Case(
        "fuel-density-negative",
        "limits",
        (*RUN, "trip.csv", "--param", "fuel_density_kg_per_l=-1"),
        r"fuel_density_kg_per_l",
    ),
    # -- Crashes (limits) -------------------------------------------------------------------------
    Case(
        "perf-duration-1e9",
        "limits",
        ("perf", "spark_ev", "--duration", "1e9"),
        r"duration",
        cli="drivelines",
        open=True,
        timeout_s=3,
    ),
    Case(
        "perf-dt-1e-7",
        "limits",
        ("perf", "spark_ev", "--dt", "1e-7"),
        r"dt",
        cli="drivelines",
        open=True,
        timeout_s=3,
    ),
    Case(
        "dp-soc-grid-1e8",
        "limits",
        (*RUN, "trip.csv", "--strategy", "dp", "--soc-grid", "100000000"),
        r"soc.grid",
        open=True,
        timeout_s=3,
    ),
    Case(
        "fuel-density-zero",
        "limits",
        (*RUN, "trip.csv", "--param", "fuel_density_kg_per_l=0"),
        r"fuel_density_kg_per_l",
    ),
    Case(
        "label-capacity-0.001ah",
        "limits",
        ("label", "spark_ev", "--param", "battery_capacity_ah=0.001", "--json"),
        r"battery_capacity_ah|range",
        finite_label,
        open=True,
    ),
    Case("tune-seed-negative", "limits", ("tune", "bevx", "--seed", "-1"), r"seed"),
    Case(
        "show-i_fd-1e300",
        "limits",
        ("show", "bev", "--param", "i_fd=1e300"),
        r"i_fd|overflow",
        cli="drivelines",
    ),
    # -- Crashes: TOML types (messages; fixed before issue 11) -----------------------------------
    Case(
        "toml-prefer-5",
        "messages",
        ("show", "t.toml"),
        r"prefer",
        cli="drivelines",
        files={"t.toml": inputs.toml_with("prefer = 5\n")},
    ),
    Case(
        "toml-reductions-5",
        "messages",
        ("show", "t.toml"),
        r"reductions",
        cli="drivelines",
        files={"t.toml": inputs.toml_with("reductions = 5\n")},
    ),
    Case(
        "toml-reductions-list",
        "messages",
        ("show", "t.toml"),
        r"reductions",
        cli="drivelines",
        files={"t.toml": inputs.toml_with("reductions = [1, 2]\n")},
    ),
    # -- Security and files (files) ---------------------------------------------------------------
    Case(
        "checkpoint-pickle-runs-code",
        "files",
        ("tune", "bevx", *SHORT_TUNE, "--checkpoint", "ckpt.pkl"),
        r"checkpoint",
        setup=_evil_checkpoint,
        open=True,
    ),
    Case(
        "partial-outputs-left",
        "files",
        ("run", "spark_ev", "trip.csv", "--plot", "out.png", "--csv", "/proc/x.csv"),
        r"/proc",
        open=True,
    ),
    Case(
        "tune-save-unwritable",
        "files",
        ("tune", "bevx", *SHORT_TUNE, "--save", "/proc/x.json"),
        r"--save|/proc",
        open=False,
    ),
    Case(
        "csv-symlink",
        "files",
        ("run", "spark_ev", "trip.csv", "--csv", "link.csv"),
        r"symlink|link",
        symlink_kept,
        setup=_symlink,
        open=True,
    ),
    Case(
        "csv-dash-is-stdout",
        "files",
        ("run", "spark_ev", "trip.csv", "--csv", "-"),
        check=no_dash_file,
        open=True,
    ),
    Case(
        "csv-onto-input",
        "files",
        ("run", "spark_ev", "trip.csv", "--csv", "trip.csv"),
        r"(?i)input|overwrite",
        open=True,
    ),
    Case(
        "csv-equals-plot",
        "files",
        ("run", "spark_ev", "trip.csv", "--csv", "o.png", "--plot", "o.png"),
        r"(?i)same|both|twice",
        open=True,
    ),
    Case(
        "plot-pdf-suffix",
        "files",
        ("run", "spark_ev", "trip.csv", "--plot", "x.pdf"),
        r"(?i)pdf|suffix|format",
        pdf_written,
        open=True,
    ),
    Case(
        "csv-device",
        "files",
        ("run", "spark_ev", "trip.csv", "--csv", "full"),
        r"(?i)device|space|full",
        setup=_device,
        open=True,
    ),
    # F11: --csv - takes standard output: the --json report goes to standard error
    Case(
        "csv-dash-with-json",
        "files",
        ("run", "spark_ev", "trip.csv", "--csv", "-", "--json"),
        r"--json|standard output|stdout",
        check=no_dash_file,
        open=True,
    ),
    # -- Messages (messages) ----------------------------------------------------------------------
    Case(
        "hint-subcommand",
        "messages",
        ("shwo", "bev"),
        r"did you mean 'show'",
        cli="drivelines",
        open=True,
    ),
    Case(
        "hint-strategy",
        "messages",
        (*RUN, "trip.csv", "--strategy", "recsm"),
        r"did you mean 'recms'",
        open=True,
    ),
    Case(
        "hint-procedure",
        "messages",
        ("cs", "bevx", "--procedure", "five"),
        r"did you mean 'five-cycle'",
        open=True,
    ),
    Case(
        "hint-semicolon",
        "messages",
        ("run", "spark_ev", "c1.csv"),
        r"(?i)semicolon|delimit|separat",
        files={"c1.csv": TRIP.replace(",", ";")},
        open=True,
    ),
    Case(
        "hint-tab",
        "messages",
        ("run", "spark_ev", "c2.csv"),
        r"(?i)\btab\b|delimit|separat",
        files={"c2.csv": TRIP.replace(",", "\t")},
        open=True,
    ),
    Case(
        "hint-no-units-kwarg",
        "messages",
        ("run", "spark_ev", "bare.csv"),
        r"^(?!.*pass units=).*speed_mps",
        files={"bare.csv": "time_s,speed\n0,0\n1,1\n2,0\n"},
        open=True,
    ),
    Case(
        "cycle-dir-one-bad-file",
        "messages",
        ("cycles", "--cycle-dir", "user", "--json"),
        r"bad\.csv",
        check=listing_has_good,
        cli="drivelines",
        setup=_cycle_dir,
        always=good_cycle_listed,
        open=True,
    ),
    # F7: two bad files in --cycle-dir: still one stderr line on exit 2 (or exit 0 + the listing)
    Case(
        "cycle-dir-two-bad-files",
        "messages",
        ("cycles", "--cycle-dir", "user", "--json"),
        r"bad\.csv.*bad2\.csv|bad2\.csv.*bad\.csv",
        check=listing_has_good,
        cli="drivelines",
        setup=lambda cwd: (_cycle_dir(cwd), (cwd / "user" / "bad2.csv").write_text("x\n")),
        always=good_cycle_listed,
        open=True,
    ),
    Case("soc_cs-named", "messages", (*RUN, "trip.csv", "--param", "soc_cs=2"), r"soc_cs(?!_)"),
    Case(
        "flag-soc-grid-with-recms",
        "messages",
        (*RUN, "trip.csv", "--strategy", "recms", "--soc-grid", "100"),
        r"--soc-grid",
        open=True,
    ),
    Case(
        "flag-mdt-with-dp",
        "messages",
        (*RUN, "trip.csv", "--strategy", "dp", "--mdt", "5"),
        r"--mdt",
        open=True,
    ),
    # F4: CR-only line endings -> _csv.Error traceback
    Case(
        "cycle-cr-line-endings",
        "messages",
        ("run", "spark_ev", "cr.csv", "--json"),
        r"cr\.csv",
        check=lambda d, c, o: None,
        files={"cr.csv": TRIP.replace("\n", "\r")},
        open=True,
    ),
    Case(
        "cycle-dir-cr-line-endings",
        "messages",
        ("cycles", "--cycle-dir", "user", "--json"),
        r"cr\.csv",
        check=lambda d, c, o: None,
        cli="drivelines",
        setup=lambda cwd: (
            (cwd / "user").mkdir(),
            (cwd / "user" / "cr.csv").write_bytes(TRIP.replace("\n", "\r").encode()),
        ),
        open=True,
    ),
    Case("cycle-unknown-hint", "messages", (*RUN, "nosuch"), r"--cycle-dir", open=True),
]


@pytest.mark.parametrize("case", [c.param() for c in CASES])
def test_corpus(case: Case, tmp_path, capsys):
    for name, text in {**FILES, **case.files}.items():
        (tmp_path / name).write_text(text)
    if case.setup:
        case.setup(tmp_path)
    outcome = assert_contract(
        capsys, MAINS[case.cli], case.argv, tmp_path, timeout_s=case.timeout_s
    )
    assert not (tmp_path / "PWNED").exists(), "the checkpoint ran code"
    err = outcome.err.strip()
    if case.always:
        problem = case.always(tmp_path, outcome)
        assert problem is None, f"{problem}\n{outcome.describe()}"
    if outcome.code == 2:
        assert case.message, f"exit 2 where exit 0 was expected: {err}"
        assert re.search(case.message, err), f"message {err!r} lacks {case.message!r}"
    else:
        assert case.check, f"exit 0 where exit 2 was expected\n{outcome.describe()}"
        problem = case.check(_json(outcome) or {}, tmp_path, outcome)
        assert problem is None, f"{problem}\n{outcome.describe()}"


# -- cases that compare two runs ---------------------------------------------------------------
def _open(owner: str):
    """The xfail mark of an open case while its owner is pending (see :data:`known.PENDING`)."""
    return pytest.mark.xfail(owner in PENDING, strict=True, reason=f"issue 11: {owner}")


def _udds_head(dt: float, seconds: float = 600.0) -> str:
    """The first ``seconds`` of UDDS, resampled at step ``dt``."""
    import numpy as np

    from drivelines.cycles import load_cycle

    u = load_cycle("udds")
    t = np.arange(0.0, seconds + 1e-9, dt)
    return inputs.cycle_csv(t, np.interp(t, u.time_s, u.speed_mps))


def _summary(capsys, tmp_path, *argv, main=ems_cli.main) -> dict:
    outcome = assert_contract(capsys, main, argv, tmp_path)
    assert outcome.code == 0, outcome.describe()
    return json.loads(outcome.out)


@_open("window")
def test_results_converge_as_dt_shrinks(tmp_path, capsys):
    """UDDS (first 600 s) at 1 s and 0.5 s steps: the same fuel within 10 % and about the same
    number of engine starts (on main: 207 g / 13 starts vs 161 g / 1 start)."""
    (tmp_path / "u1.csv").write_text(_udds_head(1.0))
    (tmp_path / "u05.csv").write_text(_udds_head(0.5))
    a = _summary(capsys, tmp_path, "run", "bevx", "u1.csv", "--json")
    b = _summary(capsys, tmp_path, "run", "bevx", "u05.csv", "--json")
    assert abs(a["fuel_g"] - b["fuel_g"]) <= 0.10 * a["fuel_g"], (a["fuel_g"], b["fuel_g"])
    starts = (a["engine_starts"], b["engine_starts"])
    assert abs(starts[0] - starts[1]) <= max(3, 0.5 * max(starts)), starts


def test_start_energy_independent_of_the_step(tmp_path, capsys):
    """The cranking energy of one start does not depend on the time step (issue: it was
    kinetic energy x dt / engine_start_s, 228 Wh per start at engine_start_s = 0.001); the
    start-duration key is gone, so the issue's override is refused naming it."""
    per_start = []
    for dt in (1.0, 0.5, 0.1):
        name = f"u{int(dt * 10)}.csv"
        (tmp_path / name).write_text(_udds_head(dt))
        s = _summary(capsys, tmp_path, "run", "bevx", name, "--json")
        assert s["engine_starts"] > 0
        per_start.append(s["cranking_energy_wh"] / s["engine_starts"])
    assert max(per_start) < 5.0 and max(per_start) <= 1.0001 * min(per_start), per_start
    argv = ("run", "bevx", "u10.csv", "--param", "engine_start_s=0.001", "--json")
    outcome = assert_contract(capsys, ems_cli.main, argv, tmp_path)
    assert outcome.code == 2 and "engine_start_s" in outcome.err, outcome.describe()


# F5: the dead key engine_start_s was removed (lead); an override of it is refused
def test_engine_start_s_has_an_effect(tmp_path, capsys):
    """F5: ``--param engine_start_s`` is accepted, so it must change the start cost (or be
    refused); on main it is read nowhere."""
    (tmp_path / "u1.csv").write_text(_udds_head(1.0))
    runs = []
    for value in ("0.5", "5"):
        argv = ("run", "bevx", "u1.csv", "--param", f"engine_start_s={value}", "--json")
        outcome = assert_contract(capsys, ems_cli.main, argv, tmp_path)
        if outcome.code == 2:
            assert "engine_start_s" in outcome.err
            return
        runs.append(json.loads(outcome.out))
    assert runs[0]["cranking_energy_wh"] != runs[1]["cranking_energy_wh"] or (
        runs[0]["start_fuel_g"] != runs[1]["start_fuel_g"]
    ), "engine_start_s changed nothing"


@pytest.mark.slow
@_open("limits")
def test_cs_honours_param(tmp_path, capsys):
    """``ems cs bevx --param aux_w=20000`` changes the result (the issue: silently ignored)."""
    base = _summary(capsys, tmp_path, "cs", "bevx", "--json")
    aux = _summary(capsys, tmp_path, "cs", "bevx", "--param", "aux_w=20000", "--json")
    fuel = {c: (base["cycles"][c]["fuel_g"], aux["cycles"][c]["fuel_g"]) for c in base["cycles"]}
    assert all(a != b for a, b in fuel.values()), f"aux_w=20000 left the fuel unchanged: {fuel}"
