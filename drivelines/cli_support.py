"""What the ``drivelines`` and ``ems`` commands share: one-line usage errors, ``NAME=VALUE``
options, and the mapping of every :class:`DrivelineError` to one stderr line and exit code 2."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from drivelines.errors import DrivelineError, ParameterError


class OneLineParser(argparse.ArgumentParser):
    """Argument parser whose usage errors are one line on stderr (exit code 2)."""

    def error(self, message):  # noqa: D102 - argparse API
        self.exit(2, f"{self.prog}: error: {message}\n")


def parse_pairs(items: Sequence[str], flag: str = "--param") -> dict[str, str]:
    """``["m=1500", "aux_w=300"]`` -> ``{"m": "1500", "aux_w": "300"}``; bad items raise."""
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise ParameterError(f"{flag} '{item}': expected NAME=VALUE")
        out[name.strip()] = value.strip()
    return out


def run_command(
    prog: str,
    build_parser: Callable[[], argparse.ArgumentParser],
    argv: Sequence[str] | None = None,
) -> int:
    """Parse ``argv`` and run the chosen sub-command's ``func``; 0 ok, 2 bad input."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except DrivelineError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        return 0
