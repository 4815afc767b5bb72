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
in ``docs/reference.md`` (``python -m drivelines.reference``).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from drivelines.errors import InputFileError, TopologyError
from drivelines.topology import Topology, topology_from_mapping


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
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputFileError(f"topology file '{path}': not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(f"topology file '{path}': cannot be read ({exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputFileError(f"topology file '{path}': malformed TOML: {exc}") from None
    try:
        return topology_from_mapping(data, name=path.stem)
    except TopologyError as exc:
        raise TopologyError([f"{path.name}: {p}" for p in exc.problems]) from None
