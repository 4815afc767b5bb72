"""Linear single-track ("bicycle") model of planar vehicle dynamics (thesis §4.4.4).

States ``x = [v_y, r]``: lateral velocity of the centre of gravity in the body frame (m/s,
positive to the left) and yaw rate (rad/s, positive counter-clockwise seen from above). Input
``delta``: front road-wheel steer angle (rad, positive to the left). Longitudinal speed ``vx``
(m/s, > 0) is a scheduling parameter.

Derivation (ISO 8855 axes, small angles, linear tyres, no aligning moment)::

    slip angles      alpha_f = (v_y + a1 r)/vx - delta,   alpha_r = (v_y - a2 r)/vx
    lateral forces   F_yf = -C_f alpha_f,   F_yr = -C_r alpha_r
    Newton (body)    m (dv_y/dt + vx r) = F_yf + F_yr
    yaw              Izz dr/dt = a1 F_yf - a2 F_yr

hence

.. math::

    \\dot v_y &= -\\frac{C_f + C_r}{m v_x} v_y
                + \\left(\\frac{a_2 C_r - a_1 C_f}{m v_x} - v_x\\right) r
                + \\frac{C_f}{m}\\delta \\\\
    \\dot r   &= \\frac{a_2 C_r - a_1 C_f}{I_{zz} v_x} v_y
                - \\frac{a_1^2 C_f + a_2^2 C_r}{I_{zz} v_x} r + \\frac{a_1 C_f}{I_{zz}}\\delta

Lateral acceleration of the CG (what an accelerometer measures): ``a_y = dv_y/dt + vx r``.

Steady state: ``r/delta = vx / (L + K vx^2)`` with wheelbase ``L = a1 + a2`` and understeer
gradient ``K = m (a2 C_r - a1 C_f) / (L C_f C_r)`` (rad per m/s^2); ``K > 0`` understeer,
``K = 0`` neutral steer (``r/delta = vx/L``), ``K < 0`` oversteer (unstable above
``vx_crit = sqrt(-L/K)``).

Differences from the printed thesis equations: Eq. 4.98 omits the ``-vx r`` term of the
``v_y`` equation (from the rotating frame; Eq. 4.87/4.90 already carry it with the wrong sign,
``+psi' x'``, whereas Eq. 4.84 gives ``F_y = m(y'' + psi' x')``); Eq. 4.95 gives the rear slip
angle as ``beta + a2 psi'/x' - delta`` (the rear is not steered and the yaw term enters with a
minus sign); Eq. 4.96 has the overall sign of the yaw moment flipped relative to Eq. 4.94.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    import control

from drivelines.errors import ParameterError

__all__ = [
    "bicycle_matrices",
    "bicycle_statespace",
    "critical_speed",
    "steady_state_yaw_gain",
    "understeer_gradient",
]


def _positive(where: str, **values: float) -> dict[str, float]:
    out = {}
    for name, value in values.items():
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ParameterError(f"{where}: {name} must be a number, got {value!r}") from None
        if not np.isfinite(v) or v <= 0.0:
            raise ParameterError(f"{where}: {name} must be finite and > 0, got {value!r}")
        out[name] = v
    return out


def bicycle_matrices(
    vx_mps: float,
    mass_kg: float,
    izz_kgm2: float,
    a1_m: float,
    a2_m: float,
    c_alpha_front: float,
    c_alpha_rear: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """State and input matrices of the linear bicycle model at speed ``vx_mps``.

    Parameters
    ----------
    vx_mps : float
        Longitudinal speed, m/s (> 0; the model is singular at standstill).
    mass_kg : float
        Vehicle mass, kg.
    izz_kgm2 : float
        Yaw moment of inertia about the CG, kg m^2.
    a1_m : float
        Distance from CG to front axle, m.
    a2_m : float
        Distance from CG to rear axle, m.
    c_alpha_front : float
        Front-axle cornering stiffness (both tyres), N/rad.
    c_alpha_rear : float
        Rear-axle cornering stiffness (both tyres), N/rad.

    Returns
    -------
    A : numpy.ndarray
        (2, 2) state matrix for ``x = [v_y (m/s), r (rad/s)]``, 1/s and m/s units.
    B : numpy.ndarray
        (2, 1) input matrix for ``u = [delta (rad)]``.

    Raises
    ------
    ParameterError
        If any argument is not finite and strictly positive.
    """
    p = _positive(
        "bicycle_matrices",
        vx_mps=vx_mps,
        mass_kg=mass_kg,
        izz_kgm2=izz_kgm2,
        a1_m=a1_m,
        a2_m=a2_m,
        c_alpha_front=c_alpha_front,
        c_alpha_rear=c_alpha_rear,
    )
    vx, m, izz = p["vx_mps"], p["mass_kg"], p["izz_kgm2"]
    a1, a2, cf, cr = p["a1_m"], p["a2_m"], p["c_alpha_front"], p["c_alpha_rear"]
    a = np.array(
        [
            [-(cf + cr) / (m * vx), (a2 * cr - a1 * cf) / (m * vx) - vx],
            [(a2 * cr - a1 * cf) / (izz * vx), -(a1**2 * cf + a2**2 * cr) / (izz * vx)],
        ]
    )
    b = np.array([[cf / m], [a1 * cf / izz]])
    return a, b


def bicycle_statespace(
    vx_mps: float,
    mass_kg: float,
    izz_kgm2: float,
    a1_m: float,
    a2_m: float,
    c_alpha_front: float,
    c_alpha_rear: float,
    name: str = "bicycle",
) -> control.StateSpace:
    """The bicycle model as a named :class:`control.StateSpace`.

    Parameters
    ----------
    vx_mps, mass_kg, izz_kgm2, a1_m, a2_m, c_alpha_front, c_alpha_rear : float
        As in :func:`bicycle_matrices` (SI units).
    name : str, optional
        System name.

    Returns
    -------
    control.StateSpace
        States ``v_y`` (m/s), ``r`` (rad/s); input ``delta`` (rad); outputs ``r`` (rad/s)
        and ``a_y`` (m/s^2, lateral acceleration of the CG, ``dv_y/dt + vx r``).
    """
    import control  # local import: python-control is heavy

    a, b = bicycle_matrices(vx_mps, mass_kg, izz_kgm2, a1_m, a2_m, c_alpha_front, c_alpha_rear)
    vx = float(vx_mps)
    c = np.array([[0.0, 1.0], [a[0, 0], a[0, 1] + vx]])
    d = np.array([[0.0], [b[0, 0]]])
    return control.ss(
        a, b, c, d, states=["v_y", "r"], inputs=["delta"], outputs=["r", "a_y"], name=name
    )


def understeer_gradient(
    mass_kg: float, a1_m: float, a2_m: float, c_alpha_front: float, c_alpha_rear: float
) -> float:
    """Understeer gradient ``K = m (a2 C_r - a1 C_f) / (L C_f C_r)``.

    Parameters
    ----------
    mass_kg, a1_m, a2_m, c_alpha_front, c_alpha_rear : float
        As in :func:`bicycle_matrices`.

    Returns
    -------
    float
        K in rad/(m/s^2); positive = understeer.
    """
    p = _positive(
        "understeer_gradient",
        mass_kg=mass_kg,
        a1_m=a1_m,
        a2_m=a2_m,
        c_alpha_front=c_alpha_front,
        c_alpha_rear=c_alpha_rear,
    )
    m, a1, a2 = p["mass_kg"], p["a1_m"], p["a2_m"]
    cf, cr = p["c_alpha_front"], p["c_alpha_rear"]
    return m * (a2 * cr - a1 * cf) / ((a1 + a2) * cf * cr)


def steady_state_yaw_gain(
    vx_mps: float,
    mass_kg: float,
    a1_m: float,
    a2_m: float,
    c_alpha_front: float,
    c_alpha_rear: float,
) -> float:
    """Closed-form steady-state yaw-rate gain ``r/delta = vx / (L + K vx^2)``.

    Parameters
    ----------
    vx_mps, mass_kg, a1_m, a2_m, c_alpha_front, c_alpha_rear : float
        As in :func:`bicycle_matrices`.

    Returns
    -------
    float
        Gain in (rad/s)/rad; infinite at the critical speed of an oversteering vehicle.
    """
    vx = _positive("steady_state_yaw_gain", vx_mps=vx_mps)["vx_mps"]
    k = understeer_gradient(mass_kg, a1_m, a2_m, c_alpha_front, c_alpha_rear)
    denom = (a1_m + a2_m) + k * vx**2
    return float(vx / denom) if denom != 0.0 else float("inf")


def critical_speed(
    mass_kg: float, a1_m: float, a2_m: float, c_alpha_front: float, c_alpha_rear: float
) -> float:
    """Speed above which an oversteering vehicle is unstable, ``sqrt(-L/K)``.

    Returns
    -------
    float
        Critical speed in m/s, ``inf`` for neutral or understeering vehicles.
    """
    k = understeer_gradient(mass_kg, a1_m, a2_m, c_alpha_front, c_alpha_rear)
    if k >= 0.0:
        return float("inf")
    return float(np.sqrt(-(a1_m + a2_m) / k))
