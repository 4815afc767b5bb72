"""Code generation for a CasADi ``Function`` (the MPC's QP solve): C source, gcc, a cached
shared library, loaded back.

:func:`compile_function` writes the C code of a Function with CasADi's ``CodeGenerator``,
compiles it with the C compiler (``$CC`` or ``gcc``, ``-O3 -shared -fPIC``) into a cache
folder, keyed by a hash of the generated source, the compile command and the CasADi version, and
loads it as a ``casadi.external`` Function with the same inputs and outputs as the original.
Call it through ``Function.buffer()`` (pre-allocated numpy memory) where the call overhead
matters: a plain call from Python costs about 20 µs by itself (docs/mpc_performance.md).

What can be generated (CasADi 3.8.2 wheel, measured by ``benchmarks/bench_mpc_codegen.py``,
docs/mpc_performance.md): the conic plugins ``qrqp`` (self-contained), ``daqp``, ``osqp`` and
``highs`` (their headers and libraries ship in the CasADi wheel: the compile adds
``-I``/``-L``/``-l`` for them); ``qpoases``, ``proxqp``, ``piqp`` and ``ipqp`` cannot (CasADi
writes an ``#error`` into the source), nor can ``ipopt``; ``hpipm`` (a dense QP passed as a
one-stage OCP) generates and compiles, but its generated code fails from the second call on.
When the Function cannot be generated, no compiler is found, the compile fails, or the compiled
Function does not reproduce the original at the ``check`` inputs, the original Function is
returned, with one note on stderr per reason and the reason in :attr:`CompileResult.note`.

Where the libraries go: ``$DRIVELINES_CODEGEN_DIR`` when set, else the package's
``ems/mpc/__pycache__/codegen`` when writable, else ``$XDG_CACHE_HOME/drivelines/codegen``
(``~/.cache/drivelines/codegen``), else a temporary folder removed at exit (the numba cache
rules of :mod:`drivelines.components._jit`).
"""

from __future__ import annotations

import atexit
import hashlib
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from drivelines.components._jit import _user_cache_root, _writable
from drivelines.errors import ParameterError

__all__ = [
    "NOT_GENERATABLE",
    "CompileResult",
    "cache_folder",
    "compile_function",
    "compiled",
]

#: CasADi classes whose code generation writes ``#error`` (measured with CasADi 3.8.2);
#: checked before generating, so that CasADi's warning is not printed. Any other class
#: that cannot be generated is caught by the ``#error`` scan of the source.
NOT_GENERATABLE = frozenset(
    {
        "QpoasesInterface",
        "ProxqpInterface",
        "PiqpInterface",
        "Ipqp",
        "IpoptInterface",
        "BonminInterface",
    }
)
#: Libraries of the CasADi wheel that generated code of a plugin links: include marker ->
#: (extra include folders under casadi/include, libraries).
_LIBRARIES: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "<daqp/": ((), ("daqp",)),
    "<osqp/": ((), ("osqp",)),
    "highs_c_api.h": (("highs",), ("highs",)),
    "<hpipm": ((), ("hpipm", "blasfeo")),
}
_FLAGS = ("-O3", "-shared", "-fPIC")
_NOTED: set[str] = set()
_TEMP: list[Path] = []


@dataclass(frozen=True)
class CompileResult:
    """What :func:`compile_function` made.

    Attributes
    ----------
    function : casadi.Function
        The compiled Function (``casadi.external``) or, on fallback, the original.
    compiled : bool
        Whether ``function`` runs the generated code.
    note : str or None
        Why it was not compiled (None when compiled).
    library : pathlib.Path or None
        The shared library (None on fallback).
    cached : bool
        True when the library was found in the cache (no compile in this call).
    seconds : float
        Wall time of generating and compiling, s (0 for a cache hit apart from generating).
    """

    function: ca.Function
    compiled: bool
    note: str | None
    library: Path | None
    cached: bool
    seconds: float


def cache_folder() -> Path:
    """The folder for the compiled libraries (see the module docstring for the order)."""
    given = os.environ.get("DRIVELINES_CODEGEN_DIR")
    if given and _writable(Path(given)):
        return Path(given)
    inside = Path(__file__).resolve().parent / "__pycache__" / "codegen"
    if not given and _writable(inside):
        return inside
    user = _user_cache_root() / "drivelines" / "codegen"
    if _writable(user):
        return user
    if not _TEMP:
        _TEMP.append(Path(tempfile.mkdtemp(prefix="drivelines-codegen-")))
        atexit.register(shutil.rmtree, _TEMP[0], True)
        _note(
            "no writable folder for the compiled MPC code (tried "
            f"{given or inside} and {user}): every run compiles again; set "
            "DRIVELINES_CODEGEN_DIR to a writable folder to keep it"
        )
    return _TEMP[0]


def _note(text: str) -> None:
    """One note per distinct text on stderr per process."""
    if text not in _NOTED:
        _NOTED.add(text)
        print(f"ems: note: {text}", file=sys.stderr)


def _not_generatable(fn: ca.Function) -> str | None:
    """The name and class of a Function inside ``fn`` that cannot be generated, if any."""
    inner = [fn, *fn.find_functions()]
    for f in inner:
        if f.class_name() in NOT_GENERATABLE:
            return f"{f.name()!r} ({f.class_name()})"
    return None


def _compile_command(compiler: str, source: Path, target: Path, text: str) -> list[str]:
    """gcc command line for ``source``, with the wheel's headers/libraries it includes."""
    root = Path(ca.__file__).resolve().parent
    cmd = [*shlex.split(compiler), *_FLAGS, str(source), "-o", str(target)]
    for marker, (includes, libs) in _LIBRARIES.items():
        if marker in text:
            cmd += [f"-I{root / 'include'}", *[f"-I{root / 'include' / i}" for i in includes]]
            cmd += [f"-L{root}", f"-Wl,-rpath,{root}", *[f"-l{lib}" for lib in libs]]
    return [*cmd, "-lm"]


def _fallback(fn: ca.Function, note: str, t0: float) -> CompileResult:
    _note(f"{note}; running the uncompiled CasADi Function {fn.name()!r}")
    return CompileResult(fn, False, note, None, False, time.perf_counter() - t0)


def compile_function(
    fn: ca.Function,
    name: str | None = None,
    *,
    compiler: str | None = None,
    folder: str | os.PathLike[str] | None = None,
    check: Sequence[Any] | None = None,
    check_tol: float = 1e-9,
) -> CompileResult:
    """Generate C code for ``fn``, compile it (cached) and load it; fall back to ``fn``.

    Parameters
    ----------
    fn : casadi.Function
        The Function (e.g. the MPC's parameters -> optimal plan).
    name : str, optional
        C identifier of the generated function (default ``fn.name()``).
    compiler : str, optional
        Compiler command (default ``$CC`` or ``gcc``).
    folder : path, optional
        Cache folder (default :func:`cache_folder`).
    check : sequence, optional
        Inputs at which the compiled Function must give the outputs of ``fn`` (within
        ``check_tol`` relative to ``1 + |output|``), else the fallback is taken: a plugin whose
        generated code solves differently (``hpipm`` on a dense QP, measured) is not used.
    check_tol : float
        Tolerance of ``check``.

    Returns
    -------
    CompileResult
        The compiled Function, or the original with the reason.

    Raises
    ------
    ParameterError
        ``name`` is not a C identifier.
    """
    t0 = time.perf_counter()
    name = name or fn.name()
    if not name.isidentifier() or not name.isascii():
        raise ParameterError(f"code generation: name {name!r} is not a C identifier")
    bad = _not_generatable(fn)
    if bad is not None:
        return _fallback(fn, f"{bad} cannot be code-generated", t0)
    compiler = compiler or os.environ.get("CC") or "gcc"
    if shutil.which(shlex.split(compiler)[0]) is None:
        return _fallback(fn, f"no C compiler {compiler!r} found", t0)
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    gen.add(_renamed(fn, name))
    text = gen.dump()
    if "#error" in text:
        return _fallback(fn, f"{fn.name()!r} cannot be code-generated (#error in the C code)", t0)
    out = Path(folder) if folder is not None else cache_folder()
    out.mkdir(parents=True, exist_ok=True)
    probe = _compile_command(compiler, Path("SRC"), Path("LIB"), text)
    digest = hashlib.sha256("\0".join([text, *probe, ca.CasadiMeta.version()]).encode())
    key = digest.hexdigest()[:16]
    library = out / f"{name}_{key}.so"
    cached = library.exists()
    if not cached:
        note = _build(compiler, text, library)
        if note is not None:
            return _fallback(fn, note, t0)
    try:
        ext = ca.external(name, str(library))
    except RuntimeError as exc:
        return _fallback(fn, f"loading {library} failed: {str(exc).splitlines()[0]}", t0)
    if check is not None:
        err = _mismatch(fn, ext, check)
        if err > check_tol:
            what = "fails when called" if err == float("inf") else f"differs by {err:.1e}"
            return _fallback(fn, f"the compiled {name!r} {what} at the check inputs", t0)
    return CompileResult(ext, True, None, library, cached, time.perf_counter() - t0)


def _mismatch(fn: ca.Function, ext: ca.Function, args: Sequence[Any]) -> float:
    """Largest relative difference of the outputs of ``fn`` and ``ext`` at ``args``, over three
    calls in a row (generated code that keeps a broken state between calls fails the later
    ones); ``inf`` when a call of ``ext`` fails."""
    ref = [np.asarray(ca.DM(a).full()) for a in fn.call(list(args))]
    worst = 0.0
    for _ in range(3):
        try:
            got = [np.asarray(ca.DM(b).full()) for b in ext.call(list(args))]
        except RuntimeError:
            return float("inf")
        for a, b in zip(ref, got, strict=True):
            worst = max(worst, float(np.max(np.abs(a - b) / (1.0 + np.abs(a)), initial=0.0)))
    return worst


def _renamed(fn: ca.Function, name: str) -> ca.Function:
    """``fn`` under the C name ``name`` (a call node; CasADi inlines nothing)."""
    if fn.name() == name:
        return fn
    args = fn.mx_in()
    return ca.Function(name, args, fn.call(args), fn.name_in(), fn.name_out())


def _build(compiler: str, text: str, library: Path) -> str | None:
    """Compile ``text`` into ``library`` (atomically); the failure as a note, else None."""
    with tempfile.TemporaryDirectory(prefix="codegen-", dir=library.parent) as tmp:
        source = Path(tmp) / (library.stem + ".c")
        source.write_text(text)
        target = Path(tmp) / library.name
        cmd = _compile_command(compiler, source, target, text)
        try:
            run = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        except (OSError, subprocess.SubprocessError) as exc:
            return f"the C compiler failed to run ({shlex.join(cmd[:1])}: {exc})"
        if run.returncode != 0 or not target.exists():
            first = (run.stderr.strip().splitlines() or ["no message"])[0]
            return f"compiling the generated code failed ({cmd[0]} exit {run.returncode}: {first})"
        os.replace(target, library)
    return None


def compiled(
    fn: ca.Function, name: str | None = None, check: Sequence[Any] | None = None
) -> ca.Function:
    """The compiled version of ``fn`` (``casadi.external``), or ``fn`` with a note on stderr.

    Parameters
    ----------
    fn : casadi.Function
        Function to generate and compile.
    name : str, optional
        C identifier (default ``fn.name()``).
    check : sequence, optional
        Inputs at which the compiled Function must reproduce ``fn`` (see
        :func:`compile_function`).

    Returns
    -------
    casadi.Function
        Same inputs and outputs as ``fn``.
    """
    return compile_function(fn, name, check=check).function
