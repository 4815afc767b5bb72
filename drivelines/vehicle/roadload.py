"""Longitudinal road-load models, coast-down conversion and road-load estimation.

The longitudinal model of the thesis (Eq. 4.79-4.83) is

.. math::

    m \\ddot x = F_x - F_{roll} - F_{drag} - F_{grade}

with

* rolling resistance ``F_roll = (f0 + fs v) m g cos(eta)``  (Eq. 4.81),
* aerodynamic drag ``F_drag = 1/2 rho Cd A (v - v_wind) |v - v_wind|``  (Eq. 4.82; the printed
  equation drops ``rho`` and ``A`` and squares the relative speed, which loses the sign of the
  force in a strong tailwind),
* grade ``F_grade = m g sin(eta)``  (Eq. 4.83), ``eta = atan(grade)``.

Sign conventions (all SI):

* ``v_mps`` is the vehicle speed along its heading, m/s. Forward motion is positive.
* ``grade`` is the road slope as rise over run (``0.05`` = 5 %), positive uphill. The angle is
  ``eta = atan(grade)``.
* ``wind_mps`` is the wind velocity along the vehicle heading: positive is a **tailwind** (air
  moving in the direction of travel), negative a **headwind**. The relative air speed is
  ``v - wind_mps``, so a headwind increases drag.
* A road-load force is **positive when it resists forward motion** (it is subtracted from the
  tractive force). For ``v < 0`` the rolling and coast-down terms change sign with ``v`` so that
  they always oppose motion; at ``v == 0`` they take their forward-motion value (the force to
  overcome to start moving forward), which is what a quasi-static backward simulation needs.

The coast-down (EPA "target coefficient") model is ``F = A + B v + C v^2`` (thesis Eq. 5.13).
EPA publishes A in lbf, B in lbf/mph and C in lbf/mph^2; :meth:`CoastdownRoadLoad.from_epa`
converts them with 1 lbf = 4.4482216152605 N and 1 mph = 0.44704 m/s.

:func:`fit_coastdown` is the off-line least-squares fit and :class:`RoadLoadRLS` the recursive
least-squares estimator of thesis §5.4.2 (Eq. 5.14-5.17, Fig. 5.16).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from drivelines.errors import ParameterError
from drivelines.units import G_STANDARD, LBF_TO_N, MPS_PER_MPH
from drivelines.vehicle.road_domain import LAW_NAMES, coastdown_domain

__all__ = [
    "G_STANDARD",
    "LBF_TO_N",
    "MPH_TO_MPS",
    "RHO_AIR_STANDARD",
    "CoastdownRoadLoad",
    "PhysicalRoadLoad",
    "RecursiveLeastSquares",
    "RoadLoad",
    "RoadLoadLaw",
    "RoadLoadRLS",
    "coastdown_force",
    "fit_coastdown",
]

#: Density of dry air at 20 degC and 101.325 kPa, kg/m^3.
RHO_AIR_STANDARD = 1.2041
MPH_TO_MPS = MPS_PER_MPH  # the name this module has always exported


def _check_finite(
    where: str, name: str, value: float, *, positive: bool = False, nonnegative: bool = False
) -> float:
    """Validate a scalar parameter and return it as float."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{where}: {name} must be a number, got {value!r}") from None
    if not np.isfinite(value):
        raise ParameterError(f"{where}: {name} must be finite, got {value}")
    if positive and value <= 0.0:
        raise ParameterError(f"{where}: {name} must be > 0, got {value:g}")
    if nonnegative and value < 0.0:
        raise ParameterError(f"{where}: {name} must be >= 0, got {value:g}")
    return value


def _grade_terms(grade: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return ``(cos(eta), sin(eta))`` for a slope ``grade`` = tan(eta) (rise over run)."""
    grade = np.asarray(grade, dtype=float)
    eta = np.arctan(grade)
    return np.cos(eta), np.sin(eta)


@runtime_checkable
class RoadLoad(Protocol):
    """Anything that returns the road-load force resisting forward motion.

    Implementations must be vectorised: ``v_mps`` and ``grade`` broadcast against each other.
    """

    mass_kg: float

    def force(self, v_mps: ArrayLike, grade: ArrayLike = 0.0) -> NDArray[np.float64]:
        """Road-load force in N (positive resists forward motion) at speed ``v_mps`` (m/s)
        on a slope ``grade`` (rise/run, positive uphill)."""
        ...


class PhysicalRoadLoad:
    """Physics-based road load (thesis Eq. 4.81-4.83).

    Parameters
    ----------
    mass_kg : float
        Vehicle mass used for rolling and grade resistance, kg (> 0).
    f0 : float
        Speed-independent rolling-resistance coefficient, dimensionless (>= 0).
    fs : float
        Speed-dependent rolling-resistance coefficient, s/m (>= 0); ``f0 + fs*v`` is
        dimensionless with ``v`` in m/s.
    cd : float
        Aerodynamic drag coefficient, dimensionless (>= 0).
    frontal_area_m2 : float
        Frontal area, m^2 (>= 0).
    rho : float, optional
        Air density, kg/m^3 (default 1.2041, dry air at 20 degC, 1 atm).
    g : float, optional
        Gravitational acceleration, m/s^2 (default 9.80665).
    wind_mps : float, optional
        Wind velocity along the heading, m/s: positive = tailwind, negative = headwind.

    Examples
    --------
    >>> rl = PhysicalRoadLoad(1300, 0.0074, 0.00027, 0.32, 2.2)
    >>> round(float(rl.force(0.0)), 3)   # f0 m g
    94.34
    """

    def __init__(
        self,
        mass_kg: float,
        f0: float,
        fs: float,
        cd: float,
        frontal_area_m2: float,
        rho: float = RHO_AIR_STANDARD,
        g: float = G_STANDARD,
        wind_mps: float = 0.0,
    ):
        where = "PhysicalRoadLoad"
        self.mass_kg = _check_finite(where, "mass_kg", mass_kg, positive=True)
        self.f0 = _check_finite(where, "f0", f0, nonnegative=True)
        self.fs = _check_finite(where, "fs", fs, nonnegative=True)
        self.cd = _check_finite(where, "cd", cd, nonnegative=True)
        self.frontal_area_m2 = _check_finite(
            where, "frontal_area_m2", frontal_area_m2, nonnegative=True
        )
        self.rho = _check_finite(where, "rho", rho, positive=True)
        self.g = _check_finite(where, "g", g, positive=True)
        self.wind_mps = _check_finite(where, "wind_mps", wind_mps)

    def rolling(self, v_mps: ArrayLike, grade: ArrayLike = 0.0) -> NDArray[np.float64]:
        """Rolling resistance ``(f0 + fs |v|) m g cos(eta)`` in N, signed to oppose motion."""
        v = np.asarray(v_mps, dtype=float)
        cos_eta, _ = _grade_terms(grade)
        direction = np.where(v < 0.0, -1.0, 1.0)
        return direction * (self.f0 + self.fs * np.abs(v)) * self.mass_kg * self.g * cos_eta

    def drag(self, v_mps: ArrayLike) -> NDArray[np.float64]:
        """Aerodynamic drag ``1/2 rho Cd A (v - v_wind)|v - v_wind|`` in N."""
        v_rel = np.asarray(v_mps, dtype=float) - self.wind_mps
        return 0.5 * self.rho * self.cd * self.frontal_area_m2 * v_rel * np.abs(v_rel)

    def grade_force(self, grade: ArrayLike) -> NDArray[np.float64]:
        """Grade resistance ``m g sin(atan(grade))`` in N (positive uphill)."""
        _, sin_eta = _grade_terms(grade)
        return self.mass_kg * self.g * sin_eta

    def force(self, v_mps: ArrayLike, grade: ArrayLike = 0.0) -> NDArray[np.float64]:
        """Total road-load force in N resisting forward motion.

        Parameters
        ----------
        v_mps : array_like
            Vehicle speed, m/s.
        grade : array_like, optional
            Road slope, rise/run (positive uphill).

        Returns
        -------
        numpy.ndarray
            ``F_roll + F_drag + F_grade`` in N, broadcast over the inputs.
        """
        return self.rolling(v_mps, grade) + self.drag(v_mps) + self.grade_force(grade)

    def to_coastdown(self) -> CoastdownRoadLoad:
        """Equivalent ``A + B v + C v^2`` coefficients on level ground in still air.

        Returns
        -------
        CoastdownRoadLoad
            ``A = f0 m g`` (N), ``B = fs m g`` (N/(m/s)), ``C = rho Cd A / 2`` (N/(m/s)^2).
            Exact in still air on level ground; on a slope the coast-down form omits the
            ``cos(eta)`` factor on rolling resistance.
        """
        mg = self.mass_kg * self.g
        return CoastdownRoadLoad(
            self.f0 * mg,
            self.fs * mg,
            0.5 * self.rho * self.cd * self.frontal_area_m2,
            self.mass_kg,
            g=self.g,
        )

    def __repr__(self) -> str:
        return (
            f"PhysicalRoadLoad(mass_kg={self.mass_kg:g}, f0={self.f0:g}, fs={self.fs:g}, "
            f"cd={self.cd:g}, frontal_area_m2={self.frontal_area_m2:g}, rho={self.rho:g}, "
            f"g={self.g:g}, wind_mps={self.wind_mps:g})"
        )


class CoastdownRoadLoad:
    """Coast-down road load ``F = A + B v + C v^2 + m g sin(atan(grade))``.

    Parameters
    ----------
    a_n : float
        Constant term A, N.
    b_n_per_mps : float
        Linear term B, N/(m/s).
    c_n_per_mps2 : float
        Quadratic term C, N/(m/s)^2.
    mass_kg : float
        Vehicle mass for the grade term, kg (> 0).
    g : float, optional
        Gravitational acceleration, m/s^2 (default 9.80665).

    Notes
    -----
    Coefficients may be negative individually (fitted B often is), but the resulting force is
    used as-is. For ``v < 0`` the force is mirrored, ``-(A + B|v| + C v^2)``, so that it opposes
    motion.
    """

    def __init__(
        self,
        a_n: float,
        b_n_per_mps: float,
        c_n_per_mps2: float,
        mass_kg: float,
        g: float = G_STANDARD,
    ):
        where = "CoastdownRoadLoad"
        self.a_n = _check_finite(where, "a_n", a_n)
        self.b_n_per_mps = _check_finite(where, "b_n_per_mps", b_n_per_mps)
        self.c_n_per_mps2 = _check_finite(where, "c_n_per_mps2", c_n_per_mps2)
        self.mass_kg = _check_finite(where, "mass_kg", mass_kg, positive=True)
        self.g = _check_finite(where, "g", g, positive=True)

    @classmethod
    def from_epa(
        cls,
        a_lbf: float,
        b_lbf_per_mph: float,
        c_lbf_per_mph2: float,
        mass_kg: float,
        g: float = G_STANDARD,
    ) -> CoastdownRoadLoad:
        """Build from EPA target coefficients.

        Parameters
        ----------
        a_lbf : float
            Target coefficient A, lbf.
        b_lbf_per_mph : float
            Target coefficient B, lbf/mph.
        c_lbf_per_mph2 : float
            Target coefficient C, lbf/mph^2.
        mass_kg : float
            Vehicle mass for the grade term, kg.
        g : float, optional
            Gravitational acceleration, m/s^2.

        Returns
        -------
        CoastdownRoadLoad
            With ``A = a*4.44822 N``, ``B = b*4.44822/0.44704 N/(m/s)``,
            ``C = c*4.44822/0.44704^2 N/(m/s)^2``.
        """
        where = "CoastdownRoadLoad.from_epa"
        a = _check_finite(where, "a_lbf", a_lbf)
        b = _check_finite(where, "b_lbf_per_mph", b_lbf_per_mph)
        c = _check_finite(where, "c_lbf_per_mph2", c_lbf_per_mph2)
        return cls(
            a * LBF_TO_N, b * LBF_TO_N / MPH_TO_MPS, c * LBF_TO_N / MPH_TO_MPS**2, mass_kg, g=g
        )

    def to_epa(self) -> tuple[float, float, float]:
        """Coefficients in EPA units.

        Returns
        -------
        tuple of float
            ``(A lbf, B lbf/mph, C lbf/mph^2)``.
        """
        return (
            self.a_n / LBF_TO_N,
            self.b_n_per_mps * MPH_TO_MPS / LBF_TO_N,
            self.c_n_per_mps2 * MPH_TO_MPS**2 / LBF_TO_N,
        )

    @property
    def coefficients(self) -> tuple[float, float, float]:
        """``(A N, B N/(m/s), C N/(m/s)^2)``."""
        return (self.a_n, self.b_n_per_mps, self.c_n_per_mps2)

    def force(self, v_mps: ArrayLike, grade: ArrayLike = 0.0) -> NDArray[np.float64]:
        """Road-load force in N resisting forward motion.

        Parameters
        ----------
        v_mps : array_like
            Vehicle speed, m/s.
        grade : array_like, optional
            Road slope, rise/run (positive uphill).

        Returns
        -------
        numpy.ndarray
            ``A + B v + C v^2 + m g sin(atan(grade))`` in N.
        """
        v = np.asarray(v_mps, dtype=float)
        speed = np.abs(v)
        direction = np.where(v < 0.0, -1.0, 1.0)
        _, sin_eta = _grade_terms(grade)
        level = self.a_n + self.b_n_per_mps * speed + self.c_n_per_mps2 * speed**2
        return direction * level + self.mass_kg * self.g * sin_eta

    def __repr__(self) -> str:
        return (
            f"CoastdownRoadLoad(a_n={self.a_n:g}, b_n_per_mps={self.b_n_per_mps:g}, "
            f"c_n_per_mps2={self.c_n_per_mps2:g}, mass_kg={self.mass_kg:g})"
        )


def coastdown_force(
    mass_kg: float,
    accel_mps2: ArrayLike,
    grade: ArrayLike = 0.0,
    traction_n: ArrayLike = 0.0,
    g: float = G_STANDARD,
) -> NDArray[np.float64]:
    """Level-road resistance force implied by a measured acceleration (thesis Eq. 5.17).

    From ``m a = F_x - F_level - m g sin(eta)``:
    ``F_level = F_x - m a - m g sin(atan(grade))``. When coasting (``F_x = 0``) and
    decelerating, ``a < 0`` and the result is positive. (The printed Eq. 5.17,
    ``y = m x' - m g sin(alpha)``, has the velocity in place of the acceleration and the wrong
    sign on the inertial term.)

    Parameters
    ----------
    mass_kg : float
        Vehicle mass (including rotating-mass equivalent if wanted), kg.
    accel_mps2 : array_like
        Measured longitudinal acceleration, m/s^2.
    grade : array_like, optional
        Road slope, rise/run.
    traction_n : array_like, optional
        Tractive force at the wheels, N (0 while coasting).
    g : float, optional
        Gravitational acceleration, m/s^2.

    Returns
    -------
    numpy.ndarray
        Force ``A + B v + C v^2`` that the measurement implies, N.
    """
    mass_kg = _check_finite("coastdown_force", "mass_kg", mass_kg, positive=True)
    _, sin_eta = _grade_terms(grade)
    return (
        np.asarray(traction_n, dtype=float)
        - mass_kg * np.asarray(accel_mps2, dtype=float)
        - mass_kg * g * sin_eta
    )


def fit_coastdown(v_mps: ArrayLike, force_n: ArrayLike) -> tuple[float, float, float]:
    """Least-squares fit of ``F = A + B v + C v^2`` to measured (speed, force) pairs.

    Parameters
    ----------
    v_mps : array_like
        Speeds, m/s (at least three distinct values).
    force_n : array_like
        Road-load forces at those speeds, N.

    Returns
    -------
    tuple of float
        ``(A N, B N/(m/s), C N/(m/s)^2)``.

    Raises
    ------
    ParameterError
        If the arrays differ in length, contain non-finite values or have fewer than three
        distinct speeds.
    """
    v = np.asarray(v_mps, dtype=float).ravel()
    f = np.asarray(force_n, dtype=float).ravel()
    if v.shape != f.shape:
        raise ParameterError(
            f"fit_coastdown: v_mps and force_n must have the same length, got {v.size} and {f.size}"
        )
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(f))):
        raise ParameterError(
            "fit_coastdown: v_mps and force_n must be finite, got NaN or inf "
            "(drop invalid samples first)"
        )
    if np.unique(v).size < 3:
        raise ParameterError(
            f"fit_coastdown: need at least 3 distinct speeds, got {np.unique(v).size}"
        )
    phi = np.column_stack([np.ones_like(v), v, v**2])
    theta, *_ = np.linalg.lstsq(phi, f, rcond=None)
    return float(theta[0]), float(theta[1]), float(theta[2])


class RecursiveLeastSquares:
    """Exponentially weighted recursive least squares for ``y = theta^T phi``.

    Parameters
    ----------
    theta0 : array_like
        Initial parameter vector (n,).
    p0 : array_like
        Initial covariance: a scalar (times identity), a vector (diagonal) or an (n, n) matrix.
        Larger values mean less confidence in ``theta0``.
    forgetting : float, optional
        Forgetting factor ``lambda`` in (0, 1]; 1 is growing memory (the thesis value).

    Notes
    -----
    Update (Uncini 2015; thesis Fig. 5.16)::

        e = y - phi^T theta
        G = P phi / (lambda + phi^T P phi)
        theta <- theta + G e
        P <- (P - G phi^T P) / lambda

    The covariance is re-symmetrised after every update.
    """

    def __init__(self, theta0: ArrayLike, p0: ArrayLike, forgetting: float = 1.0):
        theta = np.asarray(theta0, dtype=float).ravel().copy()
        n = theta.size
        if n == 0 or not np.all(np.isfinite(theta)):
            raise ParameterError(
                f"RecursiveLeastSquares: theta0 must be a finite non-empty vector, got {theta0!r}"
            )
        p = np.asarray(p0, dtype=float)
        if p.ndim == 0:
            p = float(p) * np.eye(n)
        elif p.ndim == 1:
            if p.size != n:
                raise ParameterError(
                    f"RecursiveLeastSquares: p0 diagonal must have {n} entries, got {p.size}"
                )
            p = np.diag(p)
        elif p.shape != (n, n):
            raise ParameterError(f"RecursiveLeastSquares: p0 must be ({n}, {n}), got {p.shape}")
        if not np.all(np.isfinite(p)) or np.any(np.linalg.eigvalsh(0.5 * (p + p.T)) <= 0):
            raise ParameterError(
                "RecursiveLeastSquares: p0 must be symmetric positive "
                "definite, got a matrix with a non-positive eigenvalue"
            )
        lam = _check_finite("RecursiveLeastSquares", "forgetting", forgetting, positive=True)
        if lam > 1.0:
            raise ParameterError(
                f"RecursiveLeastSquares: forgetting must be in (0, 1], got {lam:g}"
            )
        self.theta = theta
        self.p = p.copy()
        self.forgetting = lam
        self.n_updates = 0

    def update(self, phi: ArrayLike, y: float) -> NDArray[np.float64]:
        """Assimilate one sample.

        Parameters
        ----------
        phi : array_like
            Regressor (n,).
        y : float
            Measured output.

        Returns
        -------
        numpy.ndarray
            Updated parameter vector (a copy).
        """
        phi = np.asarray(phi, dtype=float).ravel()
        y = float(y)
        if phi.size != self.theta.size or not np.all(np.isfinite(phi)) or not np.isfinite(y):
            raise ParameterError(
                f"RecursiveLeastSquares.update: need a finite regressor of "
                f"length {self.theta.size} and finite y, got phi={phi}, y={y}"
            )
        p_phi = self.p @ phi
        gain = p_phi / (self.forgetting + phi @ p_phi)
        error = y - phi @ self.theta
        self.theta = self.theta + gain * error
        self.p = (self.p - np.outer(gain, p_phi)) / self.forgetting
        self.p = 0.5 * (self.p + self.p.T)
        self.n_updates += 1
        return self.theta.copy()


class RoadLoadRLS:
    """On-line estimator of coast-down coefficients ``(A, B, C)`` (thesis §5.4.2).

    Regressor ``phi = [1, v, v^2]`` (Eq. 5.16); measured output
    ``y = F_x - m a - m g sin(atan(grade))`` (Eq. 5.17, corrected, see
    :func:`coastdown_force`).

    Parameters
    ----------
    mass_kg : float
        Vehicle mass, kg.
    theta0 : tuple of float, optional
        Initial ``(A N, B N/(m/s), C N/(m/s)^2)``.
    p0 : array_like, optional
        Initial covariance (scalar, diagonal or matrix) in SI units. The default is a
        weak prior scaled to the regressor magnitudes.
    forgetting : float, optional
        Forgetting factor in (0, 1]; the thesis uses 1 (growing memory). Use < 1 to track
        changing conditions (wind, surface).
    g : float, optional
        Gravitational acceleration, m/s^2.

    Notes
    -----
    The thesis Table 5.11 initial values (A=10, B=0.1, C=0.01, P=diag(0.01, 0.1, 0.1)) are in
    lbf/mph units and a tightly calibrated prior; the default here is an uninformative prior in
    SI units, which converges in a few hundred samples of a 100-40 km/h coast-down.
    """

    def __init__(
        self,
        mass_kg: float,
        theta0: tuple[float, float, float] = (100.0, 1.0, 0.3),
        p0: ArrayLike | None = None,
        forgetting: float = 1.0,
        g: float = G_STANDARD,
    ):
        self.mass_kg = _check_finite("RoadLoadRLS", "mass_kg", mass_kg, positive=True)
        self.g = _check_finite("RoadLoadRLS", "g", g, positive=True)
        if p0 is None:
            p0 = np.array([1e6, 1e4, 1e1])
        self._rls = RecursiveLeastSquares(theta0, p0, forgetting)

    @property
    def coefficients(self) -> tuple[float, float, float]:
        """Current estimate ``(A N, B N/(m/s), C N/(m/s)^2)``."""
        a, b, c = self._rls.theta
        return float(a), float(b), float(c)

    @property
    def covariance(self) -> NDArray[np.float64]:
        """Current 3x3 covariance matrix (SI units)."""
        return self._rls.p.copy()

    def update(
        self, v_mps: float, accel_mps2: float, grade: float = 0.0, traction_n: float = 0.0
    ) -> tuple[float, float, float]:
        """Assimilate one sample of speed, acceleration, slope (and tractive force).

        Parameters
        ----------
        v_mps : float
            Speed, m/s.
        accel_mps2 : float
            Measured acceleration, m/s^2.
        grade : float, optional
            Road slope, rise/run.
        traction_n : float, optional
            Tractive force at the wheels, N (0 when coasting).

        Returns
        -------
        tuple of float
            Updated ``(A, B, C)`` in SI units.
        """
        y = float(coastdown_force(self.mass_kg, accel_mps2, grade, traction_n, self.g))
        v = float(v_mps)
        self._rls.update((1.0, v, v * v), y)
        return self.coefficients

    def update_many(
        self,
        v_mps: ArrayLike,
        accel_mps2: ArrayLike,
        grade: ArrayLike = 0.0,
        traction_n: ArrayLike = 0.0,
    ) -> NDArray[np.float64]:
        """Assimilate a time series sample by sample (the estimator is sequential).

        Parameters
        ----------
        v_mps, accel_mps2, grade, traction_n : array_like
            Broadcastable time series (SI units as in :meth:`update`).

        Returns
        -------
        numpy.ndarray
            History of estimates, shape (n_samples, 3).
        """
        v, a, gr, fx = np.broadcast_arrays(
            *(np.asarray(x, dtype=float).ravel() for x in (v_mps, accel_mps2, grade, traction_n))
        )
        y = coastdown_force(self.mass_kg, a, gr, fx, self.g)
        history = np.empty((v.size, 3))
        for k in range(v.size):  # inherently sequential
            history[k] = self._rls.update((1.0, v[k], v[k] * v[k]), y[k])
        return history

    def to_roadload(self) -> CoastdownRoadLoad:
        """The current estimate as a :class:`CoastdownRoadLoad`."""
        return CoastdownRoadLoad(*self.coefficients, self.mass_kg, g=self.g)


@dataclass(frozen=True)
class RoadLoadLaw:
    """A vehicle's road-load law without its mass: the kind and the coefficients.

    A :class:`~drivelines.vehicle.Vehicle` keeps this and binds it to its one mass on use
    (``vehicle.road_load`` is ``law.at(vehicle.mass_kg)``), so the rolling and grade terms can
    never read another mass than the driveline's ``m``.

    Attributes
    ----------
    kind : {"epa_coastdown", "physical"}
    coefficients : tuple of float
        ``epa_coastdown``: ``(A lbf, B lbf/mph, C lbf/mph^2)`` (:meth:`CoastdownRoadLoad.from_epa`);
        ``physical``: ``(f0, fs s/m, Cd, frontal area m^2)`` (:class:`PhysicalRoadLoad`).
    """

    kind: str
    coefficients: tuple[float, ...]
    #: The coefficients' parameter names, for messages (default: A, B, C / f0, fs, Cd, area).
    names: tuple[str, ...] = field(default=(), compare=False, repr=False)

    def __post_init__(self) -> None:
        if self.kind not in ("epa_coastdown", "physical"):
            raise ParameterError(
                f"RoadLoadLaw: kind must be 'epa_coastdown' or 'physical', got {self.kind!r}"
            )
        default = LAW_NAMES[self.kind]
        if len(self.coefficients) != len(default):
            raise ParameterError(
                f"RoadLoadLaw: '{self.kind}' takes {len(default)} coefficients, got "
                f"{len(self.coefficients)}"
            )
        names = tuple(self.names) or default
        if len(names) != len(default):
            raise ParameterError(f"RoadLoadLaw: names must name {len(default)} coefficients")
        for name, value in zip(names, self.coefficients, strict=True):
            _check_finite("road load", name, value)
        if self.kind == "epa_coastdown":
            a, b, c = self.coefficients
            coastdown_domain(a, b, c, names)
        else:
            for name, value in zip(names, self.coefficients, strict=True):
                _check_finite("road load", name, value, nonnegative=True)

    def at(self, mass_kg: float) -> CoastdownRoadLoad | PhysicalRoadLoad:
        """The road-load model of a vehicle of mass ``mass_kg`` (kg)."""
        if self.kind == "epa_coastdown":
            a, b, c = self.coefficients
            return CoastdownRoadLoad.from_epa(a, b, c, mass_kg)
        f0, fs, cd, area = self.coefficients
        return PhysicalRoadLoad(mass_kg, f0, fs, cd, area)
