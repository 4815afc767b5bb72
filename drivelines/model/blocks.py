"""Driveline blocks: frozen descriptions of components, turned into one intermediate form.

Every block describes itself through three things the compiler needs and nothing else:

* its **speed variables** (one per rigid part of the block) and which variable each **port**
  sits on;
* its **kinematic relations** between those variables (a gear: ``w_in = i * w_out``; a planetary:
  ``w_sun + gamma * w_ring - (1 + gamma) * w_carrier = 0``);
* its **loads**: inertia and viscous friction on a speed variable, an input torque (movers), a
  compliance between two variables (flexible shafts), the road load and vehicle mass (wheel).

This mirrors the ``to_loads()`` pattern of ``sympy.physics.mechanics`` actuators. Blocks never raise
on construction; :meth:`Block.problems` lists what is wrong so a topology can report every problem
at once.

Parameter names follow ``<quantity>_<block>`` (``J_mot``, ``b_ice``, ``i_fd``, ``k_ds``,
``gamma_pg``); the wheel's are ``J_wh``-style plus ``r_<wheel>`` and the vehicle mass ``m``
(``m_<wheel>``, each wheel's share, when a topology has several wheel blocks).
Conventions (thesis Eq. 4.1-4.2): a ratio ``i`` divides speed going towards the wheel and
multiplies torque; a gear's inertia and friction act on its output shaft.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from drivelines.model.block_base import Block, Load, Relation

#: Modes a clutch accepts (``--mode cl=open``).
CLUTCH_STATES = ("engaged", "open")
#: Roles a mover may declare; only used for naming and for downstream components.
MOVER_ROLES = ("generic", "engine", "motor", "generator")


@dataclass(frozen=True)
class Mover(Block):
    """A torque source: engine, motor, generator or generic mover
    (thesis ``U_n``, ``J_n``, ``b_n``).

    It has an upstream port ``in`` (for in-line machines such as a P2 motor between clutch and
    gearbox, or a crankshaft-mounted machine) and a downstream port ``out``, both on its shaft.

    Parameters
    ----------
    name : str
        Block name; the input torque is ``U_<name>`` [N·m].
    J : float, optional
        Rotor inertia [kg·m²] (parameter ``J_<name>``).
    b : float, optional
        Viscous friction [N·m·s/rad] (parameter ``b_<name>``).
    role : str, optional
        ``generic``, ``engine``, ``motor`` or ``generator`` (informational, for naming and for
        downstream components).
    decoupled : bool, optional
        Set for a mover intentionally not linked to the wheels (a range extender's APU); its
        group is then not required to reach the wheel.
    """

    J: float | None = None
    b: float | None = None
    role: str = "generic"
    decoupled: bool = False
    kind: ClassVar[str] = "mover"
    fields: ClassVar[tuple[str, ...]] = ("J", "b", "role", "decoupled")

    @property
    def input_name(self) -> str:
        return f"U_{self.name}"

    def loads(self, mode=None):
        return self._inertia_loads(self.name, self.J, self.b) + [
            Load("torque", self.name, self.name, self.input_name)
        ]

    def parameters(self, mode=None):
        return self._inertia_params(self.J, self.b)

    def problems(self):
        out = self._check_number("J", self.J) + self._check_number("b", self.b)
        if self.role not in MOVER_ROLES:
            out.append(
                f"{self._where()}: role must be one of {', '.join(MOVER_ROLES)}, got {self.role!r}"
            )
        if not isinstance(self.decoupled, bool):
            out.append(f"{self._where()}: decoupled must be true or false, got {self.decoupled!r}")
        return out


@dataclass(frozen=True)
class Gear(Block):
    """A fixed ratio: final drive, belt, reduction gear (``w_in = ratio * w_out``).

    Parameters
    ----------
    ratio : float
        Speed ratio input/output [-], > 0; parameter ``i_<name>``.
    J : float, optional
        Inertia [kg·m²] on the output shaft (parameter ``J_<name>``).
    b : float, optional
        Viscous friction [N·m·s/rad] on the output shaft (parameter ``b_<name>``).
    """

    ratio: float | None = None
    J: float | None = None
    b: float | None = None
    kind: ClassVar[str] = "gear"
    fields: ClassVar[tuple[str, ...]] = ("ratio", "J", "b")

    def variables(self, mode=None):
        return (f"{self.name}.in", self.name)

    def port_variable(self, port, mode=None):
        return f"{self.name}.in" if port == "in" else self.name

    def _ratio_value(self, mode=None) -> float | None:
        return self.ratio

    def relations(self, mode=None):
        return [
            Relation(
                self.name,
                ((f"{self.name}.in", 1.0, None, 0), (self.name, -1.0, f"i_{self.name}", 1)),
            )
        ]

    def loads(self, mode=None):
        return self._inertia_loads(self.name, self.J, self.b)

    def parameters(self, mode=None):
        value = self._ratio_value(mode)
        out = {f"i_{self.name}": float(value) if isinstance(value, (int, float)) else 1.0}
        out.update(self._inertia_params(self.J, self.b))
        return out

    def problems(self):
        return (
            self._check_number("ratio", self.ratio, positive=True, optional=False)
            + self._check_number("J", self.J)
            + self._check_number("b", self.b)
        )


@dataclass(frozen=True)
class Transmission(Gear):
    """A gearbox with a list of ratios; the engaged gear (1-based) is a mode (``--mode tr=3``).

    The symbolic model carries the ratio as the parameter ``i_<name>``; its numeric value is the
    engaged gear's ratio unless overridden.

    Parameters
    ----------
    ratios : sequence of float
        Ratio of each gear [-], all > 0.
    gear : int
        Default engaged gear, 1-based.
    J : float, optional
        Inertia [kg·m²] on the output shaft (parameter ``J_<name>``).
    b : float, optional
        Viscous friction [N·m·s/rad] on the output shaft (parameter ``b_<name>``).
    """

    ratios: tuple[float, ...] = ()
    gear: int = 1
    kind: ClassVar[str] = "transmission"
    fields: ClassVar[tuple[str, ...]] = ("ratios", "gear", "J", "b")
    keyword_hints: ClassVar[dict[str, str]] = {
        "ratio": "a transmission takes ratios = [...], one per gear; for one speed give "
        "ratios = [3.0] or use a gear block"
    }

    def modes(self):
        # ratios may still be invalid here (problems() reports it): no gears then, no crash
        n = len(self.ratios) if isinstance(self.ratios, (list, tuple)) else 0
        return tuple(str(k) for k in range(1, n + 1))

    def default_mode(self):
        return self.gear

    def parse_mode(self, value):
        try:
            gear = int(str(value))
        except ValueError:
            gear = None
        n = len(self.modes())
        if gear is None or not 1 <= gear <= n:
            raise ValueError(f"{self._where()}: gear must be 1..{n}, got {value!r}")
        return gear

    def _ratio_value(self, mode=None):
        gear = self.gear if mode is None else mode
        try:
            return self.ratios[int(gear) - 1]
        except (IndexError, ValueError, TypeError):
            return None

    def problems(self):
        out = []
        if self.ratio is not None:  # reached only by bypassing the constructor check
            out.append(
                f"{self._where()}: ratio is not a transmission key; "
                "use ratios = [...], one per gear"
            )
        if not isinstance(self.ratios, (list, tuple)) or len(self.ratios) == 0:
            got = list(self.ratios) if isinstance(self.ratios, tuple) else self.ratios
            out.append(f"{self._where()}: ratios must be a non-empty list, got {got!r}")
        else:
            for k, r in enumerate(self.ratios, start=1):
                out += self._check_number(f"ratio of gear {k}", r, positive=True, optional=False)
            if (
                isinstance(self.gear, bool)
                or not isinstance(self.gear, int)
                or not (1 <= self.gear <= len(self.ratios))
            ):
                out.append(
                    f"{self._where()}: gear must be an integer 1..{len(self.ratios)}, "
                    f"got {self.gear!r}"
                )
        return out + self._check_number("J", self.J) + self._check_number("b", self.b)


@dataclass(frozen=True)
class Clutch(Block):
    """A clutch: ``engaged`` joins its two shafts, ``open`` splits them (a mode, not a multiplier).

    An open clutch transmits no torque, so the blocks above it become a separate degree of
    freedom in the compiled model. Its state is a mode (``--mode cl=open``, ``[modes.<name>]``).

    Mode values: ``engaged`` (also ``closed``, ``true``, ``1``) or ``open`` (also
    ``disengaged``, ``false``, ``0``).

    Parameters
    ----------
    engaged : bool, optional
        Default state: ``true`` engaged (joined), ``false`` open; a mode overrides it.
    """

    engaged: bool = True
    kind: ClassVar[str] = "clutch"
    fields: ClassVar[tuple[str, ...]] = ("engaged",)

    def modes(self):
        return CLUTCH_STATES

    def default_mode(self):
        return "engaged" if self.engaged else "open"

    def parse_mode(self, value):
        text = str(value).strip().lower()
        aliases = {
            "engaged": "engaged",
            "closed": "engaged",
            "true": "engaged",
            "1": "engaged",
            "open": "open",
            "disengaged": "open",
            "false": "open",
            "0": "open",
        }
        if text not in aliases:
            raise ValueError(f"{self._where()}: mode must be engaged or open, got {value!r}")
        return aliases[text]

    def _state(self, mode):
        return self.default_mode() if mode is None else mode

    def variables(self, mode=None):
        if self._state(mode) == "engaged":
            return (self.name,)
        return (f"{self.name}.in", self.name)

    def port_variable(self, port, mode=None):
        if port == "in" and self._state(mode) == "open":
            return f"{self.name}.in"
        return self.name

    def problems(self):
        if not isinstance(self.engaged, bool):
            return [f"{self._where()}: engaged must be true or false, got {self.engaged!r}"]
        return []


@dataclass(frozen=True)
class Shaft(Block):
    """A shaft: rigid (one speed), or flexible with stiffness ``k`` and damping ``c``.

    A flexible shaft has an upstream and a downstream speed and transmits
    ``k * twist + c * d(twist)/dt`` with twist = angle(in) - angle(out); its inertia, if given,
    is lumped on its downstream end (its output shaft, as for every other block).

    Parameters
    ----------
    k : float, optional
        Torsional stiffness [N·m/rad], > 0 (parameter ``k_<name>``); giving it makes the shaft
        flexible, with a twist state ``dtheta_<name>``.
    c : float, optional
        Torsional damping [N·m·s/rad], >= 0, flexible shafts only (parameter ``c_<name>``).
    J : float, optional
        Inertia [kg·m²] on the downstream end (parameter ``J_<name>``).
    b : float, optional
        Viscous friction [N·m·s/rad] on the downstream end (parameter ``b_<name>``).
    flexible : bool, optional
        ``true`` marks the shaft flexible explicitly (``k`` is then required); a shaft with
        ``k`` is flexible either way.
    """

    k: float | None = None
    c: float | None = None
    J: float | None = None
    b: float | None = None
    kind: ClassVar[str] = "shaft"
    fields: ClassVar[tuple[str, ...]] = ("k", "c", "J", "b", "flexible")
    flexible: bool | None = None

    @property
    def is_flexible(self) -> bool:
        return bool(self.flexible) or self.k is not None

    def variables(self, mode=None):
        return (f"{self.name}.in", self.name) if self.is_flexible else (self.name,)

    def port_variable(self, port, mode=None):
        if port == "in" and self.is_flexible:
            return f"{self.name}.in"
        return self.name

    def loads(self, mode=None):
        out = self._inertia_loads(self.name, self.J, self.b)
        if self.is_flexible:
            out.append(
                Load(
                    "spring",
                    self.name,
                    f"{self.name}.in",
                    f"k_{self.name}",
                    f"c_{self.name}" if self.c is not None else None,
                    self.name,
                )
            )
        return out

    def parameters(self, mode=None):
        out = self._inertia_params(self.J, self.b)
        if self.is_flexible:
            out[f"k_{self.name}"] = float(self.k) if isinstance(self.k, (int, float)) else 1.0
            if self.c is not None:
                out[f"c_{self.name}"] = float(self.c) if isinstance(self.c, (int, float)) else 0.0
        return out

    def problems(self):
        out = self._check_number("J", self.J) + self._check_number("b", self.b)
        if self.flexible is not None and not isinstance(self.flexible, bool):
            return out + [f"{self._where()}: flexible must be true or false, got {self.flexible!r}"]
        if self.flexible is False and self.k is not None:
            out.append(
                f"{self._where()}: flexible = false contradicts k = {self.k!r}; "
                "drop k for a rigid shaft"
            )
        if self.is_flexible:
            out += self._check_number("k", self.k, positive=True, optional=False)
            out += self._check_number("c", self.c)
        elif self.c is not None:
            out.append(
                f"{self._where()}: damping c given without stiffness k "
                "(a flexible shaft needs k > 0)"
            )
        return out


PLANETARY_PORTS = ("sun", "carrier", "ring")


@dataclass(frozen=True)
class Planetary(Block):
    """A simple planetary gear set with ports ``sun``, ``carrier`` and ``ring``.

    Willis relation: ``w_sun + gamma * w_ring = (1 + gamma) * w_carrier`` with
    ``gamma = Z_ring / Z_sun``; ideal torques
    ``T_sun : T_ring : T_carrier = 1 : gamma : -(1+gamma)``
    follow from it by virtual work.

    Parameters
    ----------
    gamma : float
        Ring-to-sun teeth ratio [-], > 0 (parameter ``gamma_<name>``).
    J_sun, J_carrier, J_ring : float, optional
        Member inertias [kg·m²] (parameters ``J_sun_<name>`` ...).
    """

    gamma: float | None = None
    J_sun: float | None = None
    J_carrier: float | None = None
    J_ring: float | None = None
    kind: ClassVar[str] = "planetary"
    port_names: ClassVar[tuple[str, ...]] = PLANETARY_PORTS
    fields: ClassVar[tuple[str, ...]] = ("gamma", "J_sun", "J_carrier", "J_ring")

    def variables(self, mode=None):
        return tuple(f"{self.name}.{p}" for p in PLANETARY_PORTS)

    def port_variable(self, port, mode=None):
        return f"{self.name}.{port}"

    def speed_variable(self, mode=None):
        return f"{self.name}.carrier"

    def relations(self, mode=None):
        g = f"gamma_{self.name}"
        return [
            Relation(
                self.name,
                (
                    (f"{self.name}.sun", 1.0, None, 0),
                    (f"{self.name}.ring", 1.0, g, 1),
                    (f"{self.name}.carrier", -1.0, None, 0),
                    (f"{self.name}.carrier", -1.0, g, 1),
                ),
            )
        ]

    def _member_inertias(self):
        return {"sun": self.J_sun, "carrier": self.J_carrier, "ring": self.J_ring}

    def loads(self, mode=None):
        return [
            Load("inertia", self.name, f"{self.name}.{m}", f"J_{m}_{self.name}")
            for m, J in self._member_inertias().items()
            if J is not None
        ]

    def parameters(self, mode=None):
        out = {
            f"gamma_{self.name}": float(self.gamma) if isinstance(self.gamma, (int, float)) else 1.0
        }
        for m, J in self._member_inertias().items():
            if J is not None:
                out[f"J_{m}_{self.name}"] = float(J)
        return out

    def problems(self):
        out = self._check_number("gamma", self.gamma, positive=True, optional=False)
        for m, J in self._member_inertias().items():
            out += self._check_number(f"J_{m}", J)
        return out


@dataclass(frozen=True)
class Wheel(Block):
    """Wheels and the vehicle body: radius, wheel inertia, (share of the) vehicle mass, road load.

    The vehicle's translational inertia appears as ``m * r**2`` on the wheel speed, the road load
    ``F_road`` as the torque ``F_road * r`` against it, and the vehicle speed is ``r * w_wheel``.

    A topology may hold several wheel blocks (front and rear axle, each with its own driven
    path). They roll without slip on one body, ``r_f * w_f = r_r * w_r = v``; each block's
    ``mass`` is then its share of the vehicle mass (parameter ``m_<name>``, the vehicle mass is
    their sum) and ``F_road`` acts once on the body (docs/axles.md).

    Parameters
    ----------
    radius : float
        Rolling radius [m], > 0 (parameter ``r_<name>``).
    mass : float
        Vehicle mass [kg], > 0 (parameter ``m``); with several wheel blocks the share of the
        vehicle mass carried by this one (parameter ``m_<name>``).
    J : float, optional
        Inertia of all wheels of this block [kg·m²] (parameter ``J_<name>``).
    b : float, optional
        Viscous friction at the wheels [N·m·s/rad] (parameter ``b_<name>``).
    """

    radius: float | None = None
    mass: float | None = None
    J: float | None = None
    b: float | None = None
    kind: ClassVar[str] = "wheel"
    port_names: ClassVar[tuple[str, ...]] = ("in",)
    fields: ClassVar[tuple[str, ...]] = ("radius", "mass", "J", "b")

    @property
    def radius_param(self) -> str:
        return f"r_{self.name}"

    def mass_param(self, several: bool = False) -> str:
        """The mass parameter: ``m`` for the only wheel, ``m_<name>`` for one of several."""
        return f"m_{self.name}" if several else "m"

    def loads(self, mode=None, *, several: bool = False, road: bool = True):
        """Loads of the wheel; ``road=False`` for every wheel but the one carrying ``F_road``."""
        out = self._inertia_loads(self.name, self.J, self.b) + [
            Load("mass", self.name, self.name, self.mass_param(several), self.radius_param)
        ]
        if road:
            out.append(Load("road", self.name, self.name, self.radius_param))
        return out

    def parameters(self, mode=None, *, several: bool = False):
        out = {
            self.radius_param: float(self.radius) if isinstance(self.radius, (int, float)) else 1.0,
            self.mass_param(several): float(self.mass)
            if isinstance(self.mass, (int, float))
            else 1.0,
        }
        out.update(self._inertia_params(self.J, self.b))
        return out

    def rolling_relation(self, other: Wheel) -> Relation:
        """Rolling without slip on one body: ``r_self * w_self - r_other * w_other = 0``."""
        return Relation(
            f"{self.name}+{other.name}",
            ((self.name, 1.0, self.radius_param, 1), (other.name, -1.0, other.radius_param, 1)),
        )

    def problems(self):
        return (
            self._check_number("radius", self.radius, positive=True, optional=False)
            + self._check_number("mass", self.mass, positive=True, optional=False)
            + self._check_number("J", self.J)
            + self._check_number("b", self.b)
        )


@dataclass(frozen=True)
class Ground(Block):
    """The fixed frame: whatever port is connected to it stands still (a locked ring, a brake).

    It has no keys and one port, ``frame``; several ports may be connected to one ground.
    """

    kind: ClassVar[str] = "ground"
    port_names: ClassVar[tuple[str, ...]] = ("frame",)


#: Block kinds by the name used in TOML files.
BLOCK_KINDS: dict[str, type[Block]] = {
    cls.kind: cls for cls in (Mover, Clutch, Gear, Transmission, Shaft, Planetary, Wheel, Ground)
}

#: The name the speed variable of the fixed frame gets in the compiler.
GROUND_VARIABLE = "__ground__"


def block_field_names(cls: type[Block]) -> tuple[str, ...]:
    """Keyword names a TOML block table may use for a block kind (besides ``kind``)."""
    return cls.fields


__all__ = [
    "Block",
    "Mover",
    "Clutch",
    "Gear",
    "Transmission",
    "Shaft",
    "Planetary",
    "Wheel",
    "Ground",
    "Relation",
    "Load",
    "BLOCK_KINDS",
    "CLUTCH_STATES",
    "MOVER_ROLES",
    "PLANETARY_PORTS",
    "GROUND_VARIABLE",
    "block_field_names",
]
