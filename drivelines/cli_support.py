"""What the ``drivelines`` and ``ems`` commands share: one-line usage errors, ``NAME=VALUE``
options, and the mapping of every :class:`DrivelineError` to one stderr line and exit code 2."""

from __future__ import annotations

import argparse
import difflib
import sys
from collections.abc import Callable, Sequence

from drivelines.errors import DrivelineError, ParameterError, suggest

#: Attribute of the parsed arguments: the options given on the command line (see
#: :func:`refuse_options`), ``dest -> '--flag'``.
GIVEN = "given_options"


class _Unset(list):
    """Marker of an option not given (a list, so that ``append`` options can extend it)."""


class _SubCommands(argparse._SubParsersAction):
    """Sub-parsers that know their siblings (for "--x is an option of 'ems cs'")."""

    def add_parser(self, name, **kwargs):  # noqa: D102 - argparse API
        parser = super().add_parser(name, **kwargs)
        parser._commands = self
        return parser


class OneLineParser(argparse.ArgumentParser):
    """Argument parser whose usage errors are one line on stderr, exit code 2.

    The usage line argparse prints first is left out (the line says what was wrong and what is
    valid; ``--help`` shows the usage). Every bad choice of every option and sub-command gets a
    close-match hint (:func:`~drivelines.errors.suggest`); an unknown option names the close
    option of the chosen sub-command, or the sub-command it belongs to.
    """

    _commands: argparse._SubParsersAction | None = None

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.register("action", "parsers", _SubCommands)

    def error(self, message):  # noqa: D102 - argparse API
        self.exit(2, f"{self.prog}: error: {self._with_commands(message)}\n")

    def _check_value(self, action, value):  # argparse API (private, the same since 3.2)
        if action.choices is not None and value not in action.choices:
            valid = [str(c) for c in action.choices]
            raise argparse.ArgumentError(
                action, f"invalid choice: {value!r} ({suggest(str(value), valid)})"
            )

    def parse_known_args(self, args=None, namespace=None):  # noqa: D102 - argparse API
        ns, extras = super().parse_known_args(args, namespace)
        if self._subcommands() is None:
            if extras:  # the innermost parser (the chosen sub-command) knows its options
                self.error(self._unrecognized(extras))
            setattr(ns, GIVEN, self._given(args))
        return ns, extras

    def _given(self, args) -> dict[str, str]:
        """The options on the command line, ``dest -> '--flag'``: parsed once more into a
        namespace that already holds a marker for every option, so no default is filled in."""
        options = [a for a in self._actions if a.option_strings and a.dest != "help"]
        probe = argparse.Namespace(**{a.dest: _Unset() for a in options})
        parsed, _ = super().parse_known_args(args, probe)
        return {
            a.dest: max(a.option_strings, key=len)
            for a in options
            if not isinstance(getattr(parsed, a.dest), _Unset) or getattr(parsed, a.dest)
        }

    def _subcommands(self) -> argparse._SubParsersAction | None:
        return next((a for a in self._actions if isinstance(a, argparse._SubParsersAction)), None)

    def _unrecognized(self, extras: list[str]) -> str:
        message = f"unrecognized arguments: {' '.join(extras)}"
        flag = next((x.split("=", 1)[0] for x in extras if x.startswith("--")), None)
        if flag is None:
            return message
        siblings = self._commands.choices.values() if self._commands is not None else ()
        elsewhere = sorted(
            {p.prog for p in siblings if p is not self and flag in p._option_string_actions}
        )
        if elsewhere:
            where = ", ".join(f"'{p}'" for p in elsewhere)
            return f"{message} ({flag} is an option of {where}, not of '{self.prog}')"
        own = {s[2:]: s for a in self._actions for s in a.option_strings if s.startswith("--")}
        close = difflib.get_close_matches(flag[2:], list(own), n=1, cutoff=0.6)
        if close:
            return f"{message} (did you mean '{own[close[0]]}'?)"
        return f"{message} (see '{self.prog} --help')"

    def _with_commands(self, message: str) -> str:
        """A missing sub-command: name the sub-commands."""
        sub = self._subcommands()
        required = "the following arguments are required: "
        if sub is not None and message.startswith(required) and sub.dest in message:
            return f"{message} (one of {', '.join(sub.choices)})"
        return message


def refuse_options(args: argparse.Namespace, dests: Sequence[str], reason: str) -> None:
    """Refuse an option that does not apply: a :class:`ParameterError` naming the first of
    ``dests`` given on the command line, ``"--soc-grid " + reason``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed by a :class:`OneLineParser` (which records the options given).
    dests : sequence of str
        Option destinations (``"soc_grid"`` for ``--soc-grid``) that do not apply here.
    reason : str
        Where they do apply, e.g. ``"applies to --strategy dp only"`` (or ``": ..."``).
    """
    given = getattr(args, GIVEN, {})
    for dest in dests:
        if dest in given:
            raise ParameterError(f"{given[dest]}{'' if reason.startswith(':') else ' '}{reason}")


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
