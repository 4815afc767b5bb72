"""What every driveline block is made of: kinematic relations, loads, and the :class:`Block`
base class with its keyword checking (the concrete blocks are in :mod:`drivelines.model.blocks`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar

from drivelines.errors import BlockArgumentError, suggest

__all__ = ["Block", "Load", "Relation"]


@dataclass(frozen=True)
class Relation:
    """A homogeneous linear kinematic relation ``sum(coeff * speed) = 0`` between speed variables.

    ``coeffs`` maps a speed-variable name to a coefficient given as a tuple
    ``(constant, parameter name or None, power)``: the coefficient is ``constant * p**power``.
    Two-term relations with coefficients ``(1, -ratio)`` are gear-like; longer ones are planetary.
    """

    block: str
    terms: tuple[tuple[str, float, str | None, int], ...]

    @property
    def variables(self) -> tuple[str, ...]:
        return tuple(t[0] for t in self.terms)


@dataclass(frozen=True)
class Load:
    """A contribution of a block to the equations of motion.

    kind is one of ``inertia`` (parameter on ``var``), ``friction`` (viscous, on ``var``),
    ``torque`` (an input torque acting on ``var``), ``spring`` (stiffness and damping parameters
    between ``var`` and ``var2``, twist ``theta(var) - theta(var2)``), ``mass`` (vehicle mass
    acting through the radius parameter on ``var``), ``road`` (road load through the radius).
    """

    kind: str
    block: str
    var: str
    param: str | None = None
    param2: str | None = None
    var2: str | None = None


def _check_arguments(cls: type[Block], args: tuple, kwargs: dict) -> None:
    """Refuse a bad block call with one line naming kind, name and keyword (not a bare TypeError).

    Only the name is positional: the dataclass field order is an implementation detail (a
    ``Transmission`` inherits ``Gear``'s ``ratio`` as its second field, so ``Transmission("tr",
    (3.0, 2.0))`` would set the wrong one). Keywords must be in the block's ``fields`` (the TOML
    vocabulary); an inherited dataclass field outside it (``ratio`` on a transmission) is accepted
    only at its default, which is what :func:`dataclasses.replace` passes along.
    """
    kind = getattr(cls, "kind", cls.__name__.lower())
    name = args[0] if args else kwargs.get("name")
    where = f"{kind} {name!r}" if isinstance(name, str) else kind
    vocabulary = tuple(cls.fields)
    if len(args) > 1:
        extra = ", ".join(repr(a) for a in args[1:])
        raise BlockArgumentError(
            f"{where}: only the name is positional, got {len(args) - 1} more ({extra}); "
            f"give the others as keywords: {', '.join(vocabulary) or 'none accepted'}"
        )
    if args and "name" in kwargs:
        raise BlockArgumentError(f"{where}: name given twice (positionally and as name=)")
    if "name" not in kwargs and not args:
        raise BlockArgumentError(f"{kind}: missing the block name ({cls.__name__}('name', ...))")
    defaults = {f.name: f.default for f in dataclasses.fields(cls) if f.init}
    for key, value in kwargs.items():
        if key == "name" or key in vocabulary:
            continue
        if key in defaults and value is defaults[key]:
            continue  # an inherited field left at its default (dataclasses.replace)
        hint = cls.keyword_hints.get(key, "")
        raise BlockArgumentError(
            f"{where}: unknown keyword '{key}' ("
            + (f"{hint}; " if hint else "")
            + f"{suggest(key, vocabulary)})"
        )


class _BlockMeta(type):
    """Checks the arguments of every block construction once, for all block classes."""

    def __call__(cls, *args, **kwargs):
        _check_arguments(cls, args, kwargs)
        return super().__call__(*args, **kwargs)


@dataclass(frozen=True)
class Block(metaclass=_BlockMeta):
    """Base class of every driveline block.

    Parameters
    ----------
    name : str
        Unique block name within a topology (thesis abbreviations: ``ice``, ``cl``, ``tr``...).
    """

    name: str
    kind: ClassVar[str] = "block"
    #: Port names; the first is the upstream (mover side) default, the last the downstream default.
    port_names: ClassVar[tuple[str, ...]] = ("in", "out")
    #: Keyword arguments accepted from a TOML file besides ``kind`` (and from the DSL besides
    #: ``name``).
    fields: ClassVar[tuple[str, ...]] = ()
    #: Keyword -> why it is refused, for keywords a user may expect (``ratio`` on a transmission).
    keyword_hints: ClassVar[dict[str, str]] = {}

    # -- description -------------------------------------------------------------------------
    def variables(self, mode: object = None) -> tuple[str, ...]:
        """Names of the block's speed variables in the given mode."""
        return (self.name,)

    def port_variable(self, port: str, mode: object = None) -> str:
        """The speed variable a port sits on."""
        return self.name

    def speed_variable(self, mode: object = None) -> str:
        """The variable reported as "the block's speed" (its output shaft)."""
        return self.port_variable(self.port_names[-1], mode)

    def relations(self, mode: object = None) -> list[Relation]:
        """Kinematic relations between the block's own speed variables."""
        return []

    def loads(self, mode: object = None) -> list[Load]:
        """Inertia, friction, input-torque, compliance and road-load contributions."""
        return []

    def parameters(self, mode: object = None) -> dict[str, float]:
        """Parameter name -> default value for every symbol this block contributes."""
        return {}

    def modes(self) -> tuple[str, ...]:
        """Valid mode values (empty when the block has no modes)."""
        return ()

    def default_mode(self) -> object:
        return None

    def parse_mode(self, value: object) -> object:
        """Turn a user-given mode value into the block's mode (``ValueError`` naming choices)."""
        raise ValueError(f"{self.kind} '{self.name}' has no modes")

    def problems(self) -> list[str]:
        """Every problem of this block's own parameters (empty when it is valid)."""
        return []

    # -- helpers -----------------------------------------------------------------------------
    def _where(self) -> str:
        return f"{self.kind} '{self.name}'"

    def _check_number(
        self, label: str, value: object, *, positive: bool = False, optional: bool = True
    ) -> list[str]:
        if value is None:
            return [] if optional else [f"{self._where()}: {label} is required"]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return [f"{self._where()}: {label} must be a number, got {value!r}"]
        if not math.isfinite(value):
            return [f"{self._where()}: {label} must be finite, got {value!r}"]
        if positive and value <= 0:
            return [f"{self._where()}: {label} must be > 0, got {value:g}"]
        if not positive and value < 0:
            return [f"{self._where()}: {label} must be >= 0, got {value:g}"]
        return []

    def _inertia_loads(
        self, var: str, J: float | None, b: float | None, suffix: str = ""
    ) -> list[Load]:
        out = []
        if J is not None:
            out.append(Load("inertia", self.name, var, f"J{suffix}_{self.name}"))
        if b is not None:
            out.append(Load("friction", self.name, var, f"b{suffix}_{self.name}"))
        return out

    def _inertia_params(self, J: float | None, b: float | None, suffix: str = "") -> dict:
        out = {}
        if J is not None:
            out[f"J{suffix}_{self.name}"] = float(J)
        if b is not None:
            out[f"b{suffix}_{self.name}"] = float(b)
        return out
