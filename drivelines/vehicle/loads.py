"""Standard loads on top of a vehicle's curb mass, kg (a dependency-free module: the CLI help
and the simulation settings read them without importing the vehicle machinery)."""

from __future__ import annotations

__all__ = ["DRIVER_KG", "EPA_TEST_LOAD_KG"]

#: 300 lb in kg (EPA test load on top of the curb weight, 40 CFR 86.129-00); the bundled
#: vehicle files' ``load_kg``.
EPA_TEST_LOAD_KG = 300 * 0.45359237
#: One driver, kg (ISO 2416 / EU "mass in running order" convention): the performance test load.
DRIVER_KG = 75.0
