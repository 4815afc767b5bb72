"""The disk cache of compiled models (drivelines.model.compile_cache): same numbers as a
compile, no SymPy in a process that reads it, robust to damaged and unwritable entries."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drivelines.model import templates
from drivelines.model.compile_cache import CACHE_DIR_ENV, CachedModel, compile_cached
from drivelines.model.driveline_model import DrivelineModel
from drivelines.model.toml_file import load_topology

ROOT = Path(__file__).resolve().parents[2]
TOPOLOGIES = [("template", n) for n in templates.TEMPLATES] + [
    ("file", p.name) for p in sorted((ROOT / "examples" / "topologies").glob("*.toml"))
]


def _topology(kind: str, name: str):
    if kind == "template":
        return templates.get(name)
    return load_topology(ROOT / "examples" / "topologies" / name)


def _arrays(nm):
    mats = (nm.A, nm.B, nm.H, nm.C, nm.D, nm.mass_matrix, nm.damping_matrix, nm.input_matrix)
    return [*mats, nm.road_vector, *nm.speed_map.values()]


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_DIR_ENV, str(tmp_path / "cache"))
    return tmp_path / "cache"


@pytest.mark.parametrize(("kind", "name"), TOPOLOGIES)
def test_cached_model_gives_the_compiled_numbers_bit_for_bit(cache, kind, name):
    first = compile_cached(_topology(kind, name))
    assert isinstance(first, DrivelineModel)
    second = compile_cached(_topology(kind, name))
    if first.loop_constraints:
        assert isinstance(second, DrivelineModel)  # loop constraints are never cached
        return
    assert isinstance(second, CachedModel)
    for attr in ("name", "states", "inputs", "outputs", "parameters", "groups", "wheel"):
        assert getattr(second, attr) == getattr(first, attr)
    params = {k: v * 1.1 for k, v in first.parameters.items()}
    for p in (None, params):
        for a, b in zip(_arrays(first.numeric(p)), _arrays(second.numeric(p)), strict=True):
            assert a.tobytes() == b.tobytes()


def test_symbolic_attributes_compile_on_demand(cache):
    compile_cached(templates.get("generic_flexible"))
    cached = compile_cached(templates.get("generic_flexible"))
    assert isinstance(cached, CachedModel) and cached._compiled is None
    assert cached.A.shape == (3, 3)  # SymPy matrix from the compiled model
    assert isinstance(cached.compiled, DrivelineModel)


def test_a_changed_topology_is_a_new_entry(cache, tmp_path):
    base = templates.get("bev")
    compile_cached(base)
    changed = tmp_path / "bev_fd4.toml"
    changed.write_text(base.to_toml().replace("ratio = 3.87", "ratio = 4.1"))
    model = compile_cached(load_topology(changed))
    assert isinstance(model, DrivelineModel) and model.parameters["i_fd"] == 4.1
    assert len(list(cache.glob("model-*.json"))) == 2
    assert isinstance(compile_cached(load_topology(changed)), CachedModel)


def test_unknown_parameter_and_bad_value_are_checked_as_on_the_compiled_model(cache):
    compile_cached(templates.get("bev"))
    cached = compile_cached(templates.get("bev"))
    assert isinstance(cached, CachedModel)
    with pytest.raises(ValueError, match="unknown parameter 'i_fdd'.*i_fd"):
        cached.numeric({"i_fdd": 3.0})
    with pytest.raises(ValueError, match="parameter 'm': must be > 0"):
        cached.numeric({"m": -1.0})


def test_damaged_entry_is_rewritten(cache):
    compile_cached(templates.get("bev"))
    (entry,) = cache.glob("model-*.json")
    entry.write_text("{not json")
    assert isinstance(compile_cached(templates.get("bev")), DrivelineModel)
    assert json.loads(entry.read_text())["format"] == 1
    entry.write_text(json.dumps({"format": 1, "name": "bev"}))  # fields missing
    assert isinstance(compile_cached(templates.get("bev")), DrivelineModel)


def test_unwritable_or_disabled_cache_still_compiles(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv(CACHE_DIR_ENV, str(blocker / "sub"))  # parent is a file
    assert isinstance(compile_cached(templates.get("bev")), DrivelineModel)
    monkeypatch.setenv(CACHE_DIR_ENV, "off")
    assert isinstance(compile_cached(templates.get("bev")), DrivelineModel)


def test_a_process_reading_the_cache_does_not_import_sympy(cache):
    script = (
        "import sys\n"
        "from drivelines.model import templates\n"
        "from drivelines.model.compile_cache import compile_cached\n"
        "m = compile_cached(templates.get('bevx'))\n"
        "nm = m.numeric()\n"
        "print(type(m).__name__, 'sympy' in sys.modules, float(nm.mass_matrix[0, 0]))\n"
    )
    env = {**__import__("os").environ, CACHE_DIR_ENV: str(cache), "PYTHONPATH": str(ROOT)}
    runs = [
        subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env)
        for _ in range(2)
    ]
    outs = [r.stdout.split() for r in runs]
    assert all(r.returncode == 0 for r in runs), runs[0].stderr
    assert outs[0][:2] == ["DrivelineModel", "True"]
    assert outs[1][:2] == ["CachedModel", "False"]
    assert np.isclose(float(outs[0][2]), float(outs[1][2]), rtol=0, atol=0)
