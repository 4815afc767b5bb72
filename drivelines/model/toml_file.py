"""Read a topology from a TOML file (the same vocabulary as the Python DSL).

.. code-block:: toml

    [blocks.mot]
    kind = "mover"
    J = 0.2
    [blocks.fd]
    kind = "gear"
    ratio = 3.87
    [blocks.wh]
    kind = "wheel"
    radius = 0.297
    mass = 1300
    [[connect]]
    from = "mot"
    to = "fd"
    [[connect]]
    from = "fd"
    to = "wh"

Optional: ``name``, ``description``, ``prefer = ["tr"]`` (state preference),
``[reductions.<name>]`` with ``fast``, ``slow``, ``reaction`` (and ``parameter``, ``default``), and
named operating modes ``[modes.<name>]`` (``cl = "open"``, ``tr = 2``). The complete vocabulary is
in ``docs/reference.md`` (``python -m drivelines.model.reference``).
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from drivelines.errors import InputFileError, TopologyError
from drivelines.model.topology import Topology, topology_from_mapping


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """The parsed TOML of ``path``; a missing, unreadable or malformed file is one
    :class:`InputFileError` naming ``what`` (``"topology file"``, ``"vehicle file"``) and the path
    (with the line and column of a syntax error)."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputFileError(f"{what} '{path}': not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(f"{what} '{path}': cannot be read ({exc})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputFileError(f"{what} '{path}': malformed TOML: {exc}") from None


def load_topology(path: str | Path) -> Topology:
    """Load and validate a topology file.

    Parameters
    ----------
    path : str or Path
        A ``.toml`` file.

    Returns
    -------
    Topology

    Raises
    ------
    InputFileError
        The file is missing or is not valid TOML (with the line and column).
    TopologyError
        The topology is invalid; every problem is listed, prefixed with the file name.
    """
    path = Path(path)
    data = read_toml(path, "topology file")
    try:
        return topology_from_mapping(data, name=path.stem)
    except TopologyError as exc:
        raise TopologyError([f"{path.name}: {p}" for p in exc.problems]) from None


__all__ = [
    "read_toml",
    "load_topology",
]
