"""Driveline models: the block DSL, topologies and TOML files, the compiler, the symbolic
model and its analyses (the only package that imports SymPy).

Names are resolved on first use from the modules below (:mod:`drivelines._exports`).
"""

from typing import TYPE_CHECKING

from drivelines._exports import lazy_exports

_MODULES = (
    "blocks",
    "topology",
    "topology_mapping",
    "toml_file",
    "kinematics",
    "compiler",
    "driveline_model",
    "analysis",
    "analysis_exact",
    "verdict",
)
__getattr__, __dir__ = lazy_exports(__name__, _MODULES)

if TYPE_CHECKING:
    from drivelines.model.analysis import *  # noqa: F403
    from drivelines.model.analysis_exact import *  # noqa: F403
    from drivelines.model.blocks import *  # noqa: F403
    from drivelines.model.compiler import *  # noqa: F403
    from drivelines.model.driveline_model import *  # noqa: F403
    from drivelines.model.kinematics import *  # noqa: F403
    from drivelines.model.toml_file import *  # noqa: F403
    from drivelines.model.topology import *  # noqa: F403
    from drivelines.model.topology_mapping import *  # noqa: F403
    from drivelines.model.verdict import *  # noqa: F403
