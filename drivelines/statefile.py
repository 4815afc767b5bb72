"""Data-only state files (checkpoints) and their locks.

A state file is an NPZ archive (numpy arrays only, read with ``allow_pickle=False``, so
loading it runs no code) with a ``meta`` entry: UTF-8 JSON holding the format name, the format
version, the toolkit version that wrote it and whatever the owner adds (settings, problem
fingerprint). :func:`load_state` refuses, with one line, a pickle, a file that is not such an
archive, a truncated one, another format, a newer or older format version and another
toolkit version. :class:`StateLock` keeps a second process off the same file.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from drivelines import __version__
from drivelines.errors import InputFileError, ParameterError
from drivelines.fileio import write_atomic

_ZIP_MAGIC = b"PK\x03\x04"


def save_state(path: Any, fmt: str, version: int, meta: dict, arrays: dict) -> None:
    """Write ``arrays`` and ``meta`` (JSON) atomically as the state file ``path``."""
    head = {"format": fmt, "version": int(version), "toolkit": __version__, **meta}
    text = json.dumps(head, allow_nan=False, sort_keys=True).encode()
    entries = {"meta": np.frombuffer(text, np.uint8), **arrays}
    for k, a in entries.items():
        if np.asarray(a).dtype == object:
            raise ParameterError(f"state file '{path}': entry '{k}' is not plain data")
    write_atomic(path, lambda fh: np.savez(fh, **entries), binary=True)


def load_state(path: Any, fmt: str, version: int, what: str) -> tuple[dict, dict]:
    """``(meta, arrays)`` of the state file ``path`` checked as format ``fmt``, ``version``.

    Raises
    ------
    InputFileError
        Not readable, a pickle, not an NPZ of this format, truncated, another version.
    """
    path = Path(path)
    label = f"{what} '{path}'"
    try:
        with path.open("rb") as fh:
            magic = fh.read(4)
    except OSError as exc:
        raise InputFileError(f"{label}: not readable ({exc.strerror})") from None
    if magic[:1] == b"\x80":
        raise InputFileError(
            f"{label}: is a pickle (the format of older versions, or a crafted file); it is "
            "not loaded because unpickling can run code; delete it to start afresh"
        )
    if magic != _ZIP_MAGIC:
        raise InputFileError(f"{label}: not a '{fmt}' file (not an NPZ archive)")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        meta = json.loads(bytes(arrays.pop("meta")).decode())
    except (
        OSError,
        ValueError,
        TypeError,
        KeyError,
        EOFError,
        RecursionError,
        zipfile.BadZipFile,
    ) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputFileError(f"{label}: damaged or truncated ({reason})") from None
    if not isinstance(meta, dict) or meta.get("format") != fmt:
        raise InputFileError(f"{label}: not a '{fmt}' file")
    got = meta.get("version")
    if got != version:
        age = "newer" if isinstance(got, int) and got > version else "other"
        raise InputFileError(
            f"{label}: written in {age} format version {got!r}, this toolkit reads "
            f"version {version}; delete it to start afresh"
        )
    if meta.get("toolkit") != __version__:
        raise InputFileError(
            f"{label}: written by toolkit version {meta.get('toolkit')!r}, this is "
            f"{__version__}; its results need not match: delete it to start afresh"
        )
    return meta, arrays


class StateLock:
    """An exclusive lock on ``path``: ``path + '.lock'`` held with ``fcntl.flock``.

    The kernel drops the lock when its process dies, so the lock of a process killed with
    ``kill -9`` is simply taken over. The file holds the owner's PID, named in the error a
    second process gets.

    Raises
    ------
    ParameterError
        Another live process holds the lock (on ``__enter__``).
    """

    def __init__(self, path: Any, what: str):
        self.path = Path(str(path) + ".lock")
        self.what = what
        self.fd: int | None = None

    def __enter__(self) -> StateLock:
        import fcntl

        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise InputFileError(
                    f"{self.what} lock '{self.path}': cannot create ({exc.strerror})"
                ) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                owner = os.pread(fd, 200, 0).decode(errors="replace").strip() or "unknown"
                os.close(fd)
                raise ParameterError(
                    f"{self.what} '{str(self.path)[:-5]}' is in use by another run "
                    f"(process {owner}); wait for it to end or use another path"
                ) from None
            # the file may have been removed by its previous owner between open and flock
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self.fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self.fd is not None:
            try:
                os.unlink(self.path)  # while still held: a waiting opener re-checks the inode
            except OSError:
                pass
            os.close(self.fd)
            self.fd = None


__all__ = ["save_state", "load_state", "StateLock"]
