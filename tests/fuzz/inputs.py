"""Input files of the fuzz suite and the corpus: cycle CSV texts and TOML topology texts.

Small on purpose (tens to hundreds of rows), so that a run of a strategy on them takes well
under a second; the corpus and the hypothesis strategies both build on these.
"""

from __future__ import annotations

import numpy as np

HEADER = "time_s,speed_mps,grade"


def cycle_csv(t, v, g=None, header: str = HEADER, sep: str = ",") -> str:
    """A cycle CSV text from time [s], speed [m/s] and grade (rise/run) columns."""
    g = np.zeros(len(t)) if g is None else g
    rows = [sep.join(f"{x:.6g}" for x in row) for row in zip(t, v, g, strict=True)]
    return "\n".join([header.replace(",", sep), *rows]) + "\n"


def short_trip(n: int = 30, top_mps: float = 12.0, grade: float = 0.0, dt: float = 1.0) -> str:
    """Accelerate, cruise, brake: ``n`` rows at step ``dt`` (a stop at both ends)."""
    t = np.arange(n) * dt
    x = np.linspace(0.0, 1.0, n)
    v = top_mps * np.clip(np.minimum(x, 1.0 - x) * 4.0, 0.0, 1.0)
    v[0] = v[-1] = 0.0
    return cycle_csv(t, v, np.full(n, grade))


def climb(kph: float = 100.0, grade: float = 0.08, seconds: int = 400) -> str:
    """Drive-off to ``kph`` in 20 s, then hold it up a constant ``grade`` (issue 11's hill)."""
    t = np.arange(seconds + 1, dtype=float)
    v = np.minimum(t / 20.0, 1.0) * kph / 3.6
    return cycle_csv(t, v, np.where(t > 20, grade, 0.0))


def standstill(n: int = 20) -> str:
    """A cycle that never moves (zero distance)."""
    return cycle_csv(np.arange(n, dtype=float), np.zeros(n))


def three_hour_steps() -> str:
    """Three rows, 3600 s apart (issue 11: the SOC left its window)."""
    return cycle_csv(np.array([0.0, 3600.0, 7200.0]), np.array([0.0, 20.0, 0.0]))


#: A valid TOML topology (the two-speed EV of ``examples/topologies``, trimmed).
TWO_SPEED_TOML = """\
description = "fuzz: two-speed BEV"

[blocks.mot]
kind = "mover"
role = "motor"
J = 0.07
b = 0.001

[blocks.tr]
kind = "transmission"
ratios = [1.95, 1.0]
gear = 1
J = 0.02
b = 0.001

[blocks.fd]
kind = "gear"
ratio = 8.0
J = 0.05

[blocks.wh]
kind = "wheel"
J = 1.2
radius = 0.33
mass = 2200

[[connect]]
from = "mot"
to = "tr"

[[connect]]
from = "tr"
to = "fd"

[[connect]]
from = "fd"
to = "wh"
"""


def toml_with(top: str = "", replace: tuple[tuple[str, str], ...] = ()) -> str:
    """:data:`TWO_SPEED_TOML` with extra top-level lines and ``(old, new)`` text replacements."""
    text = TWO_SPEED_TOML
    for old, new in replace:
        assert old in text, old
        text = text.replace(old, new, 1)
    return top + text
