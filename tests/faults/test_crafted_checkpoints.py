"""Crafted, foreign and damaged checkpoints are refused with one line and no code run; two
runs on one checkpoint: the second is refused naming the first; a dead owner's lock is taken
over (ems.tuning.checkpoint, ems.dp.checkpoint, drivelines.statefile)."""

from __future__ import annotations

import json
import os
import pickle
import warnings

import numpy as np
import pytest
from _faults import hold_lock, kill9, short_cycle

from _shared import run_cli
from drivelines import __version__
from drivelines.errors import InputFileError, ParameterError
from drivelines.statefile import StateLock, load_state, save_state
from ems import cli

pytest.importorskip("pymoo")


class _Payload:
    """Unpickling this creates the marker file: the proof that code ran."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.mkdir, (self.marker,))


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("faults")
    short_cycle(d, 100, "u100")
    return d


def _tune(capsys, folder, ck, *extra):
    return run_cli(
        capsys,
        "tune",
        "bevx",
        "--pop",
        "4",
        "--gens",
        "1",
        "--cycles",
        str(folder / "u100.csv"),
        "--check-cycles",
        "",
        "--checkpoint",
        str(ck),
        "--json",
        *extra,
        main=cli.main,
    )


def _dp(capsys, folder, ck):
    return run_cli(
        capsys,
        "run",
        "bevx",
        str(folder / "u100.csv"),
        "--strategy",
        "dp",
        "--soc-grid",
        "400",
        "--json",
        "--checkpoint",
        str(ck),
        main=cli.main,
    )


def _refused(code, err, message):
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert message in lines[0], lines[0]


@pytest.fixture(scope="module")
def real_checkpoint(folder):
    """A real tuning checkpoint (pop 4, one generation)."""
    from ems.tuning import tune

    ck = folder / "real.npz"
    with warnings.catch_warnings():  # a tiny population's notes
        warnings.simplefilter("ignore", RuntimeWarning)
        tune(
            "recms",
            "bevx",
            cycles=[str(folder / "u100.csv")],
            pop=4,
            gens=1,
            seed=0,
            checkpoint=ck,
            progress=False,
            check_cycles=(),
        )
    return ck


@pytest.mark.parametrize("command", ["tune", "dp"])
def test_a_pickle_with_a_payload_is_not_loaded(capsys, folder, tmp_path, command):
    marker = tmp_path / "code-ran"
    ck = tmp_path / "ck.pkl"
    ck.write_bytes(pickle.dumps({"format": "ems-tuning-checkpoint", "x": _Payload(marker)}))
    code, out, err = (_tune if command == "tune" else _dp)(capsys, folder, ck)
    _refused(code, err, "is a pickle")
    assert not marker.exists() and out == ""


def test_foreign_and_damaged_files_are_refused(capsys, folder, tmp_path, real_checkpoint):
    raw = real_checkpoint.read_bytes()
    json_file = tmp_path / "j.npz"
    json_file.write_text(json.dumps({"format": "ems-tuning-checkpoint", "version": 3}))
    truncated = tmp_path / "t.npz"
    truncated.write_bytes(raw[: len(raw) // 2])
    meta = {"format": "ems-tuning-checkpoint", "version": 99, "toolkit": __version__}
    newer = tmp_path / "n.npz"
    np.savez(newer, meta=np.frombuffer(json.dumps(meta).encode(), np.uint8))
    other = tmp_path / "o.npz"
    np.savez(
        other,
        meta=np.frombuffer(json.dumps(meta | {"version": 2, "toolkit": "9.9"}).encode(), np.uint8),
    )
    with_object = tmp_path / "p.npz"
    np.savez(with_object, meta=np.array([{"a": 1}], dtype=object))
    for path, message in (
        (json_file, "not an NPZ archive"),
        (truncated, "damaged or truncated"),
        (newer, "newer format version 99"),
        (other, "toolkit version '9.9'"),
        (with_object, "damaged or truncated"),
        (tmp_path / "empty.npz", "not an NPZ"),
    ):
        if path.name == "empty.npz":
            path.write_bytes(b"")
        code, _, err = _tune(capsys, folder, path)
        _refused(code, err, message)


def test_edited_checkpoints_are_refused(capsys, folder, tmp_path, real_checkpoint):
    from ems.tuning import checkpoint as ckmod

    meta, arrays = load_state(real_checkpoint, ckmod.CHECKPOINT_FORMAT, 2, "checkpoint")
    extra = {k: meta[k] for k in meta if k not in ("format", "version", "toolkit")}
    # another problem's settings under the old fingerprint
    forged = tmp_path / "forged.npz"
    save_state(
        forged,
        ckmod.CHECKPOINT_FORMAT,
        2,
        extra | {"settings": extra["settings"] | {"seed": 5}},
        arrays,
    )
    code, _, err = _tune(capsys, folder, forged)
    _refused(code, err, "do not match its fingerprint")
    # an edited archive does not replay
    edited = tmp_path / "edited.npz"
    arrays = dict(arrays)
    arrays["c0_X"] = arrays["c0_X"] * 1.01
    save_state(edited, ckmod.CHECKPOINT_FORMAT, 2, extra, arrays)
    code, _, err = _tune(capsys, folder, edited, "--gens", "2")
    _refused(code, err, "does not replay")
    # a checkpoint of other settings
    code, _, err = _tune(capsys, folder, real_checkpoint, "--seed", "3")
    _refused(code, err, "other settings: seed 0 != 3")


def test_dp_checkpoint_of_another_request_is_refused(capsys, folder, tmp_path):
    from ems.dp.checkpoint import FORMAT, VERSION

    ck = tmp_path / "dp.npz"
    save_state(
        ck,
        FORMAT,
        VERSION,
        {"key": {"cycle": "other"}, "fingerprint": "", "next": 0, "complete": True},
        {},
    )
    code, _, err = _dp(capsys, folder, ck)
    _refused(code, err, "belongs to another DP request")
    code, _, err = run_cli(capsys, "run", "bevx", "udds", "--checkpoint", str(ck), main=cli.main)
    _refused(code, err, "--checkpoint applies to --strategy dp only")


def test_second_run_on_a_checkpoint_is_refused_naming_the_first(capsys, folder, tmp_path):
    ck = tmp_path / "busy.npz"
    holder = hold_lock(ck)
    try:
        code, _, err = _tune(capsys, folder, ck)
        _refused(code, err, f"is in use by another run (process {holder.pid})")
        code, _, err = _dp(capsys, folder, ck)
        _refused(code, err, f"(process {holder.pid})")
    finally:
        kill9(holder)
    # the owner died (kill -9): its lock is taken over
    assert (tmp_path / "busy.npz.lock").exists()
    with StateLock(ck, "checkpoint"):
        assert (tmp_path / "busy.npz.lock").read_text().strip() == str(os.getpid())
    assert not (tmp_path / "busy.npz.lock").exists()


def test_lock_and_state_api(tmp_path):
    ck = tmp_path / "x.npz"
    with StateLock(ck, "checkpoint"):
        with pytest.raises(ParameterError, match=rf"process {os.getpid()}"):
            StateLock(ck, "checkpoint").__enter__()
    with pytest.raises(ParameterError, match="'bad' is not plain data"):
        save_state(ck, "f", 1, {}, {"bad": np.array([object()], dtype=object)})
    with pytest.raises(InputFileError, match="not readable"):
        load_state(tmp_path / "missing.npz", "f", 1, "checkpoint")
    save_state(ck, "f", 1, {"a": 1}, {"v": np.arange(3)})
    meta, arrays = load_state(ck, "f", 1, "checkpoint")
    assert meta["a"] == 1 and arrays["v"].tolist() == [0, 1, 2]
    with pytest.raises(InputFileError, match="not a 'g' file"):
        load_state(ck, "g", 1, "checkpoint")


def test_dp_checkpoint_on_a_full_disk_is_one_line(capsys, folder, tmp_path, monkeypatch):
    import errno

    def full(fd, offset, length):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "posix_fallocate", full)
    code, out, err = _dp(capsys, folder, tmp_path / "dp.npz")
    _refused(code, err, "cannot write the DP tables")
    assert "No space left on device" in err and out == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_dp_checkpoint_completes_and_is_removed(capsys, folder, tmp_path):
    code, out, err = _dp(capsys, folder, tmp_path / "dp.npz")
    assert code == 0, err
    assert json.loads(out)["dp_checkpoint"] == "written"
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    plain = run_cli(
        capsys,
        "run",
        "bevx",
        str(folder / "u100.csv"),
        "--strategy",
        "dp",
        "--soc-grid",
        "400",
        "--json",
        main=cli.main,
    )
    a, b = json.loads(out), json.loads(plain[1])
    assert a["fuel_g"] == b["fuel_g"] and a["dp_cost_g"] == b["dp_cost_g"]


def test_inconsistent_arrays_are_refused(capsys, folder, tmp_path, real_checkpoint):
    from ems.tuning import checkpoint as ckmod

    meta, arrays = load_state(real_checkpoint, ckmod.CHECKPOINT_FORMAT, 2, "checkpoint")
    extra = {k: meta[k] for k in meta if k not in ("format", "version", "toolkit")}
    short = tmp_path / "short.npz"
    save_state(short, ckmod.CHECKPOINT_FORMAT, 2, extra, dict(arrays, c0_fuel_g=np.zeros(1)))
    code, _, err = _tune(capsys, folder, short)
    _refused(code, err, "inconsistent shapes")
