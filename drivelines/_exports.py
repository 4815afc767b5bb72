"""Package-level names resolved on first use (PEP 562).

A package lists its modules; ``from drivelines.sim import backward`` imports the modules in that
order until one declares the name in its ``__all__``. The package's public names are then its
modules' ``__all__`` (one definition: the module's), importing the package costs nothing, and a
module split behind it does not change what callers import.
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable, Sequence
from typing import Any


def lazy_exports(
    package: str, modules: Sequence[str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """Return the ``__getattr__`` and ``__dir__`` of ``package`` exporting ``modules``' names.

    Parameters
    ----------
    package : str
        The package's dotted name (``__name__`` in its ``__init__``).
    modules : sequence of str
        Submodule names (relative to ``package``) whose ``__all__`` the package exports, in the
        order they are searched.
    """

    def __getattr__(name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        if importlib.util.find_spec(f"{package}.{name}") is not None:
            # a submodule (``from drivelines.model import templates``): import only it
            return importlib.import_module(f"{package}.{name}")
        for mod in modules:
            module = importlib.import_module(f"{package}.{mod}")
            if name in getattr(module, "__all__", ()):
                return getattr(module, name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        names: set[str] = set()
        for mod in modules:
            names.update(getattr(importlib.import_module(f"{package}.{mod}"), "__all__", ()))
        return sorted(names | set(modules))

    return __getattr__, __dir__
