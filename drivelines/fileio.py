"""Atomic file output shared by the CLIs, simulations, plots and tuning checkpoints.

A file is written to a temporary sibling and renamed over the target, so a reader never sees
a half-written file and a failure leaves nothing behind.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from drivelines.errors import InputFileError


def write_atomic(
    path: str | os.PathLike, writer: Callable[[IO[Any]], object], *, binary: bool = False
) -> Path:
    """Write a file atomically: ``writer(fh)`` fills a temporary file that is then renamed.

    The new file keeps the mode of the file it replaces (or the umask default) and is flushed
    to disk before the rename. Nothing is left behind if ``writer`` fails.

    Parameters
    ----------
    path : str or path-like
        Target file.
    writer : callable
        Called with an open file object (text, UTF-8, or binary when ``binary``).
    binary : bool
        Open the temporary file in binary mode.

    Returns
    -------
    Path
        The target.

    Raises
    ------
    InputFileError
        The target directory does not exist or is not writable.
    """
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise InputFileError(f"output '{target}': directory '{folder}' does not exist")
    try:
        mode = target.stat().st_mode & 0o777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        mode = 0o666 & ~umask
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise InputFileError(
            f"output '{target}': cannot write in '{folder}' ({exc.strerror})"
        ) from None
    try:
        os.chmod(tmp, mode)  # mkstemp makes it 0600
        fh: IO[Any]
        if binary:
            fh = os.fdopen(fd, "wb")
        else:
            fh = os.fdopen(fd, "w", newline="", encoding="utf-8")
        with fh:
            writer(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return target
