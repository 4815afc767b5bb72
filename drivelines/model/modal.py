"""Modal analysis of a compiled driveline: natural frequencies, damping ratios, mode shapes.

The modes are the eigenpairs ``A v = lambda v`` of the state matrix at one parameter set. A
complex pair ``lambda = -zeta w_n +/- j w_n sqrt(1 - zeta^2)`` is an oscillatory mode (natural
frequency ``w_n = |lambda|`` [rad/s], damping ratio ``zeta = -Re(lambda) / |lambda|``); a real
eigenvalue is a real mode: a rigid-body coast-down (all blocks turning together, the pole set
by the friction ``b`` when there is no road load), an overdamped shaft, or a pure integrator
(``lambda = 0``: no friction at all).

Mode shapes are given on the **block speeds** through the model's speed map
(``w_block = speed_map[block] @ x[:n_speed]``), so they do not depend on which speeds the
compiler chose as states, and on the **shaft twists**. They are scaled so that the block with
the largest speed amplitude has amplitude ``1 + 0j``; the twists carry the same scale (rad per
rad/s of that block's speed). For lightly damped modes the shape is nearly real: blocks with a
positive amplitude swing against those with a negative one.

Naming: each mode is described by the speed states that take part (amplitude weighted by the
square root of their reduced inertia, kept above 10 % of the largest) split by the sign of
their swing, and by the shaft holding most of the mode's potential energy ``k |theta|^2 / 2``.
The lowest-frequency oscillatory mode in which the wheel takes part is the **shuffle** mode
(driveline surge); the others are *torsional* modes.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

from drivelines.model.driveline_model import DrivelineModel, NumericModel

#: A speed state takes part in a mode when its inertia-weighted amplitude is above this share
#: of the largest one.
PARTICIPATION = 0.10
#: An eigenvalue is real when ``|Im| <= REAL_RTOL * spectral radius``.
REAL_RTOL = 1e-9
#: Parts of an eigenvalue below ``ROUNDOFF * ||A||_F`` are round-off of the eigensolver and
#: count as zero (an undamped mode gets ``zeta = 0``, a friction-free rigid body an integrator).
ROUNDOFF = 64 * np.finfo(float).eps
#: A mode twists a shaft when its potential energy is above this share of its kinetic energy.
TWIST_SHARE = 1e-3


def _plain(z: complex, digits: int = 12) -> list[float]:
    return [round(float(z.real), digits) + 0.0, round(float(z.imag), digits) + 0.0]


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


@dataclass(frozen=True)
class Mode:
    """One mode of a compiled driveline.

    Attributes
    ----------
    kind : str
        ``"oscillatory"`` (a complex pair, the upper eigenvalue kept), ``"real"`` or
        ``"integrator"`` (``lambda = 0``).
    label : str
        ``"shuffle"``, ``"torsional"``, ``"rigid-body"``, ``"overdamped"`` or ``"integrator"``.
    name : str
        A one-line description, e.g. ``"shuffle: w_tr against w_wh (shaft ds)"``.
    eigenvalue : complex
        ``lambda`` [1/s].
    omega_n_rad_s : float
        Natural frequency ``|lambda|`` [rad/s].
    frequency_hz : float
        Natural frequency ``|lambda| / 2 pi`` [Hz].
    omega_d_rad_s : float
        Damped frequency ``|Im lambda|`` [rad/s] (0 for real modes).
    damping_ratio : float
        ``-Re(lambda) / |lambda|`` [-]: 0 undamped, 1 for a stable real mode, NaN for an
        integrator.
    time_constant_s : float
        Decay time constant ``-1 / Re(lambda)`` [s] (inf for an undamped mode or integrator).
    shape : dict
        Block -> complex speed amplitude (normalised, see the module docstring).
    twist : dict
        Shaft -> complex twist amplitude [rad per rad/s of the reference block].
    states : dict
        State -> complex amplitude of the eigenvector (same scale).
    shafts : tuple of str
        Flexible shafts, most potential energy first (empty for a mode that twists nothing).
    """

    kind: str
    label: str
    name: str
    eigenvalue: complex
    omega_n_rad_s: float
    frequency_hz: float
    omega_d_rad_s: float
    damping_ratio: float
    time_constant_s: float
    shape: dict[str, complex] = field(repr=False)
    twist: dict[str, complex] = field(repr=False)
    states: dict[str, complex] = field(repr=False)
    shafts: tuple[str, ...] = ()

    @property
    def damped_frequency_hz(self) -> float:
        """Damped frequency ``|Im lambda| / 2 pi`` [Hz]."""
        return self.omega_d_rad_s / (2 * math.pi)

    @property
    def real_shape(self) -> dict[str, float]:
        """Block -> signed real amplitude (the real part of :attr:`shape`)."""
        return {b: float(z.real) for b, z in self.shape.items()}

    def shape_text(self, digits: int = 3) -> str:
        """``"gm +1.000, tr +0.286, wh -0.103"``: the signed real amplitudes of the blocks."""
        return ", ".join(f"{b} {v:+.{digits}f}" for b, v in self.real_shape.items())

    def to_dict(self) -> dict:
        """JSON-ready: complex numbers as ``[re, im]``, NaN/inf as ``None``."""
        return {
            "kind": self.kind,
            "label": self.label,
            "name": self.name,
            "eigenvalue": _plain(self.eigenvalue),
            "frequency_hz": self.frequency_hz,
            "omega_n_rad_s": self.omega_n_rad_s,
            "damped_frequency_hz": self.damped_frequency_hz,
            "omega_d_rad_s": self.omega_d_rad_s,
            "damping_ratio": _finite_or_none(self.damping_ratio),
            "time_constant_s": _finite_or_none(self.time_constant_s),
            "shafts": list(self.shafts),
            "shape": {b: round(v, 12) + 0.0 for b, v in self.real_shape.items()},
            "shape_complex": {b: _plain(z) for b, z in self.shape.items()},
            "twist": {s: _plain(z) for s, z in self.twist.items()},
            "states": {s: _plain(z) for s, z in self.states.items()},
        }


@dataclass(frozen=True)
class ModalAnalysis:
    """The modes of one model at one parameter set.

    Iterating, ``len()`` and indexing give the oscillatory modes (lowest frequency first); the
    real modes (rigid-body coast-down, overdamped shafts, integrators) are in
    :attr:`real_modes` (slowest first).
    """

    model: str
    parameters: dict[str, float]
    modes: tuple[Mode, ...]
    real_modes: tuple[Mode, ...]

    def __iter__(self) -> Iterator[Mode]:
        return iter(self.modes)

    def __len__(self) -> int:
        return len(self.modes)

    def __getitem__(self, k: int) -> Mode:
        return self.modes[k]

    @property
    def shuffle(self) -> Mode | None:
        """The shuffle mode (lowest oscillatory mode involving the wheel), or None."""
        return next((m for m in self.modes if m.label == "shuffle"), None)

    def to_dict(self) -> dict:
        """``{"modes": [...], "real_modes": [...]}`` (see :meth:`Mode.to_dict`)."""
        return {
            "modes": [m.to_dict() for m in self.modes],
            "real_modes": [m.to_dict() for m in self.real_modes],
        }

    def table(self) -> list[str]:
        """The modes as printable lines (frequencies, damping, eigenvalue, name, shape)."""
        lines = [f"oscillatory modes ({len(self.modes)}):"]
        if self.modes:
            lines.append(
                f"  {'#':>2} {'f_n [Hz]':>9} {'w_n [rad/s]':>11} {'zeta':>8} {'f_d [Hz]':>9}  mode"
            )
        for k, m in enumerate(self.modes, 1):
            lines.append(
                f"  {k:>2} {m.frequency_hz:9.4f} {m.omega_n_rad_s:11.4f} "
                f"{m.damping_ratio:8.5f} {m.damped_frequency_hz:9.4f}  {m.name}"
            )
            lines.append(f"     speeds: {m.shape_text()}")
            if m.twist:
                lines.append(
                    "     twists [rad per rad/s, phase]: "
                    + ", ".join(
                        f"{s} {abs(z):.3e} at {math.degrees(np.angle(z)):+.0f} deg"
                        for s, z in m.twist.items()
                    )
                )
        lines.append(f"real modes ({len(self.real_modes)}):")
        for m in self.real_modes:
            tau = "inf" if not math.isfinite(m.time_constant_s) else f"{m.time_constant_s:.4g}"
            lines.append(f"     lambda = {m.eigenvalue.real:.6g} 1/s, tau = {tau} s  {m.name}")
            lines.append(f"     speeds: {m.shape_text()}")
        return lines


def _shaft_stiffness(nm: NumericModel, d: int) -> np.ndarray:
    """Stiffness ``k_j`` of each flexible shaft from ``A = [[., -M^-1 K], [E, 0]]``."""
    nf = nm.A.shape[0] - d
    if nf == 0:
        return np.zeros(0)
    Km = -nm.mass_matrix @ nm.A[:d, d:]
    E = nm.A[d:, :d]
    k = np.zeros(nf)
    for j in range(nf):
        ee = float(E[j] @ E[j])
        k[j] = float(Km[:, j] @ E[j]) / ee if ee > 0 else 0.0
    return k


def _sides(v: np.ndarray, weights: np.ndarray, names) -> tuple[list[str], list[str]]:
    """Participating speed states split by the sign of their swing (reference side first)."""
    e = weights * np.abs(v)
    if e.size == 0 or e.max() == 0:
        return [], []
    ref = int(np.argmax(e))
    same: list[str] = []
    other: list[str] = []
    for k in np.flatnonzero(e >= PARTICIPATION * e.max()):
        (same if (v[k] * np.conj(v[ref])).real >= 0 else other).append(names[k])
    return same, other


def _relation(
    same: list[str],
    other: list[str],
    order: list[str],
    speed_states: list[str],
    wheel_states: set[str],
) -> str:
    """How the speed states move in a mode: together, one side against the other, or
    against a nearly still body or the ground (named after the most twisted shaft)."""
    where = f" (shaft {order[0]})" if order else ""
    if not order:  # nothing twists: a rigid-body motion (kinematic signs only)
        return ", ".join(same + other) + (" together" if len(same + other) > 1 else "")
    if other:
        return f"{', '.join(same)} against {', '.join(other)}{where}"
    # the other end barely moves (a heavy body) or is grounded: name what it is
    still = [s for s in speed_states if s in wheel_states and s not in same]
    anchor = f"the nearly still {', '.join(still)}" if still else "the ground"
    return f"{', '.join(same)} against {anchor}{where}"


def _real_mode(relation: str, zero: bool, twists: bool, tau: float, record: dict) -> Mode:
    """A non-oscillatory mode: an integrator, an overdamped twist or a rigid-body decay."""
    if zero:
        return Mode(
            "integrator", "integrator", f"integrator: {relation} (no friction to ground)", **record
        )
    if twists:
        return Mode("real", "overdamped", f"overdamped: {relation}", **record)
    return Mode("real", "rigid-body", f"rigid-body: {relation}, tau = {tau:.4g} s", **record)


def modal_analysis(
    model: DrivelineModel, params: Mapping[str, object] | None = None
) -> ModalAnalysis:
    """Modes of ``model`` at a parameter set.

    Parameters
    ----------
    model : DrivelineModel
        A compiled model.
    params : mapping, optional
        Parameter overrides in SI units (defaults for the rest).

    Returns
    -------
    ModalAnalysis
        Oscillatory modes (lowest natural frequency first) and real modes (slowest first).

    Raises
    ------
    ParameterError
        Unknown parameter or a value outside its range.
    """
    nm = model.numeric(params)
    A = nm.A
    n, d = A.shape[0], nm.mass_matrix.shape[0]
    lam, V = scipy.linalg.eig(A)
    rho = float(np.max(np.abs(lam))) if n else 0.0
    tiny = ROUNDOFF * float(np.linalg.norm(A)) if n else 0.0
    k_shaft = _shaft_stiffness(nm, d)
    shafts = [s.removeprefix("dtheta_") for s in model.states[d:]]
    weights = np.sqrt(np.clip(np.diag(nm.mass_matrix), 0.0, None))
    speed_states = list(model.states[:d])
    wheel_row = nm.speed_map.get(model.wheel, np.zeros(d))
    wheel_states = {speed_states[k] for k in np.flatnonzero(np.abs(wheel_row) > 0)}

    oscillatory, real = [], []
    for j in range(n):
        z = complex(lam[j])
        is_real = abs(z.imag) <= REAL_RTOL * max(rho, 1e-300)
        if not is_real and z.imag < 0:
            continue  # keep one of each conjugate pair
        v = V[:, j].astype(complex)
        if is_real:
            z, v = complex(z.real, 0.0), v.real.astype(complex)
        if abs(z.real) <= tiny:
            z = complex(0.0, z.imag)
        speeds = {b: complex(row @ v[:d]) for b, row in nm.speed_map.items()}
        ref = max(speeds, key=lambda b: abs(speeds[b]), default=None)
        scale = (
            speeds[ref]
            if ref is not None and abs(speeds[ref]) > 0
            else complex(v[np.argmax(np.abs(v))])
        )
        v = v / scale
        shape = {b: w / scale for b, w in speeds.items()}
        twist = {s: complex(v[d + k]) for k, s in enumerate(shafts)}
        potential = k_shaft * np.abs(v[d:]) ** 2
        kinetic = float(np.real(np.conj(v[:d]) @ nm.mass_matrix @ v[:d]))
        order = [
            shafts[k]
            for k in np.argsort(-potential, kind="stable")
            if potential[k] > TWIST_SHARE * kinetic
        ]
        omega_n = abs(z)
        zero = omega_n == 0.0
        zeta = float("nan") if zero else -z.real / omega_n + 0.0
        tau = math.inf if z.real == 0 else -1.0 / z.real
        same, other = _sides(v[:d], weights, speed_states)
        relation = _relation(same, other, order, speed_states, wheel_states)
        # the Mode fields shared by every kind (heterogeneous values: Any)
        record: dict[str, Any] = dict(
            eigenvalue=z,
            omega_n_rad_s=omega_n,
            frequency_hz=omega_n / (2 * math.pi),
            omega_d_rad_s=abs(z.imag),
            damping_ratio=zeta,
            time_constant_s=tau,
            shape=shape,
            twist=twist,
            states=dict(zip(model.states, v, strict=True)),
            shafts=tuple(order),
        )
        if not is_real:
            oscillatory.append((relation, same + other, record))
        else:
            real.append(_real_mode(relation, zero, bool(order), tau, record))

    oscillatory.sort(key=lambda item: item[2]["omega_n_rad_s"])
    modes, shuffle_named = [], False
    for relation, involved, record in oscillatory:
        label = "torsional"
        if not shuffle_named and wheel_states & set(involved):
            label, shuffle_named = "shuffle", True
        modes.append(Mode("oscillatory", label, f"{label}: {relation}", **record))
    real.sort(key=lambda m: m.omega_n_rad_s)
    return ModalAnalysis(model.name, dict(nm.parameters), tuple(modes), tuple(real))
