"""Templates reproducing the thesis driveline models (Chapter 4.3, Appendix B).

Block names are the thesis abbreviations. Defaults come from thesis Appendix A (Spark EV:
``J_mot = J_fd = 0.2``, ``J_wh = 0.6`` kg·m², ``i_fd = 3.87``, ``m = 1300`` kg, ``r_wh = 0.297`` m
from the 0.594 m tyre diameter); values the thesis does not give are marked *assumed* in
``docs/validation.md`` with their source.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from drivelines.errors import TopologyError, suggest
from drivelines.model.blocks import Clutch, Gear, Mover, Planetary, Shaft, Transmission, Wheel
from drivelines.model.topology import Reduction, Topology

# Thesis Appendix A (Spark EV) and assumed values (documented in docs/validation.md).
SPARK_WHEEL = dict(radius=0.297, mass=1300.0, J=0.6)
FINAL_DRIVE = 3.87
J_FD = 0.2
J_MOT = 0.2
B_SMALL = 0.001  # viscous friction, assumed [N·m·s/rad]
FIVE_SPEED = (3.50, 2.10, 1.40, 1.00, 0.80)  # assumed generic manual gearbox
K_DS, C_DS = 6000.0, 30.0  # assumed lumped driveshaft stiffness / damping
GAMMA_PRIUS = 78 / 30  # Toyota Prius THS ring/sun teeth


def _wheel(t: Topology) -> None:
    t.add(Wheel("wh", **SPARK_WHEEL))


def generic(flexible: bool = False) -> Topology:
    """Generic driveline gm → cl → tr → ps → fd → ds → wh (Eq. 4.13-4.14, 4.25-4.26)."""
    t = Topology(
        "generic_flexible" if flexible else "generic",
        "generic mover, clutch, 5-speed gearbox, final drive"
        + (", flexible driveshaft" if flexible else ""),
    )
    t.add(Mover("gm", J=0.15, b=B_SMALL))
    t.add(Clutch("cl", engaged=True))
    t.add(Transmission("tr", ratios=FIVE_SPEED, gear=1, J=0.05, b=B_SMALL))
    t.add(Shaft("ps"))
    t.add(Gear("fd", ratio=FINAL_DRIVE, J=J_FD))
    t.add(Shaft("ds", k=K_DS, c=C_DS) if flexible else Shaft("ds"))
    _wheel(t)
    t.chain("gm", "cl", "tr", "ps", "fd", "ds", "wh")
    t.prefer_states("tr")  # Eq. 4.15 takes the transmission speed above the flexible shaft
    return t


def generic_flexible() -> Topology:
    """The generic driveline with a flexible driveshaft: three states (Eq. 4.15-4.30)."""
    return generic(flexible=True)


def bev() -> Topology:
    """Battery electric vehicle mot → tr → ps → fd → ds → wh (Eq. 4.37), Spark EV defaults."""
    t = Topology("bev", "BEV: motor, single-speed transmission, final drive (Spark EV)")
    t.add(Mover("mot", J=J_MOT, b=B_SMALL, role="motor"))
    t.add(Transmission("tr", ratios=(1.0,), gear=1, J=0.0, b=B_SMALL))
    t.add(Shaft("ps"))
    t.add(Gear("fd", ratio=FINAL_DRIVE, J=J_FD))
    t.add(Shaft("ds"))
    _wheel(t)
    t.chain("mot", "tr", "ps", "fd", "ds", "wh")
    return t


def bevx() -> Topology:
    """Range-extended BEV: the BEV plus the APU ice → gen, not linked to the wheels (Eq. 4.38)."""
    t = bev()
    t.name, t.description = "bevx", "BEVx: the BEV plus an APU (engine + generator)"
    t.add(Mover("ice", J=0.1, b=B_SMALL, role="engine", decoupled=True))
    t.add(Mover("gen", J=0.05, b=B_SMALL, role="generator"))
    t.connect("ice", "gen")
    return t


def hybrid_p0p4() -> Topology:
    """Comprehensive parallel hybrid P0-P4 (Eq. 4.39, Appendix B).

    em0 -bl-> cs, ice -> cs, em1 -> cs (crankshaft), cs -> cl -> em2 -> tr -> em3 -> ps -> fd
    -> em4 -> ds -> wh.
    """
    t = Topology(
        "hybrid_p0p4", "parallel hybrid with machines at P0 (belt), P1 (crankshaft), P2, P3 and P4"
    )
    t.add(Mover("ice", J=0.15, b=B_SMALL, role="engine"))
    t.add(Mover("em0", J=0.01, b=B_SMALL, role="motor"))
    t.add(Gear("bl", ratio=2.5))
    t.add(Mover("em1", J=0.05, b=B_SMALL, role="motor"))
    t.add(Shaft("cs"))
    t.add(Clutch("cl", engaged=True))
    t.add(Mover("em2", J=0.05, b=B_SMALL, role="motor"))
    t.add(Transmission("tr", ratios=FIVE_SPEED, gear=1, J=0.05, b=B_SMALL))
    t.add(Mover("em3", J=0.05, b=B_SMALL, role="motor"))
    t.add(Shaft("ps"))
    t.add(Gear("fd", ratio=FINAL_DRIVE, J=J_FD))
    t.add(Mover("em4", J=0.05, b=B_SMALL, role="motor"))
    t.add(Shaft("ds"))
    _wheel(t)
    t.chain("em0", "bl", "cs")
    t.connect("ice", "cs")
    t.connect("em1", "cs")
    t.chain("cs", "cl", "em2", "tr", "em3", "ps", "fd", "em4", "ds", "wh")
    return t


def split() -> Topology:
    """Power-split hybrid (Eq. 4.40-4.46): ice → cl → pg.carrier, gen → pg.sun,
    pg.ring → mot → ps → fd → ds → wh.

    With ``cl`` engaged the model has two degrees of freedom; the thesis' one-state model is the
    reduction ``"beta"`` (``w_ice = beta * w_mot``, the generator reacting the sun torque).
    """
    t = Topology("split", "power-split hybrid with one planetary gear set")
    t.add(Mover("ice", J=0.15, b=B_SMALL, role="engine"))
    t.add(Clutch("cl", engaged=True))
    t.add(Mover("gen", J=0.05, b=B_SMALL, role="generator"))
    t.add(Planetary("pg", gamma=GAMMA_PRIUS))
    t.add(Mover("mot", J=0.05, b=B_SMALL, role="motor"))
    t.add(Shaft("ps"))
    t.add(Gear("fd", ratio=FINAL_DRIVE, J=J_FD))
    t.add(Shaft("ds"))
    _wheel(t)
    t.chain("ice", "cl", "pg.carrier")
    t.connect("gen", "pg.sun")
    t.chain("pg.ring", "mot", "ps", "fd", "ds", "wh")
    t.add_reduction(Reduction("beta", fast="ice", slow="mot", reaction="gen", parameter="beta"))
    return t


@dataclass(frozen=True)
class Template:
    """A named template: its builder and a one-line description."""

    name: str
    build: Callable[[], Topology]
    summary: str


TEMPLATES: dict[str, Template] = {
    t.name: t
    for t in (
        Template("generic", generic, "gm -> cl -> tr -> ps -> fd -> ds -> wh (Eq. 4.13-4.14)"),
        Template(
            "generic_flexible",
            generic_flexible,
            "the generic driveline with a flexible driveshaft, 3 states (Eq. 4.27)",
        ),
        Template("bev", bev, "mot -> tr -> ps -> fd -> ds -> wh (Eq. 4.37), Spark EV"),
        Template(
            "bevx", bevx, "the BEV plus an APU ice -> gen, not linked to the wheels (Eq. 4.38)"
        ),
        Template("hybrid_p0p4", hybrid_p0p4, "parallel hybrid P0..P4 (Eq. 4.39)"),
        Template(
            "split",
            split,
            "power split with a planetary (Eq. 4.40-4.46); reduction "
            "'beta' gives the one-state model",
        ),
    )
}


def get(name: str) -> Topology:
    """Build the template ``name``; unknown names raise TopologyError listing the valid ones."""
    if name not in TEMPLATES:
        raise TopologyError(f"unknown template '{name}' ({suggest(name, TEMPLATES)})")
    return TEMPLATES[name].build()
