"""Atomic file output shared by the CLIs, simulations, plots and tuning checkpoints.

A regular file is written to a temporary sibling and renamed over the target, so a reader
never sees a half-written file and a failure leaves nothing behind. What is not a regular
file is written in place, never replaced: ``-`` and any path that is the process's standard
output (``/dev/stdout``) go to :data:`sys.stdout`, a device or FIFO is opened for writing; a
symbolic link stays and its target is written. Every ``OSError`` (full disk, I/O error,
permission) becomes one :class:`InputFileError` naming the file.

:mod:`drivelines.outputs` builds the CLI output plan (all outputs or none) on top: while a
plan is active, :func:`write_atomic` hands the plan's outputs to it (:data:`STAGING`).
"""

from __future__ import annotations

import contextvars
import io
import os
import stat
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from drivelines.errors import InputFileError

Writer = Callable[[IO[Any]], object]

#: The active output plan's hook ``(path, writer, binary) -> Path | None`` (None: not one of
#: its outputs, written here as usual).
STAGING: contextvars.ContextVar[Callable[[Any, Writer, bool], Path | None] | None] = (
    contextvars.ContextVar("drivelines_output_staging", default=None)
)


def os_error(target: Any, exc: OSError) -> InputFileError:
    """The one-line error of a failed write of ``target``."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    return InputFileError(f"output '{target}': cannot write ({reason})")


def standard_stream(path: Any) -> IO[Any] | None:
    """:data:`sys.stdout` when ``path`` is ``-`` or the file of the process's standard output
    (``/dev/stdout``, ``/proc/self/fd/1``), :data:`sys.stderr` likewise; else None."""
    if str(path) == "-":
        return sys.stdout
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return None
    for fd, stream in ((1, sys.stdout), (2, sys.stderr)):
        try:
            other = os.fstat(fd)
        except OSError:
            continue
        if (st.st_dev, st.st_ino) == (other.st_dev, other.st_ino) and not stat.S_ISREG(st.st_mode):
            return stream
        if str(path) in (f"/dev/{'stdout' if fd == 1 else 'stderr'}", f"/dev/fd/{fd}"):
            return stream
    return None


def is_special(path: Any) -> bool:
    """True when ``path`` exists and is neither a regular file nor a directory (a device, a
    FIFO, a socket, or the standard output): it is written in place."""
    if standard_stream(path) is not None:
        return True
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        return False
    return not (stat.S_ISREG(mode) or stat.S_ISDIR(mode))


def write_stream(path: Any, data: bytes | str) -> None:
    """Write ``data`` in place to a standard stream, device or FIFO (no create, no truncate)."""
    stream = standard_stream(path)
    try:
        if stream is not None:
            if isinstance(data, bytes):
                stream.flush()
                buf = getattr(stream, "buffer", None)
                if buf is None:
                    stream.write(data.decode("utf-8", "replace"))
                else:
                    buf.write(data)
                    buf.flush()
            else:
                stream.write(data)
            stream.flush()
            return
        fd = os.open(path, os.O_WRONLY | getattr(os, "O_NOCTTY", 0))
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode("utf-8") if isinstance(data, str) else data)
            fh.flush()
    except OSError as exc:
        raise os_error(path, exc) from None


def render(writer: Writer, binary: bool) -> bytes | str:
    """What ``writer`` writes, in memory."""
    buf: io.BytesIO | io.StringIO = io.BytesIO() if binary else io.StringIO(newline="")
    writer(buf)
    return buf.getvalue()


def real_target(path: Any) -> Path:
    """Where a write of ``path`` lands: a symbolic link's final target (the link stays)."""
    target = Path(path)
    return Path(os.path.realpath(target)) if target.is_symlink() else target


def _mode_of(target: Path) -> int:
    try:
        return target.stat().st_mode & 0o777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def write_temporary(target: Path, writer: Writer, binary: bool) -> str:
    """``writer``'s output in a flushed temporary sibling of ``target`` (same mode as the file
    it will replace); returns its path. Nothing is left behind on failure."""
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise InputFileError(f"output '{target}': directory '{folder}' does not exist")
    mode = _mode_of(target)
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
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise os_error(target, exc) from None
        raise
    return tmp


def write_atomic(path: str | os.PathLike, writer: Writer, *, binary: bool = False) -> Path:
    """Write a file atomically: ``writer(fh)`` fills a temporary file that is then renamed.

    The new file keeps the mode of the file it replaces (or the umask default) and is flushed
    to disk before the rename. Nothing is left behind if ``writer`` fails. ``-``, the standard
    output, devices and FIFOs are written in place; a symbolic link's target is replaced, the
    link stays.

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
        The target directory does not exist or is not writable, the target is a directory,
        or writing failed (full disk, I/O error): one line naming the file.
    """
    hook = STAGING.get()
    if hook is not None:
        staged = hook(path, writer, binary)
        if staged is not None:
            return staged
    if is_special(path):
        write_stream(path, render(writer, binary))
        return Path(path)
    target = real_target(path)
    if target.is_dir():
        raise InputFileError(f"output '{path}': is a directory")
    tmp = write_temporary(target, writer, binary)
    try:
        os.replace(tmp, target)
    except OSError as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise os_error(path, exc) from None
    return Path(path)
