"""Where numba's cache goes (drivelines.components._jit.configure_cache), in a subprocess with
an unwritable package folder (its __pycache__ is a file) and an unwritable or writable home."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
_PROBE = """
import json, os, sys
from drivelines.components import _jit
_jit.configure_cache(sys.argv[1])
d = os.environ.get("NUMBA_CACHE_DIR")
print(json.dumps({"kind": _jit._CACHE["kind"], "dir": d, "exists": bool(d and os.path.isdir(d))}))
"""


def _probe(module_file: Path, **env: str):
    base = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    base.update(PYTHONPATH=str(ROOT), **env)
    res = subprocess.run(
        [sys.executable, "-c", _PROBE, str(module_file)],
        capture_output=True,
        text=True,
        env=base,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout), res.stderr


@pytest.fixture
def read_only_module(tmp_path):
    """A module whose folder cannot take a __pycache__ (a file of that name is in the way;
    chmod would not stop root)."""
    folder = tmp_path / "pkg"
    folder.mkdir()
    (folder / "__pycache__").write_text("not a folder")
    module = folder / "kernels.py"
    module.write_text("")
    return module


def test_unwritable_package_and_home_fall_back_to_a_temporary_cache_with_one_note(
    read_only_module,
):
    out, err = _probe(read_only_module, HOME="/dev/null")
    assert out["kind"] == "none" and out["exists"] and not Path(out["dir"]).exists()  # at exit
    assert err.count("\n") == 1 and "no writable numba cache folder" in err
    assert "set NUMBA_CACHE_DIR" in err and "about 30 s" in err


def test_unwritable_package_uses_the_user_cache_folder(read_only_module, tmp_path):
    out, err = _probe(read_only_module, HOME="/dev/null", XDG_CACHE_HOME=str(tmp_path / "xdg"))
    assert out == {
        "kind": "user-cache",
        "dir": str(tmp_path / "xdg/drivelines/numba"),
        "exists": True,
    }
    assert err == ""  # not a terminal: no compile note


def test_writable_package_keeps_the_in_tree_cache_and_a_given_folder_wins(tmp_path):
    module = tmp_path / "mod.py"
    module.write_text("")
    out, _ = _probe(module, HOME="/dev/null")
    assert out["kind"] == "package" and out["dir"] is None
    out, _ = _probe(module, NUMBA_CACHE_DIR=str(tmp_path / "mine"))
    assert out == {"kind": "user", "dir": str(tmp_path / "mine"), "exists": True}


def test_a_compile_note_only_on_a_terminal(tmp_path, monkeypatch, capsys):
    from drivelines.components import _jit

    module = tmp_path / "fresh.py"
    module.write_text("")
    monkeypatch.setattr(_jit, "_CACHE", {})
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(_jit, "_stderr_is_terminal", lambda: True)
    _jit.configure_cache(str(module))
    _jit.configure_cache(str(module))  # once per process
    err = capsys.readouterr().err
    assert err.count("compiling the numba kernels (first run, about 30 s") == 1
    (tmp_path / "cache" / "x").mkdir(parents=True)
    (tmp_path / "cache" / "x" / "other.f-1.py311.nbi").write_text("")
    monkeypatch.setattr(_jit, "_CACHE", {})
    (tmp_path / "cache" / "x" / "fresh.f-1.py311.nbi").write_text("")
    _jit.configure_cache(str(module))  # cached: no note
    assert capsys.readouterr().err == ""
