"""Registers the fuzz suite's hypothesis settings as named profiles (``fuzz-default``,
``fuzz-long``; see :mod:`profiles`). Registering loads neither: the fuzz tests apply their
settings themselves, the project's other hypothesis tests keep theirs."""

from __future__ import annotations

from hypothesis import settings
from profiles import DEFAULT, LONG

settings.register_profile("fuzz-default", DEFAULT)
settings.register_profile("fuzz-long", LONG)
