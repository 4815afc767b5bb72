"""The output contract of both CLIs (drivelines.outputs): every output path checked before any
work, all outputs or none, '-' and devices written in place, symlinks kept, the suffix names
the picture format, an input is never overwritten, a failed write is one line and exit 2."""

from __future__ import annotations

import errno
import hashlib
import os
import threading

import pytest

from _shared import BUNDLED_CYCLES, run_cli
from drivelines import cli as dcli
from drivelines.errors import InputFileError, ParameterError
from drivelines.outputs import OutputPlan
from ems import cli

SHORT = "short120"
RUN = ("run", "spark_ev", SHORT, "--dt", "0.5")


@pytest.fixture(autouse=True)
def _short_cycle(tmp_path_factory, monkeypatch):
    """A 120 s piece of the UDDS found by name (keeps the runs short)."""
    import numpy as np

    from drivelines.cycles import load_cycle

    folder = tmp_path_factory.getbasetemp() / "short_cycles"
    if not (folder / f"{SHORT}.csv").exists():
        folder.mkdir(exist_ok=True)
        c = load_cycle("udds")
        rows = np.column_stack([c.time_s[:121], c.speed_mps[:121]])
        np.savetxt(
            folder / f"{SHORT}.csv", rows, delimiter=",", header="time_s,speed_mps", comments=""
        )
    monkeypatch.setenv("DRIVELINES_CYCLE_DIR", str(folder))


def _ems(capsys, *argv):
    return run_cli(capsys, *argv, main=cli.main)


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ems: error: ") and "Traceback" not in err
    return lines[0]


def _files(folder) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_dash_is_stdout_and_the_report_goes_to_stderr(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = _ems(capsys, *RUN, "--csv", "-")
    assert code == 0
    assert out.startswith("time_s,") and len(out.splitlines()) == 122
    assert f"spark_ev on {SHORT}" in err and f"spark_ev on {SHORT}" not in out
    assert _files(tmp_path) == []  # no file named '-'


def test_dev_stdout_is_written_not_replaced(capsys):
    was_link = os.path.islink("/dev/stdout")
    code, out, _ = _ems(capsys, *RUN, "--csv", "/dev/stdout")
    assert code == 0 and out.startswith("time_s,")
    assert os.path.islink("/dev/stdout") == was_link and not os.path.isfile("/dev/stdout.tmp")


def test_symlink_stays_and_its_target_is_written(capsys, tmp_path):
    (tmp_path / "real.csv").write_text("old\n")
    (tmp_path / "link.csv").symlink_to("real.csv")
    code, _, _ = _ems(capsys, *RUN, "--csv", str(tmp_path / "link.csv"))
    assert code == 0 and (tmp_path / "link.csv").is_symlink()
    assert (tmp_path / "real.csv").read_text().startswith("time_s,")


def test_fifo_is_written_in_place(capsys, tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()))
    reader.start()
    code, _, _ = _ems(capsys, *RUN, "--csv", str(fifo))
    reader.join(timeout=30)
    assert code == 0 and got and got[0].startswith(b"time_s,")
    assert not fifo.is_file() and _files(tmp_path) == ["pipe"]


def test_the_input_cycle_is_never_overwritten(capsys, tmp_path):
    cycle = tmp_path / "mine.csv"
    cycle.write_bytes((BUNDLED_CYCLES / "udds.csv").read_bytes())
    before = hashlib.sha256(cycle.read_bytes()).hexdigest()
    code, _, err = _ems(capsys, "run", "spark_ev", str(cycle), "--csv", str(cycle))
    assert code == 2 and "is the input file" in _one_line(err)
    assert hashlib.sha256(cycle.read_bytes()).hexdigest() == before
    # also through a symlink and for the bundled cycle file itself
    (tmp_path / "alias.csv").symlink_to(cycle)
    code, _, err = _ems(capsys, "run", "spark_ev", str(cycle), "--csv", str(tmp_path / "alias.csv"))
    assert code == 2 and "is the input file" in err
    bundled = BUNDLED_CYCLES / "udds.csv"
    before = hashlib.sha256(bundled.read_bytes()).hexdigest()
    code, _, err = _ems(capsys, "run", "spark_ev", "udds", "--csv", str(bundled))
    assert code == 2 and "is the input file" in err
    assert hashlib.sha256(bundled.read_bytes()).hexdigest() == before


def test_one_path_for_two_outputs_is_refused(capsys, tmp_path):
    out = tmp_path / "x.png"
    code, _, err = _ems(capsys, *RUN, "--csv", str(out), "--plot", str(out))
    assert code == 2 and "the same file as --csv" in _one_line(err)
    assert _files(tmp_path) == []


@pytest.mark.parametrize(("suffix", "magic"), [(".pdf", b"%PDF"), (".svg", b"<?xml")])
def test_plot_format_follows_the_suffix(capsys, tmp_path, suffix, magic):
    pytest.importorskip("matplotlib")
    out = tmp_path / f"x{suffix}"
    code, _, _ = _ems(capsys, *RUN, "--plot", str(out))
    assert code == 0 and out.read_bytes().startswith(magic)


def test_unsupported_suffix_and_bad_targets_are_refused_before_work(capsys, tmp_path, monkeypatch):
    import drivelines.sim.simulate as simulate

    def no_work(*a, **k):
        raise AssertionError("the simulation ran before the outputs were checked")

    monkeypatch.setattr(simulate, "backward", no_work)
    cases = [
        (("--plot", str(tmp_path / "x.jpg")), "unsupported file type '.jpg'"),
        (("--csv", str(tmp_path)), "is a directory"),
        (("--csv", str(tmp_path / "no" / "x.csv")), "does not exist"),
        (("--csv", "/proc/x.csv"), "cannot write in '/proc'"),
        (("--csv", ""), "empty output path"),
    ]
    for extra, message in cases:
        code, _, err = _ems(capsys, *RUN, *extra)
        assert code == 2 and message in _one_line(err), (extra, err)
    # the case: a bad --csv after a good --plot leaves no picture behind
    code, _, err = _ems(capsys, *RUN, "--plot", str(tmp_path / "out.png"), "--csv", "/proc/x.csv")
    assert code == 2 and _files(tmp_path) == []


def test_cs_plot_is_png_only_and_checked_first(capsys, tmp_path):
    code, _, err = _ems(capsys, "cs", "bevx", "--plot", str(tmp_path / "x.pdf"))
    assert code == 2 and "unsupported file type '.pdf' (use .png)" in err


def test_tune_outputs_are_checked_before_tuning(capsys, tmp_path, monkeypatch):
    pytest.importorskip("pymoo")
    from ems import tuning

    monkeypatch.setattr(tuning, "tune", lambda *a, **k: pytest.fail("tuning ran"))
    for extra, message in (
        (("--save", str(tmp_path / "no" / "t.json")), "does not exist"),
        (("--save", str(tmp_path / "t.txt")), "unsupported file type '.txt'"),
        (("--plot", "/proc/p"), "cannot write in '/proc'"),
        (("--checkpoint", "-"), "must be a regular file"),
        (
            ("--checkpoint", str(tmp_path / "c.json"), "--save", str(tmp_path / "c.json")),
            "same file",
        ),
    ):
        code, _, err = _ems(capsys, "tune", "bevx", "--pop", "4", "--gens", "1", *extra)
        assert code == 2 and message in _one_line(err), (extra, err)


@pytest.mark.parametrize("code_", [errno.ENOSPC, errno.EIO, errno.EACCES])
def test_a_failed_write_is_one_line_and_leaves_nothing(capsys, tmp_path, monkeypatch, code_):
    """The second output's write fails (full disk, I/O error, permission): exit 2, one line,
    neither output nor any temporary file left."""
    pytest.importorskip("matplotlib")
    calls = []
    real_fsync = os.fsync

    def failing_fsync(fd):
        calls.append(fd)
        if len(calls) == 2:
            raise OSError(code_, os.strerror(code_))
        return real_fsync(fd)

    monkeypatch.setattr(os, "fsync", failing_fsync)
    code, out, err = _ems(
        capsys, *RUN, "--plot", str(tmp_path / "a.png"), "--csv", str(tmp_path / "b.csv")
    )
    assert code == 2 and os.strerror(code_) in _one_line(err) and out == ""
    assert _files(tmp_path) == []


def test_full_device_is_one_line(capsys):
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full")
    code, _, err = _ems(capsys, *RUN, "--csv", "/dev/full")
    assert code == 2 and "No space left on device" in _one_line(err)


def test_existing_output_is_kept_when_the_run_fails(capsys, tmp_path, monkeypatch):
    old = tmp_path / "a.csv"
    old.write_text("previous\n")
    monkeypatch.setattr(
        os, "fsync", lambda fd: (_ for _ in ()).throw(OSError(errno.ENOSPC, "full"))
    )
    code, _, _ = _ems(capsys, *RUN, "--csv", str(old))
    assert code == 2 and old.read_text() == "previous\n" and _files(tmp_path) == ["a.csv"]


def test_drivelines_draw_uses_the_plan(capsys, tmp_path):
    pytest.importorskip("matplotlib")
    code, out, _ = run_cli(capsys, "draw", "bev", "-o", str(tmp_path / "b.pdf"), main=dcli.main)
    assert code == 0 and (tmp_path / "b.pdf").read_bytes().startswith(b"%PDF")
    code, _, err = run_cli(capsys, "draw", "bev", "-o", str(tmp_path), main=dcli.main)
    assert code == 2 and err.count("\n") == 1


def test_plan_api_errors(tmp_path):
    plan = OutputPlan([BUNDLED_CYCLES / "udds.csv"])
    with pytest.raises(InputFileError, match="is the input file"):
        plan.add("--csv", BUNDLED_CYCLES / "udds.csv")
    with pytest.raises(ParameterError, match=r"unsupported file type '\(no suffix\)'"):
        plan.add("--plot", tmp_path / "x", (".png",))
    assert plan.add("--csv", None) is None
    plan.add("--csv", tmp_path / "a.csv")
    with pytest.raises(InputFileError, match="the same file as --csv"):
        plan.add("--json", tmp_path / "." / "a.csv")
    with pytest.raises(RuntimeError), plan:  # an error inside: nothing written
        from drivelines.fileio import write_atomic

        write_atomic(tmp_path / "a.csv", lambda fh: fh.write("x"))
        raise RuntimeError("boom")
    assert _files(tmp_path) == []


def test_a_device_is_written_not_replaced(capsys, tmp_path):
    """Fuzz finding F1: a character device (a /dev/null made with mknod) stays a device."""
    import stat

    dev = tmp_path / "null"
    try:
        os.mknod(dev, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
    except (PermissionError, OSError):
        pytest.skip("mknod needs root")
    code, _, _ = _ems(capsys, *RUN, "--csv", str(dev))
    assert code == 0 and stat.S_ISCHR(os.stat(dev).st_mode)
    assert _files(tmp_path) == ["null"]
