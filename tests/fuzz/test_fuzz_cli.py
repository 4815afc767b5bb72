"""Property (fuzz) tests of the issue-11 contract over both command lines.

Each test draws an example (:mod:`strategies`), writes its files into a fresh directory, runs
the CLI in-process and checks the contract (:mod:`contract`). A failure prints the command and
the broken clause; rerun it with ``python -m ems|drivelines <argv>`` in a directory holding the
files. The default run is small and derandomized; each test has a ``slow`` twin that runs the
long profile (``profiles.LONG``).
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import inputs
import pytest
import strategies as fs
from contract import run_contract
from hypothesis import event, given, note
from hypothesis import strategies as st
from known import known_owner
from profiles import DEFAULT, LONG, LONG_PROFILE

from drivelines import cli as drivelines_cli
from ems import cli as ems_cli

TRIP = inputs.short_trip(30, 15.0)
#: ``FUZZ_LOG=path``: append every failing example there (JSON lines) instead of failing.
LOG = os.environ.get("FUZZ_LOG")


def _printable(files: dict) -> dict:
    return {
        k: v if isinstance(v, str) and len(v) < 3000 else repr(v[:300]) for k, v in files.items()
    }


def _check(capsys, base: Path, main, args, files) -> None:
    cwd = Path(tempfile.mkdtemp(dir=base))
    fs.write_files(cwd, files)
    outcome, found = run_contract(capsys, main, args, cwd)
    note(outcome.describe())
    event(f"{args[0]}: exit {outcome.code}" if not outcome.crash else f"{args[0]}: crash")
    if found and LOG:  # exploring: collect every failure, stop at none
        with open(LOG, "a") as fh:
            fh.write(
                json.dumps(
                    {
                        "found": found,
                        "argv": outcome.argv,
                        "crash": outcome.crash,
                        "err": outcome.err[-500:],
                        "files": _printable(files),
                    }
                )
                + "\n"
            )
        return
    owner = known_owner(found, outcome.argv)
    if owner:
        note(f"known issue-11 failure ({owner}): {found}")
        return
    assert not found, f"{'; '.join(found)}\n  {outcome.describe()}"


def _twins(strategy_for):
    """A default test and its ``slow`` long-profile twin from ``strategy_for(long)``."""

    def make(body):
        def build(long: bool):
            @(LONG if long else DEFAULT)
            @given(ex=strategy_for(long))
            def test(ex, capsys, tmp_path_factory):
                body(ex, capsys, tmp_path_factory.mktemp("fuzz"))

            test.__name__ = body.__name__ + ("_long" if long else "")
            return test

        default = build(LONG_PROFILE)
        long = pytest.mark.slow(build(True))
        return default, long

    return make


#: ``FUZZ_COMMANDS=run,perf``: fuzz only these sub-commands (to spend a long run where it pays).
COMMANDS = [c for c in os.environ.get("FUZZ_COMMANDS", "").split(",") if c] or None


def _only(build_parser):
    names = set(fs.parser_table(build_parser))
    return [c for c in COMMANDS if c in names] or None if COMMANDS else None


def _ems_cli(long):
    return fs.example(ems_cli.build_parser, long, _only(ems_cli.build_parser))


def _drivelines_cli(long):
    return fs.example(drivelines_cli.build_parser, long, _only(drivelines_cli.build_parser))


@st.composite
def _param_runs(draw, long=False):
    """``--param`` over the vehicle parameters, on the three commands that take it cheaply."""
    items = draw(st.lists(fs.param_item(), min_size=1, max_size=3))
    command = draw(
        st.sampled_from(
            (
                ("ems", "run", "bevx", "c.csv", "--json"),
                ("ems", "run", "spark_ev", "c.csv", "--json"),
                ("drivelines", "perf", "spark_ev", "--duration", "20", "--json"),
                ("drivelines", "show", "bevx", "--json"),
            )
        )
    )
    args = [*command[1:]] + [x for it in items for x in ("--param", it)]
    return command[0], args, {"c.csv": TRIP}


@st.composite
def _set_runs(draw, long=False):
    """``--set`` over the strategies' declared domains (own names and foreign ones)."""
    strategy = draw(st.sampled_from(("recms", "ecms", "rule")))
    items = draw(
        st.lists(
            st.one_of(fs.set_item(strategy), fs.set_item(strategy), fs.set_item()),
            min_size=1,
            max_size=3,
        )
    )
    cycle = draw(st.sampled_from(("c.csv", "hill.csv")))
    args = ["run", "bevx", cycle, "--strategy", strategy, "--json", "--csv", "out.csv"]
    args += [x for it in items for x in ("--set", it)]
    return "ems", args, {"c.csv": TRIP, "hill.csv": inputs.climb(seconds=120)}


@st.composite
def _cycle_runs(draw, long=False):
    """Cycle files, valid and corrupted, through ``ems run`` and ``drivelines cycles``."""
    text = draw(fs.cycle_text())
    command = draw(
        st.sampled_from(
            (
                ("ems", "run", "spark_ev", "c.csv", "--json"),
                ("ems", "run", "spark_ev", "c.csv"),
                ("ems", "run", "bevx", "c.csv", "--json"),
                ("ems", "run", "bevx", "c.csv", "--strategy", "rule", "--csv", "out.csv", "--json"),
                ("drivelines", "cycles", "--cycle-dir", "user", "--json"),
            )
        )
    )
    return command[0], list(command[1:]), {"c.csv": text, "user/c.csv": text, "user/ok.csv": TRIP}


@st.composite
def _toml_runs(draw, long=False):
    """Mutated TOML topologies through ``drivelines show`` and ``modes``."""
    text = draw(fs.topology_toml())
    command = draw(
        st.sampled_from(
            (("show", "t.toml", "--json"), ("show", "t.toml"), ("modes", "t.toml", "--json"))
        )
    )
    return "drivelines", list(command), {"t.toml": text}


@st.composite
def _vehicle_runs(draw, long=False):
    """Mutated vehicle files through ``ems run`` and ``drivelines perf``."""
    from drivelines.vehicle.vehicle import VEHICLES

    text = draw(fs.vehicle_toml())
    base = {Path(s.path).name: Path(s.path).read_text() for s in VEHICLES.values()}
    command = draw(
        st.sampled_from(
            (
                ("ems", "run", "veh.toml", "c.csv", "--json"),
                ("drivelines", "perf", "veh.toml", "--duration", "10", "--json"),
            )
        )
    )
    return command[0], list(command[1:]), {"c.csv": TRIP, "veh.toml": text, **base}


@st.composite
def _strategy_runs(draw, long=False):
    """Mostly valid ``ems run bevx`` command lines (the success path: the SOC window, finite
    JSON and CSV): any strategy on a short trip or climb, with dwell time, SOC start/target,
    DP grid, DP comparison and vehicle overrides drawn from plausible ranges."""
    strategy = draw(st.sampled_from(("recms", "ecms", "rule", "dp")))
    n = draw(st.integers(5, 120))
    dt = draw(st.sampled_from((1.0, 1.0, 0.5, 2.0, 5.0)))
    cycle = draw(
        st.one_of(
            st.builds(
                inputs.short_trip,
                st.just(n),
                st.sampled_from((5.0, 15.0, 30.0, 40.0)),
                st.sampled_from((0.0, 0.0, 0.03, 0.08, -0.05)),
                st.just(dt),
            ),
            st.builds(
                inputs.climb,
                st.sampled_from((60.0, 100.0, 130.0)),
                st.sampled_from((0.02, 0.05, 0.08, 0.12)),
                st.integers(30, 150),
            ),
        )
    )
    args = ["run", "bevx", "c.csv", "--strategy", strategy, "--json", "--csv", "out.csv"]
    if strategy != "dp" and draw(st.booleans()):
        args += ["--mdt", draw(st.sampled_from(("0", "2", "5", "10", "60")))]
    if draw(st.booleans()):
        args += ["--soc0", draw(st.sampled_from(("0.05", "0.055", "0.065", "0.1", "0.3")))]
    if draw(st.booleans()):
        args += ["--target-soc", draw(st.sampled_from(("0.05", "0.06", "0.065", "0.08")))]
    if strategy == "dp":
        args += ["--soc-grid", draw(st.sampled_from(("50", "200", "400")))]
    elif draw(st.integers(0, 5)) == 0:
        args += ["--vs-dp", "--soc-grid", "200"]
    for name, values in (
        ("aux_w", ("0", "300", "3000", "20000")),
        ("battery_capacity_ah", ("1", "10", "66")),
        ("curb_kg", ("1000", "1461.5", "2500")),
    ):
        if draw(st.integers(0, 3)) == 0:
            args += ["--param", f"{name}={draw(st.sampled_from(values))}"]
    return "ems", args, {"c.csv": cycle}


MAINS = {"ems": ems_cli.main, "drivelines": drivelines_cli.main}


def _run_example(ex, capsys, base):
    cli, args, files = ex
    _check(capsys, base, MAINS[cli], args, files)


@_twins(_ems_cli)
def test_ems_cli(ex, capsys, base):
    """Any ``ems`` command line built from its parser keeps the contract."""
    args, files = ex
    _check(capsys, base, ems_cli.main, args, files)


@_twins(_drivelines_cli)
def test_drivelines_cli(ex, capsys, base):
    """Any ``drivelines`` command line built from its parser keeps the contract."""
    args, files = ex
    _check(capsys, base, drivelines_cli.main, args, files)


test_ems_cli, test_ems_cli_long = test_ems_cli
test_drivelines_cli, test_drivelines_cli_long = test_drivelines_cli
test_param_values, test_param_values_long = _twins(lambda long: _param_runs(long))(_run_example)
test_set_values, test_set_values_long = _twins(lambda long: _set_runs(long))(_run_example)
test_cycle_files, test_cycle_files_long = _twins(lambda long: _cycle_runs(long))(_run_example)
test_vehicle_files, test_vehicle_files_long = _twins(lambda long: _vehicle_runs(long))(_run_example)
test_strategy_runs, test_strategy_runs_long = _twins(lambda long: _strategy_runs(long))(
    _run_example
)
test_toml_topologies, test_toml_topologies_long = _twins(lambda long: _toml_runs(long))(
    _run_example
)
