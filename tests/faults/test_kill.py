"""kill -9 in the middle of a checkpointed run, then the same command again: the resumed run
gives the result of an uninterrupted one (ems tune; ems run --strategy dp --checkpoint)."""

from __future__ import annotations

import json

import pytest
from _faults import kill9, meta, run, short_cycle, stable, start, wait_for

from _shared import run_cli
from ems import cli

pytest.importorskip("pymoo")


def _dp_args(cycle, *extra):
    return ("run", "bevx", str(cycle), "--strategy", "dp", "--soc-grid", "1300", "--json", *extra)


def _kill_and_resume_dp(tmp_path, seconds, capsys):
    cycle = short_cycle(tmp_path, seconds)
    ck = tmp_path / "dp.npz"
    proc = start(*_dp_args(cycle, "--checkpoint", str(ck)), cwd=tmp_path)
    n_steps = seconds  # one stage per 1 s step
    # killed once some stages are on disk, before the backward pass ends
    wait_for(
        lambda: (m := meta(ck)) is not None and not m["complete"] and 0 < m["next"] < n_steps,
        proc,
    )
    kill9(proc)
    assert (tmp_path / "dp.npz.lock").exists() and (tmp_path / "dp.npz.tables.npy").exists()
    done = meta(ck)["next"]
    resumed = run(*_dp_args(cycle, "--checkpoint", str(ck)), cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    code, whole, err = run_cli(capsys, *_dp_args(cycle), main=cli.main)  # in-process
    assert code == 0, err
    r, w = json.loads(resumed.stdout), json.loads(whole)
    assert r["dp_checkpoint"].startswith("resumed at stage ")
    assert int(r["dp_checkpoint"].split()[3]) <= done
    assert stable(r) == stable(w)  # the same fuel, SOC trace figures, DP cost, to the bit
    assert sorted(p.name for p in tmp_path.iterdir()) == [cycle.name]  # files removed


def test_dp_killed_resumes_to_the_same_result(tmp_path, capsys):
    _kill_and_resume_dp(tmp_path, 300, capsys)


@pytest.mark.slow
def test_dp_killed_on_the_whole_udds_resumes_to_the_same_result(tmp_path, capsys):
    _kill_and_resume_dp(tmp_path, 1369, capsys)


def _tune_args(cycle, gens, *extra):
    return (
        "tune",
        "bevx",
        "--pop",
        "8",
        "--gens",
        str(gens),
        "--cycles",
        str(cycle),
        "--check-cycles",
        "",
        "--seed",
        "3",
        "--json",
        *extra,
    )


@pytest.mark.slow
def test_tune_killed_resumes_to_the_same_result(tmp_path):
    from ems.tuning import read_checkpoint

    cycle = short_cycle(tmp_path, 200)
    ck = tmp_path / "tune.npz"
    proc = start(*_tune_args(cycle, 6, "--checkpoint", str(ck)), cwd=tmp_path)

    def generation():
        try:
            return read_checkpoint(ck)["generation"]
        except Exception:  # noqa: BLE001 - not written yet, or being renamed
            return 0

    wait_for(lambda: 2 <= generation() < 6, proc)
    kill9(proc)
    done = generation()
    resumed = run(*_tune_args(cycle, 6, "--checkpoint", str(ck)), cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    whole = run(*_tune_args(cycle, 6), cwd=tmp_path)
    assert whole.returncode == 0, whole.stderr
    r, w = json.loads(resumed.stdout), json.loads(whole.stdout)
    assert r["resumed_from_generation"] >= done >= 2
    assert stable(r) == stable(w)
