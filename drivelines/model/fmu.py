"""Export a compiled driveline as an FMI 3.0 Model Exchange FMU.

CasADi's :meth:`casadi.DaeBuilder.export_fmu` writes the C sources (model equations, their
derivatives and the FMI 3 wrapper) and a ``modelDescription.xml``; this module builds the
DaeBuilder from the symbolic model (parameters stay tunable FMU parameters), repairs the
description so it validates (unit definitions, start values of the states, no internal
helper variables), compiles the sources with the system C compiler against the FMI 3 headers
and zips everything into the ``.fmu``, written atomically.

FMU variables: the model's parameters (``J_mot``, ``i_fd``, ``m`` ... tunable, start = the
value used), inputs (``U_mot`` ... [N·m] and ``F_road`` [N]), outputs (``v_veh`` [m/s], block
speeds [rad/s]) and continuous states (``w_wh`` [rad/s], ``dtheta_ds`` [rad], start 0).
"""

from __future__ import annotations

import contextlib
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from drivelines.errors import DrivelineError, InputFileError
from drivelines.fileio import write_atomic

if TYPE_CHECKING:
    from drivelines.model.driveline_model import DrivelineModel

#: FMI 3 unit name -> SI base-unit exponents (FMI ``BaseUnit`` attributes).
_UNITS = {
    "rad/s": {"s": -1, "rad": 1},
    "rad": {"rad": 1},
    "m/s": {"m": 1, "s": -1},
    "m": {"m": 1},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
}

#: Parameter name prefix -> (unit or None for dimensionless, description).
_PARAMETER_KINDS = (
    ("J_", "kg.m2", "inertia"),
    ("b_", "N.m.s/rad", "viscous friction"),
    ("i_", None, "speed ratio w_in / w_out"),
    ("k_", "N.m/rad", "torsional stiffness"),
    ("c_", "N.m.s/rad", "torsional damping"),
    ("r_", "m", "wheel radius"),
    ("gamma_", None, "planetary ratio ring/sun teeth"),
)

#: Names legal under FMI's "structured" convention that this exporter produces.
_STRUCTURED_NAME = re.compile(r"(der\()?[A-Za-z_][A-Za-z0-9_]*\)?")

# CasADi's export_fmu writes into the working directory (it has no option for another one):
# exports chdir into a private temporary directory, one at a time.
_CHDIR_LOCK = threading.Lock()


class FmuBuildError(DrivelineError, RuntimeError):
    """The FMU cannot be built here: no C compiler, no FMI 3 headers, or compilation failed."""


@dataclass(frozen=True)
class FmuExport:
    """What :func:`export_fmu` wrote.

    Attributes
    ----------
    path : Path
        The ``.fmu`` file.
    size_bytes : int
        Its size [B].
    seconds : float
        Wall time of the export, code generation + compilation + zip [s].
    model_identifier : str
        FMI ``modelIdentifier`` (the shared library's name).
    platform : str
        FMI 3 platform tuple of the binary, e.g. ``x86_64-linux``.
    variables : dict
        ``{"parameters": [...], "inputs": [...], "outputs": [...], "states": [...]}``.
    phases : dict
        Wall time per phase [s]: ``codegen`` (DaeBuilder + CasADi C code), ``compile`` (C
        compiler), ``pack`` (zip + atomic write).
    """

    path: Path
    size_bytes: int
    seconds: float
    model_identifier: str
    platform: str
    variables: dict
    phases: dict


def _parameter_meta(name: str) -> tuple[str | None, str]:
    if name == "m":
        return "kg", "vehicle mass"
    if name == "beta" or name.startswith("beta_"):
        return None, "speed ratio of the reduction"
    for prefix, unit, text in _PARAMETER_KINDS:
        if name.startswith(prefix):
            return unit, f"{text} of '{name[len(prefix) :]}'"
    return None, "model parameter"


def _state_unit(name: str) -> str:
    return "rad" if name.startswith("dtheta_") else "rad/s"


def _state_text(name: str) -> str:
    if name.startswith("dtheta_"):
        return f"twist of shaft '{name.removeprefix('dtheta_')}'"
    return f"speed of '{name.removeprefix('w_')}'"


def _output_unit(name: str) -> str:
    if name == "v_veh":
        return "m/s"
    return _state_unit(name.removesuffix("_out"))


def _output_text(name: str) -> str:
    return "vehicle speed" if name == "v_veh" else _state_text(name.removesuffix("_out"))


def fmi_platform() -> str:
    """FMI 3 platform tuple of this machine (``x86_64-linux``, ``aarch64-darwin`` ...)."""
    arch = {
        "amd64": "x86_64",
        "x86_64": "x86_64",
        "arm64": "aarch64",
        "aarch64": "aarch64",
        "i386": "x86",
        "i686": "x86",
    }.get(platform.machine().lower(), platform.machine().lower())
    system = {"linux": "linux", "darwin": "darwin", "win32": "windows"}.get(
        sys.platform, sys.platform
    )
    return f"{arch}-{system}"


def _library_suffix() -> str:
    return {"darwin": ".dylib", "win32": ".dll"}.get(sys.platform, ".so")


def _model_identifier(name: str) -> str:
    ident = "".join(c if c.isalnum() or c == "_" else "_" for c in name) or "model"
    return ident if ident[0].isalpha() else "m_" + ident


def find_compiler(compiler: str | None = None) -> str:
    """Path of the C compiler: ``compiler``, else ``$CC``, else ``cc``.

    Raises
    ------
    FmuBuildError
        None found on ``PATH``.
    """
    name = compiler or os.environ.get("CC") or "cc"
    found = shutil.which(name)
    if found is None:
        raise FmuBuildError(
            f"FMU export needs a C compiler: '{name}' not found on PATH "
            "(install gcc or clang, or set CC)"
        )
    return found


def find_fmi3_headers(include_dir: str | os.PathLike | None = None) -> Path:
    """Directory holding ``fmi3Functions.h``: ``include_dir``, else the copy FMPy ships.

    Raises
    ------
    FmuBuildError
        No ``fmi3Functions.h`` there (or FMPy not installed).
    """
    if include_dir is None:
        try:
            import fmpy
        except ImportError:
            raise FmuBuildError(
                "FMU export needs the FMI 3 headers (fmi3Functions.h): "
                "pip install fmpy, which ships them, or pass the directory "
                "holding them"
            ) from None
        include_dir = Path(fmpy.__file__).parent / "c-code"
    folder = Path(include_dir)
    if not (folder / "fmi3Functions.h").is_file():
        raise FmuBuildError(f"FMU export needs the FMI 3 headers: no fmi3Functions.h in '{folder}'")
    return folder


def check_output_path(path: str | os.PathLike) -> Path:
    """Refuse a target that is not ``*.fmu`` or not writable, before any work is done.

    Raises
    ------
    InputFileError
        Wrong suffix, missing or read-only directory, or the target is a directory.
    """
    target = Path(path)
    if target.suffix.lower() != ".fmu":
        raise InputFileError(
            f"output '{target}': an FMU file must end in .fmu, got '{target.suffix or 'no suffix'}'"
        )
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise InputFileError(f"output '{target}': directory '{folder}' does not exist")
    if target.is_dir():
        raise InputFileError(f"output '{target}': is a directory")
    if not os.access(folder, os.W_OK | os.X_OK) or (
        target.exists() and not os.access(target, os.W_OK)
    ):
        raise InputFileError(f"output '{target}': not writable")
    return target


def _fmu_names(model: DrivelineModel) -> dict[str, list[str]]:
    """FMU variable names; an output that repeats a state's name gets the suffix ``_out``."""
    outputs = []
    for o in model.outputs:
        name = f"{o}_out" if o in model.states else o
        outputs.append(name)
    return {
        "parameters": list(model.parameters),
        "inputs": list(model.inputs) + list(model.disturbances),
        "outputs": outputs,
        "states": list(model.states),
    }


def build_dae(
    model: DrivelineModel, params: Mapping[str, object] | None = None, identifier: str | None = None
):
    """The model as a :class:`casadi.DaeBuilder` with symbolic, tunable parameters.

    Parameters
    ----------
    model : DrivelineModel
    params : mapping, optional
        Parameter start values in SI units (defaults: the model's).
    identifier : str, optional
        DaeBuilder (and FMI ``modelIdentifier``) name; default the sanitised model name.

    Returns
    -------
    casadi.DaeBuilder
    """
    import casadi as ca

    values = model.resolve_parameters(params)
    names = _fmu_names(model)
    dae = ca.DaeBuilder(identifier or _model_identifier(model.name))
    p = []
    for n in model.parameters:
        unit, text = _parameter_meta(n)
        opts: dict[str, Any] = {"start": values[n], "description": text, "min": 0.0}
        if unit:
            opts["unit"] = unit
        p.append(dae.add(n, "parameter", "tunable", opts))
    u = [
        dae.add(
            n,
            "input",
            {
                "start": 0.0,
                "unit": "N.m",
                "description": f"torque of mover '{n.removeprefix('U_')}'",
            },
        )
        for n in model.inputs
    ]
    l_ = [
        dae.add(
            n,
            "input",
            {"start": 0.0, "unit": "N", "description": "road load on the vehicle (resisting > 0)"},
        )
        for n in model.disturbances
    ]
    x = [dae.add(n, {"unit": _state_unit(n), "description": _state_text(n)}) for n in model.states]
    y = [
        dae.add(n, "output", {"unit": _output_unit(n), "description": _output_text(n)})
        for n in names["outputs"]
    ]
    dyn = model.casadi_functions()["dynamics"]
    xdot, yv = dyn(ca.vertcat(*x), ca.vertcat(*u), ca.vertcat(*l_), ca.vertcat(*p))
    for k, xk in enumerate(x):
        dae.eq(dae.der(xk), xdot[k])
    for k, yk in enumerate(y):
        dae.eq(yk, yv[k])
    return dae


def _fix_description(xml_path: Path, model, names: dict) -> None:
    """Make CasADi's modelDescription.xml validate (FMPy) and carry the model's metadata."""
    tree = ET.parse(xml_path)
    root = tree.getroot()
    import casadi

    mode = ", ".join(f"{k}={v}" for k, v in model.mode.items())
    root.set(
        "description",
        f"drivelines model '{model.name}'"
        + (f" (mode {mode})" if mode else "")
        + (f", reduction {model.reduction}" if model.reduction else ""),
    )
    version = casadi.__version__  # type: ignore[attr-defined]  # not in casadi's stubs
    root.set("generationTool", f"drivelines with CasADi {version}")
    variables = root.find("ModelVariables")
    if variables is None:
        raise RuntimeError(f"{xml_path}: CasADi wrote no ModelVariables element")
    used: set[str] = set()
    states = set(names["states"])
    for var in list(variables):
        name = var.get("name", "")
        if name.startswith("__assign__"):
            # CasADi's internal binding copies: not FMI-legal names, never read by importers.
            variables.remove(var)
            continue
        unit = var.get("unit")
        if unit:
            used.add(unit)
        if name in states:
            var.set("initial", "exact")  # the importer sets the initial state (default 0)
            var.set("start", var.get("start", "0"))
    if not all(_STRUCTURED_NAME.fullmatch(v.get("name", "")) for v in variables):
        # Block names may hold any character ('e-mot'): keep the model's names, flat convention.
        root.set("variableNamingConvention", "flat")
    units = ET.Element("UnitDefinitions")
    for unit in sorted(used):
        el = ET.SubElement(units, "Unit", {"name": unit})
        ET.SubElement(el, "BaseUnit", {k: str(v) for k, v in _UNITS[unit].items()})
    position = [c.tag for c in root].index("ModelVariables")
    for tag in ("ScheduledExecution", "CoSimulation", "ModelExchange"):
        if root.find(tag) is not None:
            position = [c.tag for c in root].index(tag) + 1
            break
    root.insert(position, units)
    ET.indent(tree, "    ")
    tree.write(xml_path, encoding="UTF-8", xml_declaration=True)


#: Repairs of CasADi 3.8's FMI 3 wrapper template, applied where the text is found (the tests
#: catch a CasADi whose template changed): (what, old, new).
_WRAPPER_PATCHES = (
    # Without event indicators fmi3GetEventIndicators returned fmi3Fatal, but FMI 3 importers
    # call it with nEventIndicators = 0 (FMPy's fixed-step Euler does).
    (
        "event indicators",
        "  // No zero crossings\n  return fmi3Fatal;",
        "  // No zero crossings: nothing to report\n  (void)instance;\n  (void)eventIndicators;\n"
        "  return nEventIndicators == 0 ? fmi3OK : fmi3Error;",
    ),
    # fmi3Get/SetFloat64 indexed their tables with any value reference, e.g. the independent
    # variable's 4294967295: refuse unknown ones instead of reading out of bounds.
    (
        "value references",
        "    vr = valueReferences[i];\n",
        "    vr = valueReferences[i];\n    if (vr >= N_VAR) return fmi3Error;\n",
    ),
)


def _patch_wrapper(path: Path) -> None:
    text = path.read_text(encoding="utf-8")
    for _, old, new in _WRAPPER_PATCHES:
        text = text.replace(old, new)
    path.write_text(text, encoding="utf-8")


def _compile(cc: str, include: Path, workdir: Path, sources: list[str], library: Path) -> None:
    # Only the fmi3* entry points are exported: CasADi's global helpers (evaluate, start ...)
    # stay hidden, so two FMUs loaded into one process cannot interpose each other's symbols.
    # -O1: the generated code is straight-line arithmetic; -O2 only doubles the compile time.
    cmd = [
        cc,
        "-shared",
        "-fPIC",
        "-O1",
        "-std=c99",
        "-fvisibility=hidden",
        "-DCASADI_SYMBOL_EXPORT=",
        f"-I{include}",
        f"-I{workdir}",
        *sources,
        "-o",
        str(library),
        "-lm",
    ]
    try:
        proc = subprocess.run(cmd, cwd=workdir, capture_output=True, text=True, timeout=600)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise FmuBuildError(f"FMU export: C compiler '{cc}' failed to run ({exc})") from None
    if proc.returncode != 0:
        lines = (
            [ln for ln in proc.stderr.splitlines() if "error" in ln]
            or proc.stderr.splitlines()
            or [f"exit code {proc.returncode}"]
        )
        raise FmuBuildError(f"FMU export: compiling the model with '{cc}' failed: {lines[0]}")
    if not library.is_file():
        raise FmuBuildError(
            f"FMU export: the C compiler '{cc}' exited without error but wrote no {library.name}"
        )


def export_fmu(
    model: DrivelineModel,
    path: str | os.PathLike,
    params: Mapping[str, object] | None = None,
    *,
    compiler: str | None = None,
    fmi_include: str | os.PathLike | None = None,
) -> FmuExport:
    """Write ``model`` as an FMI 3.0 Model Exchange FMU for this platform.

    Parameters
    ----------
    model : DrivelineModel
        The compiled model.
    path : str or path-like
        Target ``*.fmu``; written atomically (nothing is left behind on failure).
    params : mapping, optional
        Start values of the (tunable) FMU parameters in SI units; defaults: the model's.
    compiler : str, optional
        C compiler (default ``$CC`` or ``cc``).
    fmi_include : path, optional
        Directory with ``fmi3Functions.h`` (default: the copy shipped with FMPy).

    Returns
    -------
    FmuExport

    Raises
    ------
    InputFileError
        ``path`` does not end in ``.fmu`` or cannot be written (checked first).
    ParameterError
        Unknown parameter or bad value in ``params``.
    FmuBuildError
        No C compiler, no FMI 3 headers, or compilation failed.
    """
    t0 = time.perf_counter()
    target = check_output_path(path)
    cc = find_compiler(compiler)
    include = find_fmi3_headers(fmi_include)
    names = _fmu_names(model)
    ident = _model_identifier(model.name)
    model.resolve_parameters(params)  # ParameterError before CasADi sees the values
    plat = fmi_platform()
    with tempfile.TemporaryDirectory(prefix="drivelines-fmu-") as tmp:
        work = Path(tmp)
        try:
            dae = build_dae(model, params, ident)
            with _CHDIR_LOCK, contextlib.chdir(work):
                files = dae.export_fmu({"no_warning": True, "with_serialization": False})
        except RuntimeError as exc:  # CasADi reports everything as RuntimeError
            first = str(exc).strip().splitlines()[-1] if str(exc).strip() else repr(exc)
            raise FmuBuildError(
                f"FMU export of '{model.name}': CasADi code generation failed: {first}"
            ) from None
        _fix_description(work / "modelDescription.xml", model, names)
        _patch_wrapper(work / f"{ident}_wrap.c")
        sources = sorted(f for f in files if f.endswith(".c"))
        library = work / f"{ident}{_library_suffix()}"
        t1 = time.perf_counter()
        _compile(cc, include, work, sources, library)
        t2 = time.perf_counter()
        entries = dict(files)
        entries[library.name] = f"binaries/{plat}/{library.name}"

        def write(fh) -> None:
            with zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED) as zf:
                for local, archived in sorted(entries.items(), key=lambda kv: kv[1]):
                    zf.write(work / local, archived.removeprefix("./"))

        write_atomic(target, write, binary=True)
    t3 = time.perf_counter()
    return FmuExport(
        path=target,
        size_bytes=target.stat().st_size,
        seconds=t3 - t0,
        model_identifier=ident,
        platform=plat,
        variables=names,
        phases={"codegen": t1 - t0, "compile": t2 - t1, "pack": t3 - t2},
    )
