"""Drive cycles: the Cycle type, bundled EPA schedules, CSV files, composition, EPA trace tolerance.

Names are resolved on first use from the modules below (:mod:`drivelines._exports`).
``drivelines.cycles.cycles`` re-exports the same names under the module's old path.
"""

from typing import TYPE_CHECKING

from drivelines._exports import lazy_exports

_MODULES = ("cycle", "library", "compose", "tolerance", "files", "bundled")
__getattr__, __dir__ = lazy_exports(__name__, _MODULES)

if TYPE_CHECKING:
    from drivelines.cycles.bundled import *  # noqa: F403
    from drivelines.cycles.compose import *  # noqa: F403
    from drivelines.cycles.cycle import *  # noqa: F403
    from drivelines.cycles.files import *  # noqa: F403
    from drivelines.cycles.library import *  # noqa: F403
    from drivelines.cycles.tolerance import *  # noqa: F403
