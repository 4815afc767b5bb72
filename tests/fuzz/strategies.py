"""Hypothesis strategies of the fuzz suite: command lines, ``--param``/``--set`` values, cycle
files and TOML topologies.

The command lines are generated from the CLIs' own argparse parsers (every sub-command, every
flag; a flag added later is fuzzed without touching this file): a flag's values come from its
``choices``, its ``type`` and, for the flags that name things, from the project's own lists
(vehicle parameters, strategy settings with their declared domains, templates, cycle files).
Expensive commands are kept short by construction: tuning gets a tiny population and one short
cycle, the cycles are tens of rows, the DP grid is small (see :func:`argv`).

An *example* is ``(argv, files)``: the arguments and the files (name -> text or bytes) to put in
the fresh working directory first.
"""

from __future__ import annotations

import argparse
import copy
import math
import tomllib
from functools import cache
from pathlib import Path

import inputs
from hypothesis import strategies as st

# -- values ---------------------------------------------------------------------------------------
#: Numbers (as text) that every numeric input must either accept or refuse in one line.
EXTREMES = (
    "0",
    "-1",
    "-0",
    "1e300",
    "-1e300",
    "1e-300",
    "nan",
    "inf",
    "-inf",
    "1e400",
    "abc",
    "",
    " ",
    "1,5",
    "0x10",
    "1_000",
    "true",
)
#: Plausible values of the numeric flags (by dest), so that most runs get past the parser.
PLAUSIBLE = {
    "soc0": ("0.065", "0.06", "0.3", "0.8", "0.05"),
    "target_soc": ("0.065", "0.06", "0.3"),
    "dt": ("0.1", "0.5", "1", "0.05", "2"),
    "mdt": ("0", "5", "10", "60"),
    "load_kg": ("0", "90", "500"),
    "duration": ("5", "10", "30"),
    "soc_tol": ("0.01", "1", "5"),
    "soc_end": ("0.05", "0.1", "0.5"),
    "pop": ("2", "3", "4"),
    "gens": ("0", "1"),
    "seed": ("0", "1", "7"),
    "limit": ("1", "4", "256"),
    "soc_grid": ("3", "20", "60", "200"),
    "workers": ("0",),
}
#: Sizes refused or capped by a budget (issue 11): only in the long profile (they may allocate).
HUGE = {
    "duration": ("1e9", "1e6"),
    "dt": ("1e-7",),
    "soc_grid": ("100000000", "5000000"),
    "pop": ("100000",),
    "gens": ("100000",),
    "limit": ("100000000",),
}
#: Output paths, all inside the working directory or impossible to create (never a system file).
PATHS = (
    "out.csv",
    "out.png",
    "o.pdf",
    "o.svg",
    "o.json",
    "o.fmu",
    "o.txt",
    "nodir/o.csv",
    "/proc/fuzz/o.csv",
    "-",
    "c.csv",
    ".",
    "o",
    "out.png",
)
VEHICLES = ("bevx", "spark_ev")
BAD_NAMES = ("", "bevX", "nosuch", "c.csv", "../c.csv", "x" * 300, "udds", "spark_ev.toml")


@cache
def vehicle_parameters() -> tuple[str, ...]:
    """Every parameter name of the bundled vehicles (schema keys and driveline parameters)."""
    from drivelines.vehicle import get_vehicle

    names: set[str] = set()
    for v in VEHICLES:
        names.update(get_vehicle(v).parameters)
    return tuple(sorted(names))


def param_value(name: str | None = None) -> st.SearchStrategy[str]:
    """A ``--param`` value: the current value scaled, or one of :data:`EXTREMES`."""
    scaled = st.sampled_from((0.0, 1e-6, 0.01, 0.5, 1.0, 2.0, 100.0, -1.0, 1e6))
    base = 1.0
    if name is not None:
        from drivelines.vehicle import get_vehicle

        for v in VEHICLES:
            p = get_vehicle(v).parameters
            if name in p:
                base = float(p[name])
    return st.one_of(scaled.map(lambda k: f"{k * base:g}"), st.sampled_from(EXTREMES))


@st.composite
def param_item(draw) -> str:
    """``NAME=VALUE`` for ``--param``: mostly a real name, sometimes a misspelt or unknown one."""
    name = draw(
        st.one_of(
            st.sampled_from(vehicle_parameters()),
            st.sampled_from(("soc_min", "Aux_w", "aux", "aux_kw", "m_kg", "curb_lb", "=", "x y")),
        )
    )
    item = f"{name}={draw(param_value(name))}"
    return draw(st.sampled_from((item, item, item, name, f"={name}", f"{item}=1")))


@cache
def strategy_settings() -> dict[str, tuple]:
    """``{strategy: ((name, low, high), ...)}`` from the strategies' declared domains."""
    from ems.strategies.settings import SETTINGS

    return {
        k: tuple((s.name, s.low, s.high) for s in cls.settings()) for k, cls in SETTINGS.items()
    }


@st.composite
def set_item(draw, strategy: str | None = None) -> str:
    """``NAME=VALUE`` for ``--set``: inside, on the edges of and outside the declared domain."""
    table = strategy_settings()
    own = table.get(strategy or "", ()) or tuple(s for v in table.values() for s in v)
    name, low, high = draw(st.sampled_from(own))
    inside = st.floats(low, high, allow_nan=False).map(lambda x: f"{x:.6g}")
    edges = st.sampled_from(
        (low, high, low - 1e-9 * max(1, abs(low)), high * 1.001 + 1e-9, -abs(high), 10 * high + 1)
    ).map(lambda x: f"{x:.17g}")
    value = draw(st.one_of(inside, inside, edges, st.sampled_from(EXTREMES)))
    return f"{name}={value}"


# -- cycle files ----------------------------------------------------------------------------------
def _shift(cell: str, by: float) -> str:
    try:
        return f"{float(cell) + by:.6g}"
    except ValueError:
        return cell


def _mutate_rows(rows: list[list[str]], kind: str, draw) -> list[list[str]]:
    """One corruption of the data rows (each row a list of cells; empty rows stay empty)."""
    full = [k for k, r in enumerate(rows) if r]
    if not full:
        return rows
    i = draw(st.sampled_from(full))
    prev = [k for k in full if k < i]
    if kind == "swap" and prev:
        j = prev[-1]
        rows[i][0], rows[j][0] = rows[j][0], rows[i][0]
    elif kind == "repeat_time" and prev:
        rows[i][0] = rows[prev[-1]][0]
    elif kind == "huge_step":
        by = draw(st.sampled_from((1e4, 1e6, 3600.0, 1e12)))
        for r in rows[i:]:
            if r:
                r[0] = _shift(r[0], by)
    elif kind == "bad_cell":
        rows[i][draw(st.integers(0, len(rows[i]) - 1))] = draw(
            st.sampled_from(("nan", "inf", "-1", "", "x", "1e400", "-inf", "1e30", "--", "0,5"))
        )
    elif kind == "drop_cell":
        rows[i] = rows[i][:-1]
    elif kind == "extra_cell":
        rows[i] = [*rows[i], "7"]
    elif kind == "blank_line":
        rows.insert(i, [])
    elif kind == "comment":
        rows.insert(i, ["# a comment"])
    elif kind == "truncate":
        del rows[i + 1 :]
    return rows


ROW_MUTATIONS = (
    "swap",
    "repeat_time",
    "huge_step",
    "bad_cell",
    "drop_cell",
    "extra_cell",
    "blank_line",
    "comment",
    "truncate",
)
HEADERS = (
    "time_s,speed_mps,grade",
    "time_s,speed_mps",
    "time_s,speed_kph,grade",
    "time,speed_mph",
    "cycSecs,cycMps,cycGrade",
    "t,speed",
    "time_s,speed_mps,grade,extra",
    "speed_mps,time_s,grade",
    "time_s,speed_mps,speed_kph",
    "Time_S,Speed_MPS",
    "a,b,c",
    "",
)


@st.composite
def cycle_text(draw) -> str | bytes:
    """A cycle CSV: a short valid trip, perhaps with its header, delimiter, line endings or rows
    corrupted; or something that is not a cycle at all (empty, binary, one long line)."""
    shape = draw(st.sampled_from(("valid", "valid", "mutated", "mutated", "mutated", "junk")))
    if shape == "junk":
        return draw(
            st.one_of(
                st.just(""),
                st.just("\n\n"),
                st.binary(min_size=1, max_size=200),
                st.just("time_s,speed_mps\n" + "1," * 5000 + "\n"),
                st.just("\ufefftime_s,speed_mps\n0,0\n1,1\n"),
                st.just("time_s,speed_mps\n" + "".join(f"{k},{k % 7}\n" for k in range(3000))),
                st.text(max_size=200),
            )
        )
    n = draw(st.integers(2, 40))
    dt = draw(st.sampled_from((1.0, 1.0, 0.5, 0.1, 2.0, 10.0)))
    top = draw(st.sampled_from((0.0, 5.0, 15.0, 30.0, 60.0)))
    grade = draw(st.sampled_from((0.0, 0.0, 0.05, -0.05, 0.2, -0.3)))
    body = inputs.short_trip(n, top, grade, dt).splitlines()
    if shape == "valid":
        return "\n".join(body) + "\n"
    header = draw(st.sampled_from((body[0], *HEADERS)))
    rows = [r.split(",") for r in body[1:]]
    if header.count(",") < 2:
        rows = [r[:2] for r in rows]
    for kind in draw(st.lists(st.sampled_from(ROW_MUTATIONS), max_size=3)):
        rows = _mutate_rows(rows, kind, draw)
    sep = draw(st.sampled_from((",", ",", ";", "\t", " ", "|")))
    end = draw(st.sampled_from(("\n", "\r\n", "\r")))
    lines = [header.replace(",", sep), *(sep.join(r) for r in rows)]
    return end.join(lines) + draw(st.sampled_from((end, "")))


# -- TOML topologies ------------------------------------------------------------------------------
@cache
def template_tomls() -> tuple[tuple[str, dict], ...]:
    """``(name, parsed TOML)`` of every template (written by the project's TOML writer) and of
    :data:`inputs.TWO_SPEED_TOML`."""
    from drivelines.model import templates
    from drivelines.model.toml_writer import topology_to_toml

    out = [("two_speed", tomllib.loads(inputs.TWO_SPEED_TOML))]
    for name in templates.TEMPLATES:
        out.append((name, tomllib.loads(topology_to_toml(templates.get(name)))))
    return tuple(out)


WRONG = (5, -1, 0, 1.5e308, math.nan, math.inf, "x", "", True, [1, 2], [], {"a": 1}, ["tr", 3])


def _paths(doc, prefix=()):
    """Every (path, value) of the parsed TOML, tables and array entries included."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield (*prefix, k), v
            yield from _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            if isinstance(v, dict):
                yield (*prefix, i), v
                yield from _paths(v, (*prefix, i))


def _at(doc, path):
    for k in path:
        doc = doc[k]
    return doc


@st.composite
def topology_toml(draw) -> str:
    """A template's TOML, mutated: wrong types, deleted keys, unknown blocks or keys, connections
    to missing blocks or ports, a loop, a duplicate connection."""
    name, doc = draw(st.sampled_from(template_tomls()))
    return dump_toml(draw(mutated(doc)))


@cache
def vehicle_tomls() -> tuple[dict, ...]:
    """The bundled vehicle files, parsed."""
    from drivelines.vehicle.vehicle import VEHICLES

    return tuple(
        tomllib.loads(Path(s.path).read_text())
        for s in VEHICLES.values()
        if str(s.path).endswith(".toml")
    )


@st.composite
def vehicle_toml(draw) -> str:
    """A bundled vehicle file, mutated the same way (its ``based_on`` file sits next to it)."""
    return dump_toml(draw(mutated(draw(st.sampled_from(vehicle_tomls())))))


@st.composite
def mutated(draw, doc: dict) -> dict:
    """A deep copy of a parsed TOML document with one to three mutations."""
    doc = copy.deepcopy(doc)
    mutations = (
        "wrong_type",
        "delete",
        "unknown_block",
        "unknown_key",
        "missing_port",
        "dangling",
        "loop",
        "duplicate",
        "none",
    )
    for kind in draw(st.lists(st.sampled_from(mutations), min_size=1, max_size=3)):
        paths = [p for p, _ in _paths(doc)]
        connects = doc.get("connect") if isinstance(doc.get("connect"), list) else []
        blocks = doc.get("blocks") if isinstance(doc.get("blocks"), dict) else {}
        if kind == "wrong_type" and paths:
            path = draw(st.sampled_from(paths))
            _at(doc, path[:-1])[path[-1]] = draw(st.sampled_from(WRONG))
        elif kind == "delete" and paths:
            path = draw(st.sampled_from(paths))
            parent = _at(doc, path[:-1])
            parent.pop(path[-1]) if isinstance(parent, dict) else parent.pop(path[-1])
        elif kind == "unknown_block":
            blocks[draw(st.sampled_from(("zz", "wh2", "Mot")))] = {
                "kind": draw(st.sampled_from(("widget", "gear", "wheel", "mover", 3)))
            }
            doc["blocks"] = blocks
        elif kind == "unknown_key" and blocks:
            b = draw(st.sampled_from(sorted(blocks)))
            if isinstance(blocks[b], dict):
                blocks[b][draw(st.sampled_from(("ratoi", "JJ", "inertia", "k", "mass")))] = 1.0
        elif kind == "missing_port" and connects and isinstance(connects[0], dict):
            c = draw(st.sampled_from([c for c in connects if isinstance(c, dict)]))
            c["to"] = f"{c.get('to', 'wh')}.{draw(st.sampled_from(('nope', 'out', 'in', 'ring')))}"
        elif kind == "dangling" and connects:
            connects.append({"from": "ghost", "to": draw(st.sampled_from(sorted(blocks) or ["x"]))})
        elif kind == "loop" and connects and isinstance(connects[-1], dict):
            last, first = connects[-1], connects[0]
            if isinstance(first, dict):
                connects.append({"from": last.get("to", "wh"), "to": first.get("from", "mot")})
        elif kind == "duplicate" and connects:
            connects.append(dict(connects[0]) if isinstance(connects[0], dict) else connects[0])
    return doc


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return (
            "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        )
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def _key(k) -> str:
    k = str(k)
    return k if k.replace("_", "").replace("-", "").isalnum() else _value(k)


def dump_toml(doc: dict, prefix: str = "") -> str:
    """A small TOML writer for the parsed documents (tables, arrays of tables, inline values)."""
    lines, tables = [], []
    for k, v in doc.items():
        if (
            isinstance(v, dict)
            and v
            and all(isinstance(x, dict) for x in v.values())
            or (isinstance(v, dict) and prefix == "")
        ):
            tables.append((k, v, False))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            tables.append((k, v, True))
        else:
            lines.append(f"{_key(k)} = {_value(v)}")
    out = "\n".join(lines) + ("\n" if lines else "")
    for k, v, is_array in tables:
        full = f"{prefix}{_key(k)}"
        if is_array:
            for item in v:
                out += f"\n[[{full}]]\n" + dump_toml(item, full + ".").lstrip("\n")
        elif v and all(isinstance(x, dict) for x in v.values()):
            for sub, body in v.items():
                out += f"\n[{full}.{_key(sub)}]\n" + dump_toml(body, f"{full}.{_key(sub)}.")
        else:
            out += f"\n[{full}]\n" + dump_toml(v, full + ".")
    return out


# -- command lines ------------------------------------------------------------------------------
SKIP_DESTS = {"help", "scheduler"}  # --scheduler would dial a network address


def parser_table(build_parser) -> dict[str, list[argparse.Action]]:
    """``{sub-command: [its actions]}`` of a CLI (help actions left out)."""
    p = build_parser()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return {
        name: [a for a in parser._actions if a.dest not in SKIP_DESTS]
        for name, parser in sub.choices.items()
    }


def _value_for(action: argparse.Action, command: str, long: bool) -> st.SearchStrategy[str]:
    dest = action.dest
    if action.choices:
        choices = [str(c) for c in action.choices]
        typo = [c[:-1] for c in choices] + [c.upper() for c in choices[:1]]
        good = st.sampled_from(choices)
        return st.one_of(good, good, good, good, st.sampled_from(typo))
    if dest == "param":
        return param_item()
    if dest == "set":
        return set_item()
    if dest == "mode":
        return st.sampled_from(
            (
                "ev1",
                "ev",
                "hybrid",
                "cl=open",
                "cl=engaged",
                "tr=1",
                "tr=3",
                "tr=0",
                "tr=x",
                "nosuch=1",
                "=",
                "cl",
            )
        )
    if dest == "output" and "-o" not in action.option_strings:
        return st.sampled_from(("wh", "fd", "fd.out", "mot", "nope", "wh.in", "x_state"))
    if dest in ("csv", "plot", "save", "checkpoint", "fmu") or dest == "output":
        return st.sampled_from(PATHS)
    if dest == "cycle_dir":
        return st.sampled_from(("user", "user", "nodir", "c.csv", "."))
    if dest in ("cycles", "check_cycles"):
        return st.sampled_from(("c.csv", "c.csv", "c.csv,c.csv", "", ",", "nosuch", "c.csv,x"))
    if dest == "reduce":
        return st.sampled_from(("beta", "nope", ""))
    pool = PLAUSIBLE.get(dest, ())
    extra = HUGE.get(dest, ()) if long else ()
    if action.type in (int, float) or pool:
        good = st.sampled_from(pool or ("1",))
        return st.one_of(good, good, good, st.sampled_from(EXTREMES + extra))  # mostly valid
    return st.sampled_from(("x", "", "1", "a=b"))


def _positional(action: argparse.Action, command: str) -> st.SearchStrategy[str]:
    if action.dest == "vehicle":
        return st.one_of(*[st.just(v) for v in VEHICLES] * 4, st.sampled_from(BAD_NAMES))
    if action.dest == "cycle":
        return st.sampled_from(("c.csv", "c.csv", "c.csv", "nosuch", "user/u.csv", "user"))
    if action.dest == "target":
        from drivelines.model.templates import TEMPLATES

        return st.one_of(
            st.sampled_from(sorted(TEMPLATES)),
            st.just("t.toml"),
            st.sampled_from(("nosuch.toml", "c.csv", "BEV", "")),
        )
    return st.sampled_from(("x", ""))


# Sub-commands too slow for the default profile (seconds per run; long profile only).
SLOW_COMMANDS = {"cs", "export"}
# Flags forced on a sub-command so that one run stays short (tuning: tiny GA, one short cycle).
CAPS = {"tune": ["--pop", "4", "--gens", "1", "--cycles", "c.csv", "--check-cycles", ""]}


@st.composite
def argv(draw, build_parser, long: bool = False, commands=None) -> list[str]:
    """One command line of a CLI: a sub-command, its positionals, a random subset of its flags."""
    table = parser_table(build_parser)
    names = sorted(commands or (n for n in table if long or n not in SLOW_COMMANDS))
    command = draw(st.sampled_from(names))
    out = [command]
    out += CAPS.get(command, [])
    actions = table[command]
    for a in actions:
        if not a.option_strings:
            out.append(draw(_positional(a, command)))
    flags = [a for a in actions if a.option_strings]
    chosen = (
        draw(st.lists(st.sampled_from(flags), max_size=5, unique_by=lambda a: a.dest))
        if flags
        else []
    )
    chosen += [a for a in flags if a.required and a not in chosen]
    for a in chosen:
        flag = draw(
            st.sampled_from([s for s in a.option_strings if s.startswith("--")] or a.option_strings)
        )
        if a.nargs == 0:
            out.append(flag)
            continue
        out += [flag, draw(_value_for(a, command, long))]
        if a.dest in ("param", "set", "mode", "output") and draw(st.booleans()):
            out += [flag, draw(_value_for(a, command, long))]
    if command in ("run", "label", "show", "perf", "tune") and draw(st.booleans()):
        out.append("--json") if "--json" not in out else None
    return out


@st.composite
def example(draw, build_parser, long: bool = False, commands=None) -> tuple[list[str], dict]:
    """``(argv, files)``: a command line and the working directory's files (``c.csv``, a user
    cycle directory ``user/``, a topology ``t.toml``)."""
    args = draw(argv(build_parser, long, commands))
    files: dict[str, str | bytes] = {
        "c.csv": draw(st.one_of(st.just(inputs.short_trip(30, 15.0)), cycle_text())),
        "user/u.csv": inputs.short_trip(20, 10.0),
    }
    if draw(st.booleans()):
        files["user/bad.csv"] = draw(cycle_text())
    if "t.toml" in args:
        files["t.toml"] = draw(st.one_of(st.just(inputs.TWO_SPEED_TOML), topology_toml()))
    return args, files


def write_files(cwd, files: dict) -> None:
    """Put an example's files into ``cwd``."""
    for name, body in files.items():
        path = cwd / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(body, bytes):
            path.write_bytes(body)
        else:
            path.write_bytes(body.encode("utf-8", "surrogatepass"))


__all__ = [
    "argv",
    "cycle_text",
    "example",
    "param_item",
    "set_item",
    "topology_toml",
    "write_files",
]
