"""The output plan of a CLI command: every output path checked before any work, then all
outputs written or none.

:class:`OutputPlan` is filled with each output flag and path first (:meth:`OutputPlan.add`
refuses, with one line naming the flag: a missing or unwritable directory, a directory, an
input file of the command, a path given to two outputs, an unsupported suffix). While the plan
is active (``with plan:``), :func:`drivelines.fileio.write_atomic` renders the plan's outputs
into temporary files (standard output, devices and FIFOs into memory); when the block ends
without error they are written out (streams first, then every file renamed into place); on
any error every temporary file is removed, so nothing is half-written. ``-`` is the standard
output; while an output goes there the command's report goes to standard error.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from drivelines.errors import InputFileError, ParameterError
from drivelines.fileio import (
    STAGING,
    Writer,
    is_special,
    os_error,
    real_target,
    render,
    standard_stream,
    write_stream,
    write_temporary,
)

#: Picture formats matplotlib writes without extra packages, by suffix.
PICTURE_SUFFIXES = (".png", ".pdf", ".svg")


def picture_format(path: Any, default: str = "png") -> str:
    """The matplotlib format named by the suffix of ``path`` (``default`` for ``-``/devices)."""
    suffix = Path(str(path)).suffix.lower()
    return suffix[1:] if suffix in PICTURE_SUFFIXES else default


@dataclass
class _Output:
    flag: str
    path: str
    key: str  # what identifies the destination: a real path or "<stdout>"
    stream: bool  # written in place (stdout, device, FIFO)
    staged: bool  # written through the plan (else only checked, e.g. a checkpoint)
    pending: list = field(default_factory=list)  # temporary file or rendered data


def _identity(path: Path) -> tuple[int, int] | None:
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return None
    return st.st_dev, st.st_ino


def command_inputs(vehicle: str | None, cycles: Iterable[str], cycle_dir: Any = None) -> list[Path]:
    """The files a command with these vehicle and cycle arguments may read."""
    out = vehicle_inputs(vehicle)
    for c in cycles:
        out += cycle_inputs(c, cycle_dir)
    return out


def cycle_inputs(name: str | None, cycle_dir: Any = None) -> list[Path]:
    """The files a cycle argument may read: the path itself, ``<cycle_dir>/<name>.csv`` and the
    bundled file of that name."""
    if not name:
        return []
    out = [Path(name)]
    if cycle_dir:
        out.append(Path(cycle_dir) / f"{name}.csv")
    out.append(Path(__file__).parent / "data" / "cycles" / f"{str(name).lower()}.csv")
    return out


def vehicle_inputs(name: str | None) -> list[Path]:
    """The file a vehicle argument reads: the path itself or the bundled vehicle file."""
    if not name:
        return []
    out = [Path(name)]
    try:
        from drivelines.vehicle.vehicle import VEHICLES

        spec = VEHICLES.get(str(name).lower())
        if spec is not None:
            out.append(Path(spec.path))
    except Exception:  # noqa: BLE001 - no bundled vehicles: the path alone
        pass
    return out


class OutputPlan:
    """The outputs of one command (module doc).

    Parameters
    ----------
    inputs : iterable of path-like
        Files the command reads (those that exist are protected from being overwritten).
    """

    def __init__(self, inputs: Iterable[Any] = ()):
        self.inputs = {}
        for p in inputs:
            ident = _identity(Path(p)) if p is not None else None
            if ident is not None and Path(p).is_file():
                self.inputs[ident] = str(p)
        self.outputs: list[_Output] = []
        self._token: Any = None

    @property
    def uses_stdout(self) -> bool:
        """True when an output goes to the standard output."""
        return any(o.key == "<stdout>" for o in self.outputs)

    # ---- checks -----------------------------------------------------------------------------
    def add(
        self,
        flag: str,
        path: Any,
        suffixes: Iterable[str] | None = None,
        *,
        staged: bool = True,
    ) -> str | None:
        """Check one output (``None``: not requested) and add it to the plan; returns the path.

        ``suffixes``: the accepted suffixes (lower case, with the dot), else any. ``staged``
        False: only checked (a file the command writes itself, e.g. a checkpoint).

        Raises
        ------
        InputFileError
            Empty path, missing or unwritable directory, a directory, an input file, a path
            already given to another output, or a suffix not in ``suffixes``.
        """
        if path is None:
            return None
        text = os.fspath(path)
        if not str(text).strip():
            raise InputFileError(f"{flag}: empty output path")
        stream = is_special(text)
        if suffixes is not None and not (stream and staged):
            allowed = tuple(suffixes)
            suffix = Path(text).suffix.lower()
            if suffix not in allowed:
                raise ParameterError(
                    f"{flag} '{text}': unsupported file type '{suffix or '(no suffix)'}' "
                    f"(use {', '.join(allowed)})"
                )
        if stream and not staged:
            raise InputFileError(f"{flag} '{text}': must be a regular file, not a stream or device")
        if standard_stream(text) is sys.stdout:
            key = "<stdout>"
        elif stream:
            key = os.path.realpath(text)
        else:
            key = self._check_file(flag, text)
        for o in self.outputs:
            if o.key == key:
                raise InputFileError(f"{flag} '{text}': the same file as {o.flag} '{o.path}'")
        self.outputs.append(_Output(flag, text, key, stream, staged))
        return text

    def _check_file(self, flag: str, text: str) -> str:
        target = real_target(text)
        if target.is_dir():
            raise InputFileError(f"{flag} '{text}': is a directory")
        ident = _identity(target)
        if ident is not None and ident in self.inputs:
            raise InputFileError(
                f"{flag} '{text}': is the input file '{self.inputs[ident]}' (it would be "
                "overwritten); write elsewhere"
            )
        folder = target.parent if str(target.parent) else Path(".")
        if not folder.is_dir():
            raise InputFileError(f"{flag} '{text}': directory '{folder}' does not exist")
        if ident is not None and not os.access(target, os.W_OK):
            raise InputFileError(f"{flag} '{text}': the file is not writable")
        try:  # the one reliable test that a file can be created there
            fd, probe = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".probe", dir=folder)
            os.close(fd)
            os.unlink(probe)
        except OSError as exc:
            raise InputFileError(
                f"{flag} '{text}': cannot write in '{folder}' ({exc.strerror})"
            ) from None
        return os.path.realpath(target)

    # ---- writing ----------------------------------------------------------------------------
    def _find(self, path: Any) -> _Output | None:
        text = os.fspath(path)
        if standard_stream(text) is sys.stdout:
            key = "<stdout>"
        elif is_special(text):
            key = os.path.realpath(text)
        else:
            key = os.path.realpath(real_target(text))
        for o in self.outputs:
            if o.staged and o.key == key:
                return o
        return None

    def _stage(self, path: Any, writer: Writer, binary: bool) -> Path | None:
        out = self._find(path)
        if out is None:
            return None
        if out.stream:
            out.pending.append(render(writer, binary))
        else:
            tmp = write_temporary(real_target(out.path), writer, binary)
            for old in out.pending:  # written twice: the last one counts
                _remove(old)
            out.pending = [tmp]
        return Path(out.path)

    def __enter__(self) -> OutputPlan:
        self._token = STAGING.set(self._stage)
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        STAGING.reset(self._token)
        if exc_type is not None:
            self.discard()
            return
        self.commit()

    def commit(self) -> None:
        """Write what was rendered: streams first (they cannot be taken back), then rename
        every temporary file into place; on a failure remove what is left."""
        try:
            for o in self.outputs:
                if o.stream:
                    for data in o.pending:
                        write_stream(o.path, data)
                    o.pending = []
            for o in self.outputs:
                if not o.stream and o.pending:
                    target = real_target(o.path)
                    try:
                        os.replace(o.pending[0], target)
                    except OSError as exc:
                        raise os_error(o.path, exc) from None
                    o.pending = []
        finally:
            self.discard()

    def discard(self) -> None:
        """Remove every temporary file not yet renamed."""
        for o in self.outputs:
            if not o.stream:
                for tmp in o.pending:
                    _remove(tmp)
            o.pending = []

    @contextlib.contextmanager
    def report(self) -> Iterator[IO[Any]]:
        """Where the command prints its report: standard error while an output is the
        standard output, else standard output (``print`` is redirected there)."""
        if not self.uses_stdout:
            yield sys.stdout
            return
        with contextlib.redirect_stdout(sys.stderr):
            yield sys.stderr


def _remove(tmp: Any) -> None:
    if isinstance(tmp, str):
        try:
            os.unlink(tmp)
        except OSError:
            pass


__all__ = [
    "OutputPlan",
    "PICTURE_SUFFIXES",
    "picture_format",
    "command_inputs",
    "cycle_inputs",
    "vehicle_inputs",
]
