"""One definition of each physical step for numpy and for compiled (numba) loops.

The steps (battery, APU rules, strategy costs) are plain Python functions written with
:func:`sel` for choices and ufuncs (``np.maximum``, ``np.sqrt``, ``&``) for the rest, so that

* called from Python on arrays they run as vectorised numpy (no numba import: ``drivelines``
  does not need numba and its commands do not pay for loading it);
* referenced from numba-compiled code (``ems.strategies._fast_loop``, the DP stage model) they are compiled
  from the same source, scalar by scalar, after :func:`register` (``numba.extending
  .register_jitable``, inlined) — there is no hand-kept compiled twin.

Write ``sel(c, a, b)`` for ``np.where`` (a scalar ``a if c else b`` when compiled),
``np.logical_not`` for negation and non-short-circuit ``&``/``|`` on booleans.

Where the compiled code is cached (:func:`configure_cache`, called by every module that
compiles with ``cache=True`` before its first decorator): ``NUMBA_CACHE_DIR`` when the user set
it, else the package's ``__pycache__`` when it is writable, else a user cache folder
(``$XDG_CACHE_HOME/drivelines/numba`` or ``~/.cache/drivelines/numba``); when none is
writable, a temporary folder removed at exit (no caching across runs) with one note on stderr.
A run that has to compile says so once on stderr when stderr is a terminal (about
:data:`COMPILE_SECONDS` s).
"""

from __future__ import annotations

import atexit
import os
import shutil
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["COMPILE_SECONDS", "cache_location", "configure_cache", "jitable", "register", "sel"]

#: What compiling the kernels of one command costs when nothing is cached, s (measured with an
#: empty cache, docs/limits.md: the strategies' loop and the DP kernels).
COMPILE_SECONDS = 30
_CACHE: dict[str, Any] = {}  # "dir": the folder chosen (None: in the package), "kind"

_JITABLE: list[tuple[Callable, str]] = []
_REGISTERED = False


def _writable(folder: Path) -> bool:
    """Whether files can be created in ``folder`` (made if missing); tried, not ``os.access``
    (which says yes to root on a read-only mount)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".drivelines-probe-"):
            pass
    except OSError:
        return False
    return True


def _user_cache_root() -> Path:
    xdg = os.environ.get("XDG_CACHE_HOME")
    return Path(xdg) if xdg else Path.home() / ".cache"


def cache_location(module_file: str) -> tuple[str | None, str]:
    """Where numba's cache of ``module_file`` goes: ``(folder, kind)``.

    ``folder`` is ``None`` for the package's own ``__pycache__``; ``kind`` is ``"user"``
    (``NUMBA_CACHE_DIR``), ``"package"``, ``"user-cache"`` or ``"none"`` (nothing writable:
    ``folder`` is then ``None`` and the caller makes a temporary one).
    """
    given = os.environ.get("NUMBA_CACHE_DIR")
    if given and _writable(Path(given)):
        return given, "user"
    if not given and _writable(Path(module_file).resolve().parent / "__pycache__"):
        return None, "package"
    folder = _user_cache_root() / "drivelines" / "numba"
    if _writable(folder):
        return str(folder), "user-cache"
    return None, "none"


def _stderr_is_terminal() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def _has_index(folder: Path, stem: str) -> bool:
    try:
        return any(folder.rglob(f"{stem}.*.nbi"))
    except OSError:
        return False


def configure_cache(module_file: str) -> None:
    """Choose numba's cache folder before ``module_file`` (a module with ``cache=True``
    functions) defines them, and say on stderr, once, when this run will compile.

    Sets ``NUMBA_CACHE_DIR`` (and numba's config when numba is already imported) unless the
    package folder is writable; see the module docstring for the order.
    """
    if "kind" not in _CACHE:
        folder, kind = cache_location(module_file)
        if kind == "none":
            folder = tempfile.mkdtemp(prefix="drivelines-numba-")
            atexit.register(shutil.rmtree, folder, True)
            print(
                "drivelines: note: no writable numba cache folder (tried "
                f"{os.environ.get('NUMBA_CACHE_DIR') or 'the package folder'} and "
                f"{_user_cache_root() / 'drivelines' / 'numba'}): every run compiles the "
                f"kernels first, about {COMPILE_SECONDS} s; set NUMBA_CACHE_DIR to a "
                "writable folder to keep them",
                file=sys.stderr,
            )
        if folder is not None:
            os.environ["NUMBA_CACHE_DIR"] = folder
            numba = sys.modules.get("numba")
            if numba is not None:  # imported already: its config read the old value
                numba.config.CACHE_DIR = folder
        _CACHE.update(dir=folder, kind=kind, noted=kind == "none")
    if _CACHE["noted"] or not _stderr_is_terminal():
        return  # the compile note is for a person waiting at a terminal, not for logs
    path = Path(module_file).resolve()
    where = Path(_CACHE["dir"]) if _CACHE["dir"] else path.parent / "__pycache__"
    if not _has_index(where, path.stem):
        _CACHE["noted"] = True
        print(
            f"drivelines: note: compiling the numba kernels (first run, about "
            f"{COMPILE_SECONDS} s; then cached in {where})",
            file=sys.stderr,
        )


def sel(cond: Any, a: Any, b: Any) -> Any:
    """``np.where(cond, a, b)``; in compiled code the scalar ``a if cond else b``."""
    return np.where(cond, a, b)


def jitable(fn: Callable | None = None, *, inline: str = "always") -> Callable:
    """Mark a step function as compiled-callable (registered by :func:`register`).

    ``inline="always"`` inlines it in numba's IR (straight-line step functions: a grid loop
    around them then vectorises); functions with loops use ``"never"`` (LLVM still inlines
    small ones; numba's IR inliner mishandles their variables).
    """

    def mark(f: Callable) -> Callable:
        _JITABLE.append((f, inline))
        return f

    return mark if fn is None else mark(fn)


def register() -> None:
    """Make :func:`sel` and every :func:`jitable` function callable from numba code (inlined).

    Called by the modules that compile loops (``ems.strategies._fast_loop``) before defining them; needs
    numba.
    """
    global _REGISTERED
    if _REGISTERED:
        return
    from numba.core import types
    from numba.extending import intrinsic, overload, register_jitable

    @intrinsic
    def _select(typingctx, cond, a, b):
        """LLVM ``select``: a branch-free choice that stays vectorisable."""
        kind = typingctx.unify_types(a, b)
        if kind is None or not isinstance(cond, (types.Boolean, types.BooleanLiteral)):
            return None
        sig = kind(cond, a, b)

        def codegen(context, builder, signature, args):
            c, x, y = args
            x = context.cast(builder, x, signature.args[1], kind)
            y = context.cast(builder, y, signature.args[2], kind)
            return builder.select(context.cast(builder, c, signature.args[0], types.boolean), x, y)

        return sig, codegen

    @overload(sel, inline="always")
    def _sel(cond, a, b):
        def impl(cond, a, b):
            return _select(cond, a, b)

        return impl

    for fn, inline in _JITABLE:
        register_jitable(inline=inline)(fn)
    _REGISTERED = True
