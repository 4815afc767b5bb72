"""Where the tests find the workspace's shared drive cycles (SC03 is not bundled).

``$DRIVELINES_SHARED_CYCLES`` when set (``.ci/run`` sets it), else ``<repo>/../shared/data/cycles``.
"""

from __future__ import annotations

import os
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED_CYCLES = Path(os.environ.get("DRIVELINES_SHARED_CYCLES")
                     or REPO.parent / "shared" / "data" / "cycles")
HAVE_SC03 = (SHARED_CYCLES / "sc03.csv").is_file()
