"""Hypothesis settings of the fuzz suite (kept in tests/fuzz, not in tests/conftest.py, so that
the other hypothesis tests of the project keep theirs; ``conftest.py`` registers them as the
profiles ``fuzz-default`` and ``fuzz-long`` without loading either).

* default (``make test``): a few examples per test, derandomized (the same examples every run,
  so CI is reproducible), no shrinking, no example database; the whole of ``tests/fuzz`` takes
  well under a minute;
* long: the ``@pytest.mark.slow`` twins of the fuzz tests (``pytest -m slow tests/fuzz``), or
  every fuzz test with ``FUZZ_PROFILE=long``: ``FUZZ_EXAMPLES`` examples each (default 300),
  random (``FUZZ_SEED`` to repeat one), with shrinking.
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, Phase, settings

_COMMON = dict(
    deadline=None,
    database=None,
    suppress_health_check=[
        HealthCheck.function_scoped_fixture,  # capsys is re-read per example (run_cli)
        HealthCheck.too_slow,
        HealthCheck.filter_too_much,
        HealthCheck.data_too_large,
    ],
)
DEFAULT = settings(
    max_examples=int(os.environ.get("FUZZ_DEFAULT_EXAMPLES", "10")),
    derandomize=True,
    phases=[Phase.explicit, Phase.generate],
    print_blob=False,
    **_COMMON,
)
LONG = settings(
    max_examples=int(os.environ.get("FUZZ_EXAMPLES", "300")),
    derandomize=False,
    phases=[Phase.explicit, Phase.generate, Phase.shrink],
    print_blob=True,
    **_COMMON,
)
LONG_PROFILE = os.environ.get("FUZZ_PROFILE") == "long"
