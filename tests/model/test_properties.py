"""Property-based tests of the topology compiler against independent derivations.

Expected values are computed from the block description by hand rules: a block's speed relative
to the wheel is the product of the ratios of the gears downstream of it (a gear's inertia and
friction sit on its output, so its own ratio is not included), a planetary obeys
``w_sun + gamma*w_ring = (1+gamma)*w_carrier``. The power-balance tests read the compiler's speed
rows (``model.port_rows``) but first check them against every joint, gear and Willis relation,
then require stored energy (kinetic + spring) to change by exactly the supplied power (movers
minus friction, shaft damping and road load), instantaneously and along integrated trajectories.

Hypothesis budgets are modest (the file runs in about 20 s on two cores); the planetary models,
whose symbolic compile takes ~0.5 s, are compiled once per structure and evaluated at the drawn
parameter values.
"""

from __future__ import annotations

import dataclasses
import math
from itertools import pairwise

import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from drivelines.errors import ParameterError, TopologyError
from drivelines.model.blocks import Clutch, Gear, Ground, Mover, Planetary, Shaft, Wheel
from drivelines.model.topology import Topology

SETTINGS = dict(
    deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large]
)
RTOL = 1e-9


def fast(n):
    return settings(max_examples=n, **SETTINGS)


# ---------------------------------------------------------------------------------------------
# chain description and independent bookkeeping
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class El:
    """One chain element: kind in gear, shaft (rigid), flex, mover, clutch (engaged)."""

    kind: str
    name: str = "?"
    ratio: float | None = None
    J: float | None = None
    b: float | None = None
    k: float | None = None
    c: float | None = None

    def block(self):
        if self.kind == "gear":
            return Gear(self.name, ratio=self.ratio, J=self.J, b=self.b)
        if self.kind == "shaft":
            return Shaft(self.name, J=self.J, b=self.b)
        if self.kind == "flex":
            return Shaft(self.name, k=self.k, c=self.c, J=self.J, b=self.b)
        if self.kind == "mover":
            return Mover(self.name, J=self.J, b=self.b)
        if self.kind == "clutch":
            return Clutch(self.name, engaged=True)
        raise AssertionError(self.kind)

    @property
    def in_var(self):
        return f"{self.name}.in" if self.kind in ("gear", "flex") else self.name

    @property
    def out_var(self):
        return self.name


@dataclasses.dataclass(frozen=True)
class WheelSpec:
    radius: float
    mass: float
    J: float | None
    b: float | None

    def block(self):
        return Wheel("wh", radius=self.radius, mass=self.mass, J=self.J, b=self.b)

    @property
    def rotational(self):
        """Total inertia at the wheel speed: J_wh + m r^2."""
        return (self.J or 0.0) + self.mass * self.radius**2


def val(x):
    return 0.0 if x is None else x


def chain_ratios(chain):
    """Output-speed / wheel-speed of every element (flexible shafts treated as rigid) and
    input-side ratios, walking up from the wheel and multiplying by each gear's ratio."""
    out, inp, acc = {}, {}, 1.0
    for e in reversed(chain):
        out[e.name] = acc
        if e.kind == "gear":
            acc *= e.ratio
        inp[e.name] = acc
    return out, inp


def segments(chain):
    """Variable -> index of the rigid segment (segments are separated by flexible shafts)."""
    seg, k = {}, 0
    for e in chain:
        seg[e.in_var] = k
        if e.kind == "flex":
            k += 1
        seg[e.out_var] = k
    seg["wh"] = k
    return seg


def var_ratio(chain, var):
    out, inp = chain_ratios(chain)
    if var == "wh":
        return 1.0
    name, _, port = var.partition(".")
    return inp[name] if port == "in" else out[name]


def build_chain(chain, wheel, *, add_order=None, conn_order=None, extra=(), extra_conns=()):
    """A topology ``chain[0] -> chain[1] -> ... -> wh`` plus extra blocks and connections,
    declared in ``add_order`` and connected in ``conn_order`` (permutations) when given."""
    t = Topology("prop")
    blocks = [e.block() for e in chain] + [wheel.block()] + list(extra)
    if add_order is not None:
        blocks = [blocks[k] for k in add_order]
    for b in blocks:
        t.add(b)
    names = [e.name for e in chain] + ["wh"]
    conns = list(pairwise(names)) + list(extra_conns)
    if conn_order is not None:
        conns = [conns[k] for k in conn_order]
    for a, b in conns:
        t.connect(a, b)
    return t


# ---------------------------------------------------------------------------------------------
# strategies
# ---------------------------------------------------------------------------------------------


def num(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def opt(lo, hi):
    """A parameter that may be absent, explicitly zero, or a value in [lo, hi]."""
    return st.one_of(st.none(), st.just(0.0), num(lo, hi))


@st.composite
def rigid_element(draw, kinds=("gear", "gear", "shaft", "mover", "clutch")):
    kind = draw(st.sampled_from(kinds))
    if kind == "clutch":
        return El("clutch")
    ratio = draw(num(0.2, 6.0)) if kind == "gear" else None
    return El(kind, ratio=ratio, J=draw(opt(0.01, 2.0)), b=draw(opt(0.0, 0.5)))


@st.composite
def flex_element(draw):
    return El(
        "flex",
        k=draw(num(200.0, 3000.0)),
        c=draw(st.one_of(st.none(), num(0.0, 10.0))),
        J=draw(num(0.05, 1.0)),
        b=draw(opt(0.0, 0.3)),
    )


wheels = st.builds(
    WheelSpec, radius=num(0.2, 0.4), mass=num(800.0, 2500.0), J=opt(0.1, 2.0), b=opt(0.0, 1.0)
)


def name_chain(elements, top):
    return [dataclasses.replace(top, name="top")] + [
        dataclasses.replace(e, name=f"n{k}") for k, e in enumerate(elements)
    ]


#: Default inertia strategy of the top mover (module level: strategies are immutable values).
TOP_J = opt(0.01, 1.0)


@st.composite
def rigid_chains(draw, min_size=1, max_size=8, top_J=TOP_J):
    top = El("mover", J=draw(top_J), b=draw(opt(0.0, 0.5)))
    elements = draw(st.lists(rigid_element(), min_size=min_size, max_size=max_size))
    return name_chain(elements, top)


@st.composite
def flexible_chains(draw, max_flex=2, max_rigid=6):
    """A top mover (with inertia), rigid elements and 0..max_flex flexible shafts in any order."""
    top = El("mover", J=draw(num(0.05, 1.0)), b=draw(opt(0.0, 0.5)))
    rigid = draw(st.lists(rigid_element(), min_size=0, max_size=max_rigid))
    flex = draw(st.lists(flex_element(), min_size=0, max_size=max_flex))
    elements = list(rigid)
    for f in flex:
        elements.insert(draw(st.integers(0, len(elements))), f)
    if not elements:
        elements = [El("shaft")]
    return name_chain(elements, top)


# ---------------------------------------------------------------------------------------------
# 1. rigid chains reduce to one state with the reflected inertia / friction
# ---------------------------------------------------------------------------------------------


def reflected(chain, wheel):
    out, _ = chain_ratios(chain)
    M = sum(val(e.J) * out[e.name] ** 2 for e in chain) + wheel.rotational
    D = sum(val(e.b) * out[e.name] ** 2 for e in chain) + val(wheel.b)
    return M, D, out


@fast(40)
@given(chain=rigid_chains(), wheel=wheels)
def test_rigid_chain_is_one_state_with_reflected_inertia(chain, wheel):
    model = build_chain(chain, wheel).compile()
    assert model.states == ("w_wh",)
    assert model.inputs == tuple(f"U_{e.name}" for e in chain if e.kind == "mover")
    nm = model.numeric()
    M, D, out = reflected(chain, wheel)
    assert nm.mass_matrix[0, 0] == pytest.approx(M, rel=RTOL)
    assert nm.damping_matrix[0, 0] == pytest.approx(D, rel=RTOL, abs=1e-15)
    assert nm.A[0, 0] == pytest.approx(-D / M, rel=RTOL, abs=1e-15)
    for k, u in enumerate(model.inputs):
        assert nm.B[0, k] == pytest.approx(out[u[2:]] / M, rel=RTOL)
    assert nm.H[0, 0] == pytest.approx(-wheel.radius / M, rel=RTOL)
    assert nm.C[0, 0] == pytest.approx(wheel.radius, rel=RTOL)
    for e in chain:
        assert nm.speed_ratio(e.name) == pytest.approx(out[e.name], rel=RTOL)


@fast(25)
@given(chain=rigid_chains(max_size=6), wheel=wheels, data=st.data())
def test_rigid_chain_symbolic_form_holds_at_other_parameter_values(chain, wheel, data):
    """The compiled expressions are symbolic: evaluating them at other values of the same
    parameters must match the hand formula for those values."""
    model = build_chain(chain, wheel).compile()
    scale = lambda x: None if x is None else x * data.draw(num(0.3, 3.0))  # noqa: E731
    new = [dataclasses.replace(e, ratio=scale(e.ratio), J=scale(e.J), b=scale(e.b)) for e in chain]
    new_wheel = dataclasses.replace(
        wheel,
        radius=scale(wheel.radius),
        mass=scale(wheel.mass),
        J=scale(wheel.J),
        b=scale(wheel.b),
    )
    params = {}
    for e in new:
        for sym, x in (("i", e.ratio), ("J", e.J), ("b", e.b)):
            if x is not None:
                params[f"{sym}_{e.name}"] = x
    params.update({"r_wh": new_wheel.radius, "m": new_wheel.mass})
    if new_wheel.J is not None:
        params["J_wh"] = new_wheel.J
    if new_wheel.b is not None:
        params["b_wh"] = new_wheel.b
    assert set(params) == set(model.parameters)
    nm = model.numeric(params)
    M, D, out = reflected(new, new_wheel)
    assert nm.A[0, 0] == pytest.approx(-D / M, rel=RTOL, abs=1e-15)
    for k, u in enumerate(model.inputs):
        assert nm.B[0, k] == pytest.approx(out[u[2:]] / M, rel=RTOL)
    assert nm.H[0, 0] == pytest.approx(-new_wheel.radius / M, rel=RTOL)


# ---------------------------------------------------------------------------------------------
# 2. two gears in series = one gear with the product ratio
# ---------------------------------------------------------------------------------------------


@fast(30)
@given(
    up=st.lists(rigid_element(), max_size=3),
    down=st.lists(st.one_of(rigid_element(), flex_element()), max_size=3),
    r1=num(0.2, 6.0),
    r2=num(0.2, 6.0),
    J=opt(0.01, 2.0),
    b=opt(0.0, 0.5),
    J1=st.sampled_from([None, 0.0]),
    top_J=num(0.01, 1.0),
    wheel=wheels,
)
def test_two_gears_in_series_equal_one_gear_with_product_ratio(
    up, down, r1, r2, J, b, J1, top_J, wheel
):
    top = El("mover", J=top_J, b=0.01)
    pair = [El("gear", name="ga", ratio=r1, J=J1), El("gear", name="gb", ratio=r2, J=J, b=b)]
    single = [El("gear", name="ga", ratio=r1 * r2, J=J, b=b)]
    up_ = [dataclasses.replace(e, name=f"u{k}") for k, e in enumerate(up)]
    down_ = [dataclasses.replace(e, name=f"d{k}") for k, e in enumerate(down)]
    top = dataclasses.replace(top, name="top")
    m2 = build_chain([top, *up_, *pair, *down_], wheel).compile()
    m1 = build_chain([top, *up_, *single, *down_], wheel).compile()
    assert m1.states == m2.states and m1.inputs == m2.inputs
    n1, n2 = m1.numeric(), m2.numeric()
    for X1, X2 in ((n1.A, n2.A), (n1.B, n2.B), (n1.H, n2.H), (n1.C, n2.C)):
        np.testing.assert_allclose(X2, X1, rtol=1e-9, atol=1e-12 * max(1.0, abs(X1).max()))


# ---------------------------------------------------------------------------------------------
# 3. a planetary with one member locked is a fixed ratio
# ---------------------------------------------------------------------------------------------

WILLIS = {"sun": lambda g: 1.0, "ring": lambda g: g, "carrier": lambda g: -(1.0 + g)}


@fast(30)
@given(
    members=st.permutations(["sun", "carrier", "ring"]),
    gamma=num(1.2, 4.0),
    Jm=opt(0.01, 1.0),
    bm=opt(0.0, 0.5),
    Jpg=st.tuples(opt(0.005, 0.2), opt(0.005, 0.2), opt(0.005, 0.2)),
    down=st.lists(rigid_element(kinds=("gear", "shaft")), max_size=2),
    ground_first=st.booleans(),
    wheel=wheels,
)
def test_planetary_with_a_locked_member_is_a_fixed_ratio(
    members, gamma, Jm, bm, Jpg, down, ground_first, wheel
):
    """Lock member L, drive member I from a mover, take member O to the wheel: Willis gives
    ``w_I = q * w_O`` with ``q = -c_O / c_I`` (ring locked, sun->carrier: 1+gamma; carrier
    locked, sun->ring: -gamma; ...)."""
    lock, inp, outp = members
    J_member = dict(zip(("sun", "carrier", "ring"), Jpg, strict=True))
    q = -WILLIS[outp](gamma) / WILLIS[inp](gamma)
    down_ = [dataclasses.replace(e, name=f"d{k}") for k, e in enumerate(down)]

    t = Topology("pg_locked")
    t.add(Mover("top", J=Jm, b=bm))
    t.add(
        Planetary(
            "pg",
            gamma=gamma,
            J_sun=J_member["sun"],
            J_carrier=J_member["carrier"],
            J_ring=J_member["ring"],
        )
    )
    t.add(Ground("gnd"))
    for e in down_:
        t.add(e.block())
    t.add(wheel.block())
    t.connect("top", f"pg.{inp}")
    if ground_first:
        t.connect("gnd", f"pg.{lock}")
    else:
        t.connect(f"pg.{lock}", "gnd")
    t.chain(f"pg.{outp}", *[e.name for e in down_], "wh")
    model = t.compile()
    assert model.states == ("w_wh",)
    nm = model.numeric()

    out, _ = chain_ratios(down_)
    rho_O = math.prod(e.ratio for e in down_ if e.kind == "gear")
    rho_I = q * rho_O
    M = (
        (val(Jm) + val(J_member[inp])) * rho_I**2
        + val(J_member[outp]) * rho_O**2
        + sum(val(e.J) * out[e.name] ** 2 for e in down_)
        + wheel.rotational
    )
    D = val(bm) * rho_I**2 + sum(val(e.b) * out[e.name] ** 2 for e in down_) + val(wheel.b)
    assert nm.mass_matrix[0, 0] == pytest.approx(M, rel=RTOL)
    assert nm.A[0, 0] == pytest.approx(-D / M, rel=RTOL, abs=1e-15)
    assert nm.B[0, 0] == pytest.approx(rho_I / M, rel=RTOL)
    assert nm.H[0, 0] == pytest.approx(-wheel.radius / M, rel=RTOL)
    assert nm.speed_ratio("top") == pytest.approx(rho_I, rel=RTOL)
    rows = {
        m: float(
            model.port_rows[f"pg.{m}"].subs(
                {model.symbols[k]: v for k, v in nm.parameters.items()}
            )[0]
        )
        for m in WILLIS
    }
    assert rows[lock] == 0
    assert rows[inp] == pytest.approx(rho_I, rel=RTOL)
    assert rows[outp] == pytest.approx(rho_O, rel=RTOL)
    assert nm.speed_ratio("pg") == pytest.approx(rows["carrier"], rel=RTOL, abs=1e-15)

    if q > 0:  # expressible as a gear: mover (+ input member inertia) -> gear(q, J_O) -> ...
        equiv = Topology("gear_equiv")
        equiv.add(Mover("top", J=val(Jm) + val(J_member[inp]), b=bm))
        equiv.add(Gear("pg", ratio=q, J=J_member[outp]))
        for e in down_:
            equiv.add(e.block())
        equiv.add(wheel.block())
        equiv.chain("top", "pg", *[e.name for e in down_], "wh")
        ne = equiv.compile().numeric()
        for X1, X2 in ((ne.A, nm.A), (ne.B, nm.B), (ne.H, nm.H), (ne.C, nm.C)):
            np.testing.assert_allclose(X2, X1, rtol=1e-9, atol=1e-15)
        assert ne.speed_ratio("pg") == pytest.approx(rows[outp], rel=RTOL)  # the gear's output


def test_planetary_sign_conventions_on_the_thesis_cases():
    """Explicit anchors of the convention: ring locked sun->carrier = 1+gamma, carrier locked
    w_sun = -gamma w_ring."""
    for lock, inp, outp, expected in (
        ("ring", "sun", "carrier", 1 + 2.5),
        ("carrier", "sun", "ring", -2.5),
    ):
        t = Topology("pg")
        t.add(Mover("top", J=0.1))
        t.add(Planetary("pg", gamma=2.5))
        t.add(Ground("gnd"))
        t.add(Wheel("wh", radius=0.3, mass=1000.0))
        t.connect("top", f"pg.{inp}")
        t.connect(f"pg.{lock}", "gnd")
        t.connect(f"pg.{outp}", "wh")
        nm = t.compile().numeric()
        assert nm.speed_ratio("top") == pytest.approx(expected, rel=1e-12)


# ---------------------------------------------------------------------------------------------
# 4. clutches
# ---------------------------------------------------------------------------------------------


@fast(30)
@given(chain=flexible_chains(max_flex=1, max_rigid=5), wheel=wheels, data=st.data())
def test_engaged_clutch_equals_rigid_shaft(chain, wheel, data):
    pos = data.draw(st.integers(1, len(chain)), label="clutch position")
    with_clutch = chain[:pos] + [El("clutch", name="cl")] + chain[pos:]
    with_shaft = chain[:pos] + [El("shaft", name="cl")] + chain[pos:]
    mc = build_chain(with_clutch, wheel).compile(
        {"cl": data.draw(st.sampled_from(["engaged", "closed", True]), label="mode")}
    )
    ms = build_chain(with_shaft, wheel).compile()
    assert mc.states == ms.states and mc.inputs == ms.inputs
    assert mc.parameters.keys() == ms.parameters.keys()
    for X1, X2 in ((mc.A, ms.A), (mc.B, ms.B), (mc.H, ms.H), (mc.C, ms.C)):
        assert (X1 - X2).applyfunc(sp.simplify) == sp.zeros(*X1.shape)


@fast(30)
@given(
    upper=st.lists(rigid_element(kinds=("gear", "shaft", "mover")), max_size=3),
    lower=st.lists(rigid_element(kinds=("gear", "shaft", "mover")), max_size=4),
    top_J=num(0.01, 1.0),
    top_b=opt(0.0, 0.5),
    wheel=wheels,
)
def test_open_clutch_splits_off_the_upstream_group(upper, lower, top_J, top_b, wheel):
    top = El("mover", name="top", J=top_J, b=top_b)
    upper = [dataclasses.replace(e, name=f"u{k}") for k, e in enumerate(upper)]
    lower = [dataclasses.replace(e, name=f"d{k}") for k, e in enumerate(lower)]
    chain = [top, *upper, El("clutch", name="cl"), *lower]
    model = build_chain(chain, wheel).compile({"cl": "open"})
    assert sorted(model.states) == ["w_top", "w_wh"]
    nm = model.numeric()
    iu, iw = model.states.index("w_top"), model.states.index("w_wh")

    # upstream group: speeds relative to the top mover, 1 / (product of gears down to the block)
    up_ratio, acc = {}, 1.0
    for e in [top, *upper]:
        if e.kind == "gear":
            acc /= e.ratio
        up_ratio[e.name] = acc
    M_up = sum(val(e.J) * up_ratio[e.name] ** 2 for e in [top, *upper])
    D_up = sum(val(e.b) * up_ratio[e.name] ** 2 for e in [top, *upper])
    M_dn, D_dn, out_dn = reflected(lower, wheel)

    assert nm.mass_matrix[iu, iw] == 0 and nm.mass_matrix[iw, iu] == 0
    assert nm.A[iu, iw] == 0 and nm.A[iw, iu] == 0
    assert nm.H[iu, 0] == 0
    assert nm.A[iu, iu] == pytest.approx(-D_up / M_up, rel=RTOL, abs=1e-15)
    assert nm.A[iw, iw] == pytest.approx(-D_dn / M_dn, rel=RTOL, abs=1e-15)
    assert nm.H[iw, 0] == pytest.approx(-wheel.radius / M_dn, rel=RTOL)
    for k, u in enumerate(model.inputs):
        name = u[2:]
        if name in up_ratio:
            assert nm.B[iw, k] == 0
            assert nm.B[iu, k] == pytest.approx(up_ratio[name] / M_up, rel=RTOL)
        else:
            assert nm.B[iu, k] == 0
            assert nm.B[iw, k] == pytest.approx(out_dn[name] / M_dn, rel=RTOL)
    for name, r in up_ratio.items():
        np.testing.assert_allclose(nm.speed_map[name][[iu, iw]], [r, 0.0], rtol=RTOL)
    for name, r in out_dn.items():
        np.testing.assert_allclose(nm.speed_map[name][[iu, iw]], [0.0, r], rtol=RTOL)


# ---------------------------------------------------------------------------------------------
# 5. power balance along trajectories
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass
class EnergyBook:
    """Stored energy and supplied power built from the block description (not from the
    compiler's matrices): inertia and friction sites on speed variables, mover torques,
    springs with their two ends, the vehicle mass on the wheel."""

    inertia: list  # (var, J)
    friction: list  # (var, b)
    movers: list  # mover names (their torque acts on their own speed)
    springs: list  # (name, k, c): twist = angle(name.in) - angle(name)
    wheel: WheelSpec

    @classmethod
    def of(cls, elements, wheel, planetary=None):
        book = cls([], [], [], [], wheel)
        for e in elements:
            if e.J:
                book.inertia.append((e.out_var, e.J))
            if e.b:
                book.friction.append((e.out_var, e.b))
            if e.kind == "mover":
                book.movers.append(e.name)
            if e.kind == "flex":
                book.springs.append((e.name, e.k, e.c or 0.0))
        if wheel.J:
            book.inertia.append(("wh", wheel.J))
        if wheel.b:
            book.friction.append(("wh", wheel.b))
        for member, J in (planetary or {}).items():
            if J:
                book.inertia.append((f"pg.{member}", J))
        return book

    def bind(self, model, nm):
        """Numeric quadratic forms over the speed states ``q`` (d of them)."""
        subs = {model.symbols[k]: v for k, v in nm.parameters.items()}
        d = nm.mass_matrix.shape[0]

        def row(var):
            return np.array(model.port_rows[var].subs(subs), dtype=float).reshape(d)

        self.d = d
        self.rows = row
        wh = row("wh")
        self.QM = sum(
            (J * np.outer(row(v), row(v)) for v, J in self.inertia), np.zeros((d, d))
        ) + self.wheel.mass * self.wheel.radius**2 * np.outer(wh, wh)
        self.QD = sum((b * np.outer(row(v), row(v)) for v, b in self.friction), np.zeros((d, d)))
        self.Gm = np.array([row(m) for m in self.movers]).reshape(len(self.movers), d)
        self.road = self.wheel.radius * wh
        self.tw = [model.states.index(f"dtheta_{n}") for n, _, _ in self.springs]
        self.k = np.array([k for _, k, _ in self.springs])
        self.c = np.array([c for _, _, c in self.springs])
        self.E = np.array([row(f"{n}.in") - row(n) for n, _, _ in self.springs]).reshape(
            len(self.springs), d
        )
        return self

    def energy(self, x):
        q, th = x[: self.d], x[self.tw]
        return 0.5 * q @ self.QM @ q + 0.5 * self.k @ th**2

    def power(self, x, u, F):
        """Mover power minus friction, shaft-damping and road-load power."""
        q = x[: self.d]
        rate = self.E @ q
        return u @ (self.Gm @ q) - q @ self.QD @ q - self.c @ rate**2 - F * (self.road @ q)

    def power_terms(self, x, u, F):
        q = x[: self.d]
        rate = self.E @ q
        return np.concatenate(
            [u * (self.Gm @ q), [q @ self.QD @ q], self.c * rate**2, [F * (self.road @ q)]]
        )

    def denergy(self, x, xdot):
        q, qd, th, thd = x[: self.d], xdot[: self.d], x[self.tw], xdot[self.tw]
        return q @ self.QM @ qd + self.k @ (th * thd)


def check_power_balance(model, nm, book, seed, T=0.2):
    book.bind(model, nm)
    rng = np.random.default_rng(seed)
    n = len(model.states)

    def draw_state():
        x = rng.uniform(-30.0, 30.0, n)
        x[book.tw] = rng.uniform(-0.02, 0.02, len(book.tw))
        return x

    # the twist rates are the speed differences across each flexible shaft
    for _ in range(3):
        x, u, F = draw_state(), rng.uniform(-150, 150, len(model.inputs)), rng.uniform(-1500, 1500)
        xdot = nm.derivative(x, u, F)
        np.testing.assert_allclose(xdot[book.tw], book.E @ x[: book.d], rtol=1e-9, atol=1e-9)
        # instantaneous balance dE/dt = P
        scale = np.abs(book.power_terms(x, u, F)).sum() + 1e-9
        assert abs(book.denergy(x, xdot) - book.power(x, u, F)) <= 1e-8 * scale

    # integrated balance E(t) - E(0) = int_0^t P dt along a trajectory
    x0, u, F = draw_state(), rng.uniform(-150, 150, len(model.inputs)), rng.uniform(-1500, 1500)
    bu = nm.B @ u + nm.H[:, 0] * F

    def rhs(_t, z):
        x = z[:-1]
        return np.append(nm.A @ x + bu, book.power(x, u, F))

    t_eval = np.linspace(0.0, T, 5)
    sol = solve_ivp(
        rhs, (0.0, T), np.append(x0, 0.0), method="DOP853", rtol=1e-11, atol=1e-10, t_eval=t_eval
    )
    assert sol.success, sol.message
    E0 = book.energy(x0)
    for k in range(len(t_eval)):
        x, W = sol.y[:-1, k], sol.y[-1, k]
        Et = book.energy(x)
        assert abs((Et - E0) - W) <= 1e-7 * (E0 + Et + abs(W) + 1e-9), (t_eval[k], Et - E0, W)


def check_kinematics(model, nm, pairs, gears, planetary_gamma=None):
    """Compiled speed rows obey every joint (``pairs``) and gear relation."""
    subs = {model.symbols[k]: v for k, v in nm.parameters.items()}

    def row(var):
        return np.array(model.port_rows[var].subs(subs), dtype=float).ravel()

    for a, b in pairs:
        np.testing.assert_allclose(row(a), row(b), rtol=1e-12, atol=1e-12)
    for g in gears:
        np.testing.assert_allclose(
            row(f"{g.name}.in"), g.ratio * row(g.name), rtol=1e-12, atol=1e-12
        )
    if planetary_gamma is not None:
        g = planetary_gamma
        res = row("pg.sun") + g * row("pg.ring") - (1 + g) * row("pg.carrier")
        np.testing.assert_allclose(res, 0.0, atol=1e-12 * (1 + g))


@st.composite
def two_mover_chains(draw):
    """A flexible chain with a second mover, in line or side-mounted through a gear into a
    torque junction at some block's input."""
    chain = draw(flexible_chains(max_flex=2, max_rigid=4))
    mb = El("mover", name="mb", J=draw(opt(0.01, 0.5)), b=draw(opt(0.0, 0.3)))
    if draw(st.booleans()):
        pos = draw(st.integers(1, len(chain)))
        return chain[:pos] + [mb] + chain[pos:], None
    gear = El(
        "gear", name="gs", ratio=draw(num(0.3, 4.0)), J=draw(opt(0.01, 0.3)), b=draw(opt(0.0, 0.2))
    )
    target = draw(st.sampled_from([e.name for e in chain[1:]] + ["wh"]))
    return chain, (mb, gear, target)


@fast(30)
@given(spec=two_mover_chains(), wheel=wheels, seed=st.integers(0, 2**32 - 1))
def test_power_balance_two_movers_flexible_shafts(spec, wheel, seed):
    chain, side = spec
    extra, extra_conns, elements = (), (), list(chain)
    in_var = {e.name: e.in_var for e in chain}
    in_var["wh"] = "wh"
    names = [e.name for e in chain] + ["wh"]
    pairs = [(chain[k].out_var, in_var[names[k + 1]]) for k in range(len(chain))]
    if side is not None:
        mb, gear, target = side
        extra, extra_conns = (mb.block(), gear.block()), (("mb", "gs"), ("gs", target))
        elements += [mb, gear]
        pairs += [("mb", "gs.in"), ("gs", in_var[target])]
    model = build_chain(chain, wheel, extra=extra, extra_conns=extra_conns).compile()
    nflex = sum(e.kind == "flex" for e in chain)
    assert len(model.states) == 2 * nflex + 1
    assert sorted(model.inputs) == sorted(f"U_{e.name}" for e in elements if e.kind == "mover")
    nm = model.numeric()
    check_kinematics(model, nm, pairs, [e for e in elements if e.kind == "gear"])
    check_power_balance(model, nm, EnergyBook.of(elements, wheel), seed)


_COMPILED: dict = {}


def _compiled(key, builder):
    """Compile ``builder()`` once per structure ``key``."""
    if key not in _COMPILED:
        _COMPILED[key] = builder().compile()
    return _COMPILED[key]


def planetary_topology(members, flex, v):
    """top -> ga [-> fa] -> pg.<a>;  mb -> pg.<b>;  pg.<c> -> gc -> wh, every parameter given."""
    a, b, c = members
    t = Topology("pg_power")
    els = [
        El("mover", "top", J=v["J_top"], b=v["b_top"]),
        El("gear", "ga", ratio=v["i_ga"], J=v["J_ga"], b=v["b_ga"]),
    ]
    if flex:
        els.append(El("flex", "fa", k=v["k_fa"], c=v["c_fa"], J=v["J_fa"], b=v["b_fa"]))
    mb = El("mover", "mb", J=v["J_mb"], b=v["b_mb"])
    gc = El("gear", "gc", ratio=v["i_gc"], J=v["J_gc"], b=v["b_gc"])
    for e in [*els, mb, gc]:
        t.add(e.block())
    t.add(
        Planetary(
            "pg", gamma=v["gamma"], J_sun=v["J_sun"], J_carrier=v["J_carrier"], J_ring=v["J_ring"]
        )
    )
    t.add(v["wheel"].block())
    t.chain(*[e.name for e in els], f"pg.{a}")
    t.connect("mb", f"pg.{b}")
    t.chain(f"pg.{c}", "gc", "wh")
    pairs = [(x.out_var, y.in_var) for x, y in pairwise(els)]
    pairs += [(els[-1].out_var, f"pg.{a}"), ("mb", f"pg.{b}"), (f"pg.{c}", "gc.in"), ("gc", "wh")]
    return t, [*els, mb, gc], pairs


planetary_values = st.fixed_dictionaries(
    {
        "J_top": num(0.05, 1.0),
        "b_top": num(0.0, 0.3),
        "i_ga": num(0.3, 4.0),
        "J_ga": num(0.0, 0.3),
        "b_ga": num(0.0, 0.2),
        "k_fa": num(200.0, 3000.0),
        "c_fa": num(0.0, 10.0),
        "J_fa": num(0.05, 0.5),
        "b_fa": num(0.0, 0.2),
        "J_mb": num(0.01, 0.5),
        "b_mb": num(0.0, 0.2),
        "i_gc": num(0.3, 5.0),
        "J_gc": num(0.0, 0.3),
        "b_gc": num(0.0, 0.2),
        "gamma": num(1.2, 4.0),
        "J_sun": num(0.0, 0.1),
        "J_carrier": num(0.0, 0.1),
        "J_ring": num(0.0, 0.1),
        "wheel": st.builds(
            WheelSpec,
            radius=num(0.2, 0.4),
            mass=num(800.0, 2500.0),
            J=num(0.1, 2.0),
            b=num(0.0, 1.0),
        ),
    }
)


#: Each member takes each role once (upstream chain, second mover, wheel side); the symbolic
#: compile of a planetary model takes ~0.5 s, so the structures are few and cached.
PLANETARY_ROLES = (
    ("carrier", "sun", "ring"),
    ("sun", "ring", "carrier"),
    ("ring", "carrier", "sun"),
)


@fast(15)
@given(
    members=st.sampled_from(PLANETARY_ROLES),
    flex=st.booleans(),
    v=planetary_values,
    seed=st.integers(0, 2**32 - 1),
)
def test_power_balance_planetary_with_member_inertias(members, flex, v, seed):
    t, elements, pairs = planetary_topology(members, flex, v)
    # compile once per structure (slow symbolic inverse); evaluate at the drawn values
    params = {}
    for block in t.blocks.values():
        params.update(block.parameters())
    model = _compiled((members, flex, tuple(params)), lambda: t)
    assert params.keys() == model.parameters.keys()
    nm = model.numeric(params)
    assert len(model.states) == 2 + 2 * flex
    check_kinematics(model, nm, pairs, [e for e in elements if e.kind == "gear"], v["gamma"])
    book = EnergyBook.of(
        elements, v["wheel"], {"sun": v["J_sun"], "carrier": v["J_carrier"], "ring": v["J_ring"]}
    )
    check_power_balance(model, nm, book, seed)


# ---------------------------------------------------------------------------------------------
# 6. declaration order and dangling inertia-free shafts do not matter
# ---------------------------------------------------------------------------------------------


def frequency_response(nm, inputs, rows, s):
    """rows @ (sI - A)^-1 [B (columns in ``inputs`` order), H] at complex frequency s."""
    order = [nm.inputs.index(u) for u in inputs]
    BH = np.hstack([nm.B[:, order], nm.H])
    return rows @ np.linalg.solve(s * np.eye(nm.A.shape[0]) - nm.A, BH)


@fast(30)
@given(chain=flexible_chains(max_flex=1, max_rigid=5), wheel=wheels, data=st.data())
def test_declaration_order_and_dangling_shaft_do_not_change_the_model(chain, wheel, data):
    base = build_chain(chain, wheel).compile()
    extra, extra_conns = (), ()
    if data.draw(st.booleans(), label="dangling shaft"):
        extra = (Shaft("dg", J=data.draw(st.sampled_from([None, 0.0]), label="J_dg")),)
        if data.draw(st.booleans(), label="dangling downstream"):
            extra_conns = ((data.draw(st.sampled_from([e.name for e in chain])), "dg"),)
        else:
            extra_conns = (("dg", data.draw(st.sampled_from([e.name for e in chain] + ["wh"]))),)
    n_blocks, n_conns = len(chain) + 1 + len(extra), len(chain) + len(extra_conns)
    # reversed declaration (wheel first, gears bottom-up) exercises the union-find ratios most
    add_order = data.draw(
        st.one_of(st.just(list(range(n_blocks))[::-1]), st.permutations(range(n_blocks))),
        label="declaration order",
    )
    conn_order = data.draw(
        st.one_of(st.just(list(range(n_conns))[::-1]), st.permutations(range(n_conns))),
        label="connection order",
    )
    other = build_chain(
        chain,
        wheel,
        add_order=add_order,
        conn_order=conn_order,
        extra=extra,
        extra_conns=extra_conns,
    ).compile()
    assert sorted(other.inputs) == sorted(base.inputs)
    assert len(other.states) == len(base.states)
    nb, no = base.numeric(), other.numeric()

    if sorted(base.states) == sorted(other.states):  # same coordinates: compare entrywise
        p = [other.states.index(s) for s in base.states]
        q = [other.inputs.index(u) for u in base.inputs]
        np.testing.assert_allclose(no.A[np.ix_(p, p)], nb.A, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(no.B[np.ix_(p, q)], nb.B, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(no.H[p], nb.H, rtol=1e-9, atol=1e-12)
    iw_b, iw_o = base.states.index("w_wh"), other.states.index("w_wh")
    np.testing.assert_allclose(no.A[iw_o, iw_o], nb.A[iw_b, iw_b], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(no.H[iw_o, 0], nb.H[iw_b, 0], rtol=1e-9)

    # coordinate-free: responses of the vehicle speed and of every block speed agree
    d_b, d_o = nb.mass_matrix.shape[0], no.mass_matrix.shape[0]
    pad = lambda r, n: np.concatenate([r, np.zeros(n - len(r))])  # noqa: E731
    names = [e.name for e in chain] + ["wh"]
    rows_b = np.array([nb.C[0]] + [pad(nb.speed_map[n], len(base.states)) for n in names])
    rows_o = np.array([no.C[0]] + [pad(no.speed_map[n], len(other.states)) for n in names])
    assert d_b == d_o
    for s in (0.7j, 3.0 + 5.0j, 40.0j):
        np.testing.assert_allclose(
            frequency_response(no, base.inputs, rows_o, s),
            frequency_response(nb, base.inputs, rows_b, s),
            rtol=1e-8,
            atol=1e-14,
        )


# ---------------------------------------------------------------------------------------------
# 7. output rows are the independent speed ratios
# ---------------------------------------------------------------------------------------------


def state_var(state):
    var = state[2:]
    return var[:-3] + ".in" if var.endswith("_in") else var


@fast(30)
@given(chain=flexible_chains(max_flex=2, max_rigid=6), wheel=wheels, data=st.data())
def test_output_rows_are_the_speed_ratios(chain, wheel, data):
    names = [e.name for e in chain] + ["wh"]
    ports = [e.in_var for e in chain if e.kind in ("gear", "flex")]
    twists = [f"dtheta_{e.name}" for e in chain if e.kind == "flex"]
    model = build_chain(chain, wheel).compile(outputs=names + ports + twists)
    assert model.outputs == ("v_veh", *[f"w_{v.replace('.', '_')}" for v in names + ports], *twists)
    nm = model.numeric()
    d, n = nm.mass_matrix.shape[0], len(model.states)
    seg = segments(chain)
    nseg = max(seg.values()) + 1
    assert d == nseg and model.states[d:] == tuple(twists)
    rep = {seg[state_var(s)]: (k, state_var(s)) for k, s in enumerate(model.states[:d])}
    assert sorted(rep) == list(range(nseg)) and rep[nseg - 1][1] == "wh"

    def expected(var):
        k, rv = rep[seg[var]]
        out = np.zeros(n)
        out[k] = var_ratio(chain, var) / var_ratio(chain, rv)
        return out

    np.testing.assert_allclose(nm.C[0], wheel.radius * expected("wh"), rtol=RTOL)
    for j, var in enumerate(names + ports, start=1):
        np.testing.assert_allclose(nm.C[j], expected(var), rtol=RTOL, atol=1e-15, err_msg=var)
    for j, tw in enumerate(twists, start=1 + len(names) + len(ports)):
        np.testing.assert_array_equal(nm.C[j], np.eye(n)[model.states.index(tw)])

    single = data.draw(st.sampled_from(names + ports), label="single output")
    one = build_chain(chain, wheel).compile(outputs=[single]).numeric()
    assert one.C.shape == (2, n) and one.D.shape == (2, len(model.inputs))
    np.testing.assert_allclose(one.C[1], expected(single), rtol=RTOL, atol=1e-15)
    np.testing.assert_array_equal(one.D, 0.0)


# ---------------------------------------------------------------------------------------------
# library bugs found while writing these properties
# ---------------------------------------------------------------------------------------------


def test_parameter_names_of_different_blocks_do_not_collide():
    """A block named 'sun_pg' would own J_sun_pg, the sun inertia of planetary 'pg'."""
    t = Topology("collision")
    t.add(Mover("sun_pg", J=0.5))
    t.add(Planetary("pg", gamma=2.0, J_sun=0.01))
    t.add(Ground("gnd"))
    t.add(Wheel("wh", radius=0.3, mass=1200.0))
    t.connect("sun_pg", "pg.sun")
    t.connect("pg.ring", "gnd")
    t.connect("pg.carrier", "wh")
    with pytest.raises(
        TopologyError,
        match=r"parameter 'J_sun_pg' would belong to both "
        r"mover 'sun_pg' and planetary 'pg'",
    ):
        t.compile()


def test_state_names_are_unique():
    """'f2.in' (upstream end of flexible shaft 'f2') and a block 'f2_in' would share w_f2_in."""
    t = Topology("dup_states")
    t.add(Mover("top", J=1.0))
    t.add(Shaft("f2", k=100.0, J=0.1))
    t.add(Shaft("f1", k=100.0, J=0.1))
    t.add(Mover("f2_in", J=0.2))
    t.add(Clutch("cl"))
    t.add(Wheel("wh", radius=0.3, mass=1000.0))
    t.chain("top", "f1", "f2", "wh")
    t.chain("f2_in", "cl", "wh")
    with pytest.raises(TopologyError, match=r"state name 'w_f2_in' would name two"):
        t.compile({"cl": "open"})


def test_explicit_zero_inertia_is_reported_by_name():
    t = Topology("massless")
    t.add(Mover("m1", J=0.0))
    t.add(Clutch("cl"))
    t.add(Wheel("wh", radius=0.3, mass=1000.0))
    t.chain("m1", "cl", "wh")
    with pytest.raises(TopologyError, match=r"degree of freedom without inertia: w_m1"):
        t.compile({"cl": "open"})
    model = t.compile()  # engaged: the wheel carries the mover, fine
    with pytest.raises(ParameterError, match=r"without inertia|non-finite"):
        _open = Topology("massless2")
        _open.add(Mover("m1", J=1.0))
        _open.add(Clutch("cl"))
        _open.add(Wheel("wh", radius=0.3, mass=1000.0))
        _open.chain("m1", "cl", "wh")
        _open.compile({"cl": "open"}).numeric({"J_m1": 0.0})
    assert model.states == ("w_wh",)


def test_overriding_one_ratio_of_a_consistent_loop_is_rejected():
    t = Topology("loop")
    t.add(Mover("mot", J=0.2))
    t.add(Gear("ga", ratio=2.0))
    t.add(Gear("gb", ratio=2.0))
    t.add(Wheel("wh", radius=0.3, mass=1000.0))
    t.connect("mot", "ga").connect("mot", "gb").connect("ga", "wh").connect("gb", "wh")
    model = t.compile()
    assert model.numeric({"i_ga": 3.0, "i_gb": 3.0}).speed_ratio("mot") == pytest.approx(3.0)
    with pytest.raises(ParameterError, match=r"parameters break a kinematic loop"):
        model.numeric({"i_gb": 3.0})
