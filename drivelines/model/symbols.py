"""How a parameter name becomes a SymPy symbol (shared by the compiler and the model)."""

from __future__ import annotations

import sympy as sp

__all__ = ["parameter_symbol"]


def parameter_symbol(name: str) -> sp.Symbol:
    """The SymPy symbol used for a model parameter (all parameters are positive reals)."""
    return sp.Symbol(name, positive=True)
