"""Unit conversions and physical constants, defined once (SI inside; these convert at the edges).

Every module that reads or prints a non-SI quantity (mph, mi, lbf, rpm, Wh, gallons) takes its
factor from here. Values are exact by definition unless a source is given.
"""

from __future__ import annotations

import math

__all__ = [
    "G_STANDARD",
    "J_PER_KWH",
    "J_PER_WH",
    "LBF_TO_N",
    "LITRES_PER_GALLON",
    "M_PER_MI",
    "MPS_PER_KPH",
    "MPS_PER_MPH",
    "RADPS_TO_RPM",
    "RPM_TO_RADPS",
    "WH_PER_GALLON",
]

#: Standard gravity [m/s²] (CGPM 1901, exact).
G_STANDARD = 9.80665
#: International mile [m] (exact).
M_PER_MI = 1609.344
#: 1 mph in m/s (exact: 1609.344 / 3600).
MPS_PER_MPH = 0.44704
#: 1 km/h in m/s.
MPS_PER_KPH = 1.0 / 3.6
#: Pound-force [N] (exact: 0.45359237 kg x g_n).
LBF_TO_N = 4.4482216152605
#: rpm -> rad/s and back.
RPM_TO_RADPS = 2.0 * math.pi / 60.0
RADPS_TO_RPM = 60.0 / (2.0 * math.pi)
#: Joules per watt-hour and per kilowatt-hour.
J_PER_WH = 3600.0
J_PER_KWH = 3.6e6
#: US liquid gallon [L] (exact).
LITRES_PER_GALLON = 3.785411784
#: EPA's energy content of a gallon of gasoline for MPGe [Wh] (EPA/DOE fuel economy label rule,
#: 40 CFR 600; 33.705 kWh per gallon).
WH_PER_GALLON = 33705.0
