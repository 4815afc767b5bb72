"""The issue-11 contract of both command lines, as one reusable checker.

Every command run with any arguments ends in exactly one of two ways:

* **exit 0**: the printed JSON (``--json``) holds only finite numbers (no ``NaN``/``Infinity``,
  no ``null`` under a key that names a number, :data:`NUMERIC_KEY`, unless :data:`NULLABLE` or
  explained by a non-empty ``*note*`` key of the same object),
  the text output has no ``nan`` or ``inf`` word, a written ``--csv`` holds finite numbers,
  and an ``ems run`` of a causal strategy (``recms``, ``ecms``, ``rule``) keeps the SOC
  inside ``[soc_min, soc_ceiling]`` (JSON ``soc_min_reached``/``soc_max_reached``/
  ``window_violations``, the CSV's ``soc`` column);
* **exit 2**: exactly one non-empty line on stderr (argparse's usage errors count: the CLIs'
  ``OneLineParser`` prints them as one ``prog: error: ...`` line without the usage line), no
  ``Traceback``, and no file created, changed or removed in the working directory or at an
  output path.

Anything else (an uncaught exception, another exit code, a timeout, a ``MemoryError`` under the
address-space cap) is a failure. :func:`run_contract` runs a CLI ``main`` in-process through
:func:`_shared.run_cli` in a temporary working directory and returns the list of broken
clauses (empty: the contract holds); :func:`assert_contract` raises with all of them.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import resource
import signal
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from _shared import run_cli

#: Causal strategies: their SOC must stay inside the window (the DP may report infeasible).
CAUSAL = ("recms", "ecms", "rule")
#: JSON keys whose ``null`` means "not reached / not applicable", not a lost number.
NULLABLE = frozenset(
    {
        "t_0_48_s",
        "t_0_96_s",
        "t_0_100_s",
        "t_60_100_s",
        "t_80_120_s",
        "reduction",
        "trace_note",
        "default",
        "kept_from",
        "checkpoint",
        "vs_dp",
        "fallback_rule",
        "soc_value_g_per_pct",
    }
)
#: Per-example wall-clock limit [s] and address-space cap [bytes] (a runaway allocation then
#: raises MemoryError, a failure, instead of taking the machine down).
TIMEOUT_S = float(os.environ.get("FUZZ_TIMEOUT_S", "60"))
MEMORY_CAP = int(float(os.environ.get("FUZZ_MEMORY_GB", "8")) * 2**30)
#: JSON keys that hold numbers (by their unit suffix or name): ``null`` there is a lost number.
NUMERIC_KEY = re.compile(
    r"(^|_)(s|w|wh|kwh|g|kg|mi|km|pct|kph|mph|mps|rpm|nm|j|ah|v|ratio|mpg|mpge|miles|soc|"
    r"starts|violations|steps|fuel|distance|range|energy|power|fraction)$|^(soc|wh_per|mpg|fuel|"
    r"range|[ABCDH])($|_)"
)
SOC_TOL = 1e-9
_BAD_WORD = re.compile(r"(?<![A-Za-z_])(nan|-?inf(inity)?)(?![A-Za-z_])", re.IGNORECASE)


class FuzzTimeout(BaseException):
    """Raised by the alarm inside a run that takes longer than :data:`TIMEOUT_S`."""


@dataclass
class Outcome:
    """What one run did."""

    argv: list[str]
    code: object = None
    out: str = ""
    err: str = ""
    seconds: float = 0.0
    crash: str | None = None
    changed: list[str] = field(default_factory=list)

    def describe(self) -> str:
        """A short account for an assertion message."""
        err = self.err.strip().splitlines()
        return (
            f"argv={self.argv!r} exit={self.code!r} ({self.seconds:.2f} s) "
            f"stderr={err[-3:]!r} crash={self.crash!r} files={self.changed[:5]!r}"
        )


@contextlib.contextmanager
def _limits(timeout_s: float, memory: int):
    """Alarm after ``timeout_s`` and cap the address space (soft limit, restored after)."""

    def on_alarm(signum, frame):
        raise FuzzTimeout(f"took longer than {timeout_s:g} s")

    old_handler = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, timeout_s)
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    cap = memory if hard == resource.RLIM_INFINITY else min(memory, hard)
    resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old_handler)
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def snapshot(paths) -> dict[str, tuple]:
    """``{path: (kind, size, mtime_ns, link target)}`` of every file under ``paths``."""
    seen: dict[str, tuple] = {}
    for root in paths:
        root = Path(root)
        items = [root] if not root.is_dir() or root.is_symlink() else [root, *root.rglob("*")]
        for p in items:
            try:
                st = p.lstat()
            except OSError:
                continue
            link = os.readlink(p) if p.is_symlink() else None
            if p.is_dir() and link is None:  # a directory's mtime moves with any temp file
                seen[str(p)] = (st.st_mode >> 12,)
            else:
                seen[str(p)] = (st.st_mode >> 12, st.st_size, st.st_mtime_ns, link)
    return seen


def run(capsys, main, argv, cwd, watch=(), timeout_s=TIMEOUT_S, memory=MEMORY_CAP) -> Outcome:
    """Run ``main(argv)`` in-process in ``cwd`` (through :func:`_shared.run_cli`)."""
    argv = [str(a) for a in argv]
    outcome = Outcome(argv)
    watched = [Path(cwd), *map(Path, watch)]
    before = snapshot(watched)
    old = os.getcwd()
    capsys.readouterr()
    t0 = time.perf_counter()
    try:
        os.chdir(cwd)
        with _limits(timeout_s, memory):
            outcome.code, outcome.out, outcome.err = run_cli(capsys, *argv, main=main)
    except (Exception, FuzzTimeout, KeyboardInterrupt) as exc:  # noqa: BLE001 - the finding
        frames = traceback.extract_tb(exc.__traceback__)
        where = f" at {Path(frames[-1].filename).name}:{frames[-1].lineno}" if frames else ""
        outcome.crash = f"{type(exc).__name__}: {str(exc)[:300]}{where}"
        outcome.out, outcome.err = capsys.readouterr()
    finally:
        os.chdir(old)
        outcome.seconds = time.perf_counter() - t0
    if outcome.crash and outcome.seconds >= 0.99 * timeout_s:  # the alarm, maybe mangled by numba
        outcome.crash = f"FuzzTimeout: took longer than {timeout_s:g} s ({outcome.crash})"
    after = snapshot(watched)
    outcome.changed = sorted(
        k for k in before.keys() | after.keys() if before.get(k) != after.get(k)
    )
    return outcome


# -- the two answers ----------------------------------------------------------------------------
def _nullable(key) -> bool:
    """``null`` is the answer "never" for the time of an event (``derate_first_s``)."""
    return key in NULLABLE or bool(re.search(r"^t_|first|worst|last", str(key)))


def _walk(value, key, problems, path="$", explained=False):
    if isinstance(value, dict):
        # a null next to a non-empty ``*note*`` key is explained ("not applicable"), not lost
        noted = any("note" in str(k) and v for k, v in value.items())
        for k, v in value.items():
            _walk(v, k, problems, f"{path}.{k}", noted)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _walk(v, key, problems, f"{path}[{i}]")
    elif isinstance(value, float) and not math.isfinite(value):
        problems.append(f"JSON {path} = {value}")
    elif value is None and not (explained or _nullable(key)) and NUMERIC_KEY.search(str(key)):
        problems.append(f"JSON {path} = null")


def _json_problems(out: str) -> tuple[list[str], object]:
    try:
        data = json.loads(out, parse_constant=lambda c: float(c))
    except ValueError as exc:
        return [f"--json output is not JSON ({exc})"], None
    problems: list[str] = []
    _walk(data, None, problems)
    return problems, data


def _csv_problems(path: Path, window) -> list[str]:
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        return [f"--csv {path}: not readable after exit 0 ({exc})"]
    if not lines:
        return [f"--csv {path}: empty after exit 0"]
    header = lines[0].split(",")
    problems = []
    soc_col = header.index("soc") if "soc" in header else None
    for n, line in enumerate(lines[1:], 2):
        cells = line.split(",")
        for name, cell in zip(header, cells, strict=False):
            try:
                x = float(cell)
            except ValueError:
                continue
            if not math.isfinite(x):
                problems.append(f"--csv line {n}: {name} = {cell}")
                return problems
        if soc_col is not None and window is not None and soc_col < len(cells):
            soc = float(cells[soc_col])
            if not window[0] - SOC_TOL <= soc <= window[1] + SOC_TOL:
                problems.append(
                    f"--csv line {n}: soc {soc:g} outside [{window[0]:g}, {window[1]:g}]"
                )
                return problems
    return problems


def soc_window(vehicle: str, params: dict) -> tuple[float, float] | None:
    """``(soc_min, soc_ceiling)`` of a vehicle with an APU and its overrides (None: no APU)."""
    from drivelines.vehicle import get_vehicle

    try:
        v = get_vehicle(vehicle, params)
    except Exception:  # noqa: BLE001 - the run was accepted; the window is then unknowable
        return None
    if getattr(v, "apu", None) is None:
        return None
    p, bat = v.parameters, v.battery
    low = float(p["soc_cs_min"]) if "soc_cs_min" in p else float(bat.soc_min)
    return low, max(float(bat.full_soc), float(bat.soc_max))


def _option(argv, flag):
    """Every value given to ``flag`` in ``argv`` (``--flag V`` and ``--flag=V``)."""
    values = []
    for i, a in enumerate(argv):
        if a == flag and i + 1 < len(argv):
            values.append(argv[i + 1])
        elif a.startswith(flag + "="):
            values.append(a[len(flag) + 1 :])
    return values


def _causal_window(argv):
    """The SOC window to hold for an ``ems run`` of a causal strategy, else None."""
    if not argv or argv[0] != "run" or len(argv) < 2:
        return None
    strategy = (_option(argv, "--strategy") or ["recms"])[-1]
    if strategy not in CAUSAL:
        return None
    params = {}
    for item in _option(argv, "--param"):
        name, _, value = item.partition("=")
        params[name.strip()] = value.strip()
    return soc_window(argv[1], params)


def problems(outcome: Outcome, cwd) -> list[str]:
    """The broken clauses of the contract (empty: it holds)."""
    if outcome.crash:
        return [f"crash: {outcome.crash}"]
    err_lines = [ln for ln in outcome.err.splitlines() if ln.strip()]
    if "Traceback" in outcome.err or "Traceback" in outcome.out:
        return ["a traceback was printed"]
    if outcome.code == 2:
        found = []
        if len(err_lines) != 1:
            found.append(f"exit 2 with {len(err_lines)} stderr lines (want 1): {err_lines[:4]!r}")
        if outcome.changed:
            found.append(f"exit 2 but files changed: {outcome.changed[:5]!r}")
        return found
    if outcome.code not in (0, None):
        return [f"exit code {outcome.code!r} (want 0 or 2); stderr {err_lines[-2:]!r}"]
    return _success_problems(outcome, Path(cwd))


def _success_problems(outcome: Outcome, cwd: Path) -> list[str]:
    argv = outcome.argv
    found: list[str] = []
    data = None
    dash = "-" in _option(argv, "--csv") + _option(argv, "--plot")
    if "--json" in argv and "--help" not in argv and "-h" not in argv:
        # with '-' the data take standard output and the report moves to standard error
        bad, data = _json_problems(outcome.err if dash else outcome.out)
        found += bad
    elif not dash and _BAD_WORD.search(outcome.out):
        found.append(f"text output has {_BAD_WORD.search(outcome.out).group(0)!r}")
    window = _causal_window(argv)
    if window is not None and isinstance(data, dict) and "soc_min_reached" in data:
        lo, hi = data.get("soc_min_reached"), data.get("soc_max_reached")
        if isinstance(lo, float) and lo < window[0] - SOC_TOL:
            found.append(f"SOC {lo:g} below soc_min {window[0]:g} with exit 0")
        if isinstance(hi, float) and hi > window[1] + SOC_TOL:
            found.append(f"SOC {hi:g} above the ceiling {window[1]:g} with exit 0")
        if data.get("window_violations"):
            found.append(f"{data['window_violations']} window violations with exit 0")
    for path in _option(argv, "--csv"):
        target = cwd / path
        if path != "-" and target.is_file():
            found += _csv_problems(target, window)
    return found


def run_contract(capsys, main, argv, cwd, watch=(), **limits) -> tuple[Outcome, list[str]]:
    """Run and check: ``(outcome, broken clauses)``."""
    outcome = run(capsys, main, argv, cwd, watch, **limits)
    return outcome, problems(outcome, cwd)


def assert_contract(capsys, main, argv, cwd, watch=(), **limits) -> Outcome:
    """Run and raise ``AssertionError`` naming every broken clause."""
    outcome, found = run_contract(capsys, main, argv, cwd, watch, **limits)
    assert not found, f"{'; '.join(found)}\n  {outcome.describe()}"
    return outcome
