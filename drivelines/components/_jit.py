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
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["jitable", "register", "sel"]

_JITABLE: list[tuple[Callable, str]] = []
_REGISTERED = False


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
