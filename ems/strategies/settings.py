"""Each strategy's parameters, stated once: default, domain (bounds) and a one-line help.

A settings class is a frozen dataclass; every field is declared with :func:`setting`. The
strategy classes take their defaults from it, :func:`ems.strategies.registry.make_strategy`
validates ``--set`` overrides against it (unknown name with a close-match hint, not a number,
outside the domain: one :class:`~drivelines.errors.ParameterError` line), and ``ems run --help``
prints its help lines. The domain is what the strategy accepts, not a tuning search box
(:data:`ems.tuning.nsga.DEFAULT_BOUNDS` lies inside it).
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, ClassVar, cast

from drivelines.errors import ParameterError, suggest

__all__ = [
    "Setting",
    "setting",
    "StrategySettings",
    "RECMSSettings",
    "ECMSSettings",
    "ThermostatSettings",
    "DPSettings",
    "MPCSettings",
    "choice",
    "SETTINGS",
    "settings_help",
]


@dataclass(frozen=True)
class Setting:
    """One parameter: name, default (``None``: derived from the problem), domain, help.

    A choice (``choices`` not empty) takes one of those names instead of a number; an
    ``integer`` one a whole number in the domain."""

    name: str
    default: float | str | None
    low: float
    high: float
    help: str
    choices: tuple[str, ...] = ()
    integer: bool = False

    def describe(self) -> str:
        """``name=default in [low, high]: help`` (one line)."""
        if self.choices:
            return f"{self.name}={self.default} in {{{', '.join(self.choices)}}}: {self.help}"
        default = "auto" if self.default is None else f"{self.default:g}"
        return f"{self.name}={default} in [{self.low:g}, {self.high:g}]: {self.help}"


def setting(
    default: float | None, low: float, high: float, help: str, integer: bool = False
) -> Any:
    """A settings field with its default, domain ``[low, high]`` and one-line help
    (``integer``: whole numbers only)."""
    meta = {"low": low, "high": high, "help": help, "integer": integer}
    return field(default=default, metadata=meta)


def choice(default: str, choices: tuple[str, ...], help: str) -> Any:
    """A settings field that takes one of the names ``choices``."""
    meta = {"low": 0.0, "high": 0.0, "help": help, "choices": tuple(choices)}
    return field(default=default, metadata=meta)


class StrategySettings:
    """Base of the settings dataclasses (the methods read the fields' metadata)."""

    strategy: ClassVar[str] = ""

    @classmethod
    def settings(cls) -> tuple[Setting, ...]:
        """The parameters in declaration order."""
        return tuple(
            Setting(
                f.name,
                None if f.default is MISSING else f.default,
                f.metadata["low"],
                f.metadata["high"],
                f.metadata["help"],
                f.metadata.get("choices", ()),
                f.metadata.get("integer", False),
            )
            for f in fields(cast(Any, cls))
        )

    @classmethod
    def from_overrides(
        cls, overrides: dict | None = None, base: dict | None = None
    ) -> StrategySettings:
        """Settings from ``base`` values (e.g. the tuned ones) and validated ``overrides``.

        Raises
        ------
        ParameterError
            Unknown parameter (with a close-match hint), not a number, or outside the domain.
        """
        known = {s.name: s for s in cls.settings()}
        values: dict[str, Any] = dict(base or {})
        for key, value in (overrides or {}).items():
            if key not in known:
                raise ParameterError(
                    f"strategy '{cls.strategy}': unknown parameter '{key}' ({suggest(key, known)})"
                )
            s = known[key]
            if s.choices:
                if value not in s.choices:
                    raise ParameterError(
                        f"strategy '{cls.strategy}': parameter '{key}' = {value!r} is not one "
                        f"of {', '.join(s.choices)} ({suggest(str(value), s.choices)})"
                    )
                values[key] = value
                continue
            try:
                x = float(value)
            except (TypeError, ValueError):
                raise ParameterError(
                    f"strategy '{cls.strategy}': parameter '{key}' must be a number, got {value!r}"
                ) from None
            if not (math.isfinite(x) and s.low <= x <= s.high):
                raise ParameterError(
                    f"strategy '{cls.strategy}': parameter '{key}' = {x:g} is "
                    f"outside its domain [{s.low:g}, {s.high:g}] ({s.help})"
                )
            if s.integer and x != int(x):
                raise ParameterError(
                    f"strategy '{cls.strategy}': parameter '{key}' must be a whole number, "
                    f"got {x:g} ({s.help})"
                )
            values[key] = int(x) if s.integer else x
        return cls(**values)

    def as_dict(self) -> dict[str, Any]:
        """The values by name."""
        return {f.name: getattr(self, f.name) for f in fields(cast(Any, self))}


@dataclass(frozen=True)
class RECMSSettings(StrategySettings):
    """R-ECMS (thesis Table 5.1 medians)."""

    strategy: ClassVar[str] = "recms"
    r_chg: float = setting(
        1.5577, 0.0, 100.0, "regen-equivalence factor for a predicted SOC surplus [-]"
    )
    r_dis: float = setting(
        5.9779, 0.0, 100.0, "regen-equivalence factor for a predicted SOC deficit [-]"
    )
    d_ex: float = setting(
        0.4118, 0.0, 10.0, "expected braking deceleration per unit drive-off acceleration [-]"
    )
    d_min: float = setting(
        0.0,
        0.0,
        5.0,
        "least braking deceleration the regeneration is predicted at [m/s^2] (not in the "
        "thesis; 0 = off; 1.0 keeps real-world trips charge sustaining at a fuel cost on "
        "UDDS, docs/realworld.md)",
    )


@dataclass(frozen=True)
class ECMSSettings(StrategySettings):
    """ECMS (thesis Table 5.3 medians)."""

    strategy: ClassVar[str] = "ecms"
    s_chg: float = setting(0.9368, 0.0, 100.0, "equivalence factor when charging [-]")
    s_dis: float = setting(5.7046, 0.0, 100.0, "equivalence factor when discharging [-]")
    start_penalty_g: float = setting(
        1.0e3, 0.0, 1.0e6, "extra cost of an engine start above the target SOC [g]"
    )


@dataclass(frozen=True)
class ThermostatSettings(StrategySettings):
    """Thermostat rule (defaults derived from the SOC window of the problem)."""

    strategy: ClassVar[str] = "rule"
    soc_on: float | None = setting(
        None, 0.0, 1.0, "start below this SOC (auto: window bottom + 30 % of window to target) [-]"
    )
    soc_off: float | None = setting(
        None, 0.0, 1.0, "stop at or above this SOC (auto: the target) [-]"
    )
    soc_boost: float | None = setting(
        None, 0.0, 1.0, "full APU power below this SOC (auto: bottom + 20 %) [-]"
    )


@dataclass(frozen=True)
class DPSettings(StrategySettings):
    """Dynamic programming: no strategy parameters (the SOC grid is ``--soc-grid``)."""

    strategy: ClassVar[str] = "dp"


@dataclass(frozen=True)
class MPCSettings(StrategySettings):
    """Energy MPC (:mod:`ems.strategies.mpc`, docs/mpc_energy.md): horizon, preview, terminal
    cost and the local SOC grid of the DP inside the horizon."""

    strategy: ClassVar[str] = "mpc"
    horizon_s: float = setting(30.0, 1.0, 600.0, "preview and planning horizon [s] (--horizon)")
    preview: str = choice(
        "perfect", ("perfect", "noisy"), "the demand preview: the plant's own, or noisy (--preview)"
    )
    noise: float = setting(
        0.1, 0.0, 2.0, "noisy preview: std of the relative traction-power error 10 s ahead [-]"
    )
    noise_seed: int = setting(0, 0, 2**31 - 1, "noisy preview: seed of the errors", True)
    lambda_scale: float = setting(
        1.0,
        0.1,
        10.0,
        "terminal fuel value of SOC / that at the APU's best efficiency [-]",
    )
    soc_weight: float = setting(
        5.0,
        0.0,
        1.0e5,
        "terminal quadratic term: g per (percentage point of SOC)^2 off target (a calibration "
        "on UDDS + HWFET, docs/mpc_energy.md; uncalibrated 20)",
    )
    regen_credit: float = setting(
        1.0,
        0.0,
        1.0,
        "share of the regeneration predicted from the speed at the horizon's end (R-ECMS's "
        "table at 1 m/s^2) counted as SOC in the terminal cost [-]",
    )
    end_weight: float = setting(
        20.0, 1.0, 1.0e4, "cycle end inside the horizon: final-SOC penalty / terminal value [-]"
    )
    soc_points: int = setting(61, 5, 1001, "SOC nodes per stage of the local grid", True)


#: Settings class of each strategy name.
SETTINGS: dict[str, type[StrategySettings]] = {
    "recms": RECMSSettings,
    "ecms": ECMSSettings,
    "rule": ThermostatSettings,
    "dp": DPSettings,
    "mpc": MPCSettings,
}


def settings_help() -> str:
    """The ``--set`` help: every strategy's parameters, one ``strategy: name=default ...``
    group each."""
    parts = []
    for name, cls in SETTINGS.items():
        items = "; ".join(s.describe() for s in cls.settings())
        parts.append(f"{name}: {items or 'none'}")
    return " | ".join(parts)
