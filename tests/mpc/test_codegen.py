"""ems.mpc.codegen: generated code equals the original, fallbacks carry their note, cache reuse."""

from __future__ import annotations

import shutil

import casadi as ca
import numpy as np
import pytest

from drivelines.errors import ParameterError
from ems.mpc import codegen

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc")


def _qp_function(plugin: str, opts: dict) -> ca.Function:
    """A small parametric QP (the shape of the MPC's condensed QP): p -> (x*, cost)."""
    n = 6
    rng = np.random.default_rng(3)
    m = rng.standard_normal((n, n))
    h = m @ m.T + n * np.eye(n)
    a = np.tril(np.ones((n, n)))
    solver = ca.conic("qp", plugin, {"h": ca.DM(h).sparsity(), "a": ca.DM(a).sparsity()}, opts)
    p = ca.MX.sym("p", n)
    u = ca.MX.sym("u")
    sol = solver(h=h, a=a, g=p, lba=-u, uba=u, lbx=-0.5, ubx=0.5)
    return ca.Function("qp_fn", [p, u], [sol["x"], sol["cost"]], ["p", "u"], ["x", "cost"])


def _plain_function() -> ca.Function:
    x = ca.SX.sym("x", 3)
    y = ca.SX.sym("y", 2, 2)
    return ca.Function("plain", [x, y], [ca.sin(x) * ca.sum1(ca.vec(y)), y @ y.T + 1])


@needs_gcc
def test_generated_qp_solve_equals_the_original_and_the_cache_is_reused(tmp_path):
    fn = _qp_function("daqp", {"error_on_fail": False})
    first = codegen.compile_function(fn, "qp_daqp_test", folder=tmp_path)
    assert first.compiled and first.note is None and not first.cached
    assert first.library is not None and first.library.parent == tmp_path
    stamp = first.library.stat().st_mtime_ns
    rng = np.random.default_rng(0)
    for _ in range(5):
        p, u = rng.standard_normal(6) * 3.0, 0.4
        x_ref, c_ref = (np.asarray(v.full()).ravel() for v in fn(p, u))
        x_ext, c_ext = (np.asarray(v.full()).ravel() for v in first.function(p, u))
        np.testing.assert_allclose(x_ext, x_ref, rtol=0, atol=1e-9)
        np.testing.assert_allclose(c_ext, c_ref, rtol=0, atol=1e-9)
        assert np.max(np.abs(x_ref)) > 0.1  # a QP with an active set, not a trivial zero
    again = codegen.compile_function(fn, "qp_daqp_test", folder=tmp_path)
    assert again.cached and again.library == first.library
    assert again.library.stat().st_mtime_ns == stamp  # not rebuilt
    assert list(tmp_path.glob("*.so")) == [first.library]


@needs_gcc
def test_compiled_function_through_a_buffer_and_matrix_outputs(tmp_path):
    fn = _plain_function()
    res = codegen.compile_function(fn, folder=tmp_path)
    assert res.compiled and res.function.name() == "plain"
    x, y = np.array([0.1, -0.2, 0.3]), np.array([[1.0, 2.0], [3.0, 4.0]])
    a_ref, b_ref = (np.asarray(v.full()) for v in fn(x, y))
    a, b = (np.asarray(v.full()) for v in res.function(x, y))
    np.testing.assert_allclose(a, a_ref, atol=1e-12)
    np.testing.assert_allclose(b, b_ref, atol=1e-12)
    # the low-overhead call LinearMPC uses: Function.buffer() on pre-allocated memory
    xb, yb, ab, bb = x.copy(), y.flatten(order="F"), np.zeros(3), np.zeros(4)
    buf, run = res.function.buffer()
    for i, arr in enumerate((xb, yb)):
        buf.set_arg(i, memoryview(arr))
    for i, arr in enumerate((ab, bb)):
        buf.set_res(i, memoryview(arr))
    run()
    np.testing.assert_allclose(ab, a_ref.ravel(), atol=1e-12)
    np.testing.assert_allclose(bb.reshape(2, 2, order="F"), b_ref, atol=1e-12)


def test_missing_compiler_falls_back_to_the_function_with_one_note(tmp_path, capsys):
    fn = _plain_function()
    res = codegen.compile_function(fn, folder=tmp_path, compiler="/nonexistent/bin/cc-missing")
    assert not res.compiled and res.function is fn and res.library is None
    assert "no C compiler" in (res.note or "")
    codegen.compile_function(fn, folder=tmp_path, compiler="/nonexistent/bin/cc-missing")
    err = capsys.readouterr().err
    assert err.count("no C compiler '/nonexistent/bin/cc-missing'") == 1  # one note
    assert list(tmp_path.glob("*.so")) == []


def test_failing_compiler_falls_back_with_its_message(tmp_path, capsys):
    false = shutil.which("false")
    if false is None:
        pytest.skip("no `false` command")
    fn = _plain_function()
    res = codegen.compile_function(fn, "broken_cc", folder=tmp_path, compiler=false)
    assert not res.compiled and res.function is fn
    assert "compiling the generated code failed" in (res.note or "")
    assert "compiling the generated code failed" in capsys.readouterr().err
    assert list(tmp_path.glob("*.so")) == []


def test_plugin_without_code_generation_falls_back_before_generating(tmp_path, capfd):
    fn = _qp_function("qpoases", {"printLevel": "none", "error_on_fail": False})
    capfd.readouterr()
    res = codegen.compile_function(fn, folder=tmp_path)
    assert not res.compiled and "QpoasesInterface" in (res.note or "")
    assert "WARNING" not in capfd.readouterr().out  # CasADi's own warning never printed


@needs_gcc
def test_generated_code_that_solves_differently_is_not_used(tmp_path, capsys):
    # hpipm's generated code (dense QP as a one-stage OCP) fails from its second call on
    n = 6
    opts = {"error_on_fail": False, "N": 1, "nx": [0, 0], "nu": [n, 0], "ng": [n, 0]}
    fn = _qp_function("hpipm", opts)
    args = [np.linspace(-5.0, 5.0, n), 0.4]
    res = codegen.compile_function(fn, "qp_hpipm_test", folder=tmp_path, check=args)
    assert not res.compiled and res.function is fn
    assert "qp_hpipm_test" in (res.note or "") and "at the check inputs" in capsys.readouterr().err
    ok = codegen.compile_function(
        _qp_function("daqp", {}), "qp_daqp_ok", folder=tmp_path, check=args
    )
    assert ok.compiled and ok.note is None


def test_bad_name_is_refused():
    with pytest.raises(ParameterError, match="not a C identifier"):
        codegen.compile_function(_plain_function(), "not-an identifier")


def test_cache_folder_order(tmp_path, monkeypatch):
    given = tmp_path / "given"
    monkeypatch.setenv("DRIVELINES_CODEGEN_DIR", str(given))
    assert codegen.cache_folder() == given and given.is_dir()
    monkeypatch.delenv("DRIVELINES_CODEGEN_DIR")
    default = codegen.cache_folder()  # the package's __pycache__ or the user cache
    assert default.name == "codegen" and default.parent.name in ("__pycache__", "drivelines")
