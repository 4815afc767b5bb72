"""A disk cache of compiled models, so a fresh process gets its numbers without SymPy.

Compiling a topology needs SymPy (about 0.5 s to import and 0.1-1 s to derive); simulations and
energy management only need the model's numeric form (:class:`~drivelines.model.numeric_form.
NumericForm`: generated numpy code) and a few names. :func:`compile_cached` stores that form
once per topology and returns a :class:`CachedModel` that evaluates it; anything symbolic asked
of a :class:`CachedModel` (``A``, ``equations()``, ``to_fmu()``, ...) compiles the topology then,
transparently.

The key is the SHA-256 of the topology's TOML text (:meth:`Topology.to_toml`, which loads back
into the same model), the compile mode, the source of every module of :mod:`drivelines.model`
and the SymPy version: any change to the topology or to the compiler gives a new entry.
Entries are small JSON files in ``$DRIVELINES_CACHE_DIR``, else ``$XDG_CACHE_HOME/drivelines``,
else ``~/.cache/drivelines`` (``DRIVELINES_CACHE_DIR=off`` disables the cache). An unreadable or
damaged entry is ignored and rewritten; an unwritable location only means no cache.
Models with kinematic loop constraints are not cached (checking them needs SymPy).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from dataclasses import asdict
from functools import cache
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

from drivelines.errors import DrivelineError
from drivelines.model.numeric_form import NumericForm, NumericModel, resolve_parameters

if TYPE_CHECKING:
    from drivelines.model.driveline_model import DrivelineModel
    from drivelines.model.topology import Topology

__all__ = ["CACHE_DIR_ENV", "CachedModel", "cache_dir", "compile_cached"]

#: Environment variable naming the cache folder (``off`` disables the cache).
CACHE_DIR_ENV = "DRIVELINES_CACHE_DIR"
#: Version of the entry layout; bump when the stored fields change.
_FORMAT = 1


def cache_dir() -> Path | None:
    """The cache folder (not created here), or None when the cache is switched off."""
    env = os.environ.get(CACHE_DIR_ENV)
    if env is not None:
        return None if env.strip().lower() in {"", "off", "0", "none"} else Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "drivelines"


@cache
def _code_fingerprint() -> str:
    """SHA-256 of every module of drivelines.model and the SymPy version."""
    h = hashlib.sha256(f"format {_FORMAT}".encode())
    for path in sorted(Path(__file__).parent.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    try:
        h.update(metadata.version("sympy").encode())
    except metadata.PackageNotFoundError:  # pragma: no cover - sympy is a dependency
        pass
    return h.hexdigest()


def _key(topology: Topology, mode: object) -> str:
    text = topology.to_toml()
    h = hashlib.sha256(_code_fingerprint().encode())
    h.update(text.encode())
    h.update(json.dumps(mode, sort_keys=True, default=str).encode())
    return h.hexdigest()


class CachedModel:
    """A compiled model read from the cache: numeric evaluation without SymPy.

    It has the names of :class:`~drivelines.model.DrivelineModel` that describe the model
    (``name``, ``states``, ``inputs``, ``outputs``, ``parameters``, ``groups``, ``wheel``, ...)
    and :meth:`numeric`; every other attribute compiles the topology (once) and is taken from
    the compiled :class:`~drivelines.model.DrivelineModel` (:attr:`compiled`).
    """

    def __init__(self, data: Mapping[str, Any], topology: Topology, mode: object) -> None:
        self.name: str = data["name"]
        self.mode: dict = dict(data["mode"])
        self.states: tuple[str, ...] = tuple(data["states"])
        self.inputs: tuple[str, ...] = tuple(data["inputs"])
        self.disturbances: tuple[str, ...] = tuple(data["disturbances"])
        self.outputs: tuple[str, ...] = tuple(data["outputs"])
        self.parameters: dict[str, float] = {k: float(v) for k, v in data["parameters"].items()}
        self.groups: dict[str, tuple[str, ...]] = {k: tuple(v) for k, v in data["groups"].items()}
        self.wheel: str = data["wheel"]
        self.wheels: tuple[str, ...] = tuple(data["wheels"])
        self.reduction: str | None = data["reduction"]
        form = dict(data["numeric_form"])
        form["shapes"] = tuple(tuple(s) for s in form["shapes"])
        for name in ("states", "inputs", "outputs", "parameter_names", "speed_blocks"):
            form[name] = tuple(form[name])
        self.numeric_form = NumericForm(**form)
        self._topology = topology
        self._mode = mode
        self._compiled: DrivelineModel | None = None

    def resolve_parameters(self, params: Mapping[str, object] | None = None) -> dict[str, float]:
        """Defaults overridden by ``params`` (as :meth:`DrivelineModel.resolve_parameters`)."""
        return resolve_parameters(self.name, self.parameters, params)

    def numeric(self, params: Mapping[str, object] | None = None) -> NumericModel:
        """The model at a parameter set (as :meth:`DrivelineModel.numeric`, same numbers)."""
        return self.numeric_form.evaluate(self.resolve_parameters(params))

    @property
    def compiled(self) -> DrivelineModel:
        """The symbolic model (the topology is compiled on first use)."""
        if self._compiled is None:
            self._compiled = _compile(self._topology, self._mode)
        return self._compiled

    def __getattr__(self, name: str) -> Any:
        # only called for names not set in __init__: the symbolic parts and the methods
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self.compiled, name)

    def __repr__(self) -> str:
        return f"CachedModel({self.name!r}, states={self.states}, inputs={self.inputs})"


def _compile(topology: Topology, mode: object) -> DrivelineModel:
    return topology.compile(mode)  # type: ignore[arg-type]


def _entry(model: DrivelineModel) -> dict[str, Any]:
    return {
        "format": _FORMAT,
        "name": model.name,
        "mode": {str(k): v for k, v in model.mode.items()},
        "states": list(model.states),
        "inputs": list(model.inputs),
        "disturbances": list(model.disturbances),
        "outputs": list(model.outputs),
        "parameters": {k: float(v) for k, v in model.parameters.items()},
        "groups": {k: list(v) for k, v in model.groups.items()},
        "wheel": model.wheel,
        "wheels": list(model.wheels),
        "reduction": model.reduction,
        "numeric_form": {
            k: v for k, v in asdict(model.numeric_form).items() if not k.startswith("_")
        },
    }


def _read(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("format") == _FORMAT else None


def _write(path: Path, data: dict[str, Any]) -> None:
    from drivelines.fileio import write_atomic

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, lambda fh: json.dump(data, fh))
    except (OSError, DrivelineError):
        pass  # an unwritable cache only costs the next process a compile


def compile_cached(topology: Topology, mode: object = None) -> DrivelineModel | CachedModel:
    """Compile ``topology`` (in ``mode``) or read its numeric form from the disk cache.

    Parameters
    ----------
    topology : Topology
        The driveline.
    mode : optional
        As for :meth:`Topology.compile` (None: the topology's default mode).

    Returns
    -------
    DrivelineModel or CachedModel
        The compiled model when it was compiled in this call (its entry is then written), a
        :class:`CachedModel` when the cache held it. Both give identical :meth:`numeric`
        results; a model with kinematic loop constraints is always compiled.
    """
    folder = cache_dir()
    if folder is None:
        return _compile(topology, mode)
    path = folder / f"model-{_key(topology, mode)}.json"
    data = _read(path)
    if data is not None:
        try:
            return CachedModel(data, topology, mode)
        except (KeyError, TypeError, ValueError):
            pass  # a damaged entry: compile and rewrite it
    model = _compile(topology, mode)
    if not model.loop_constraints:
        _write(path, _entry(model))
    return model
