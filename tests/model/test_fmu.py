"""FMI 3.0 Model Exchange export (model.fmu): FMPy simulates the FMU and must reproduce the
model's exact step response (zero-order-hold discretisation of x' = A x + B u + H l)."""

from __future__ import annotations

import importlib.util
import shutil
import sys
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest

from _shared import run_cli
from drivelines.cli import main
from drivelines.errors import InputFileError, ParameterError
from drivelines.model import templates
from drivelines.model.fmu import FmuBuildError, export_fmu, fmi_platform

HAVE_CC = shutil.which("cc") is not None
HAVE_FMPY = importlib.util.find_spec("fmpy") is not None
needs_cc = pytest.mark.skipif(not HAVE_CC, reason="no C compiler 'cc' on PATH")
needs_fmpy = pytest.mark.skipif(
    not HAVE_FMPY, reason="fmpy (simulator and FMI 3 headers) is not installed: pip install fmpy"
)

DT, T_END = 0.01, 1.0
TOL = 1e-6  # absolute, in the outputs' units; CVode at rtol 1e-12 gets ~1e-8


def _reference(model, params, x0, steps):
    """Exact response at t = k DT to piecewise-constant inputs that change on the DT grid.

    ``steps``: list of ``(t_on, {input: value})``: the values hold from ``t_on``.
    """
    from scipy.linalg import expm  # exact ZOH step; python-control's import alone takes seconds

    nm = model.numeric(params)
    B = np.hstack([nm.B, nm.H])
    n_x, n_v = B.shape
    block = np.zeros((n_x + n_v, n_x + n_v))
    block[:n_x, :n_x], block[:n_x, n_x:] = nm.A, B
    phi = expm(block * DT)
    Ad, Bd = phi[:n_x, :n_x], phi[:n_x, n_x:]
    C, D = nm.C, np.hstack([nm.D, np.zeros((nm.C.shape[0], 1))])
    signals = list(model.inputs) + list(model.disturbances)
    n = int(round(T_END / DT))
    x = np.array(x0, float)
    rows = []
    for k in range(n + 1):
        v = np.zeros(len(signals))
        for t_on, values in steps:
            if k * DT >= t_on - 1e-12:
                for name, value in values.items():
                    v[signals.index(name)] = value
        rows.append(np.concatenate([C @ x + D @ v, x]))
        x = Ad @ x + Bd @ v
    return np.array(rows)


def _simulate(path, outputs, start_values=None, input=None):
    import fmpy

    res = fmpy.simulate_fmu(
        str(path),
        fmi_type="ModelExchange",
        stop_time=T_END,
        output_interval=DT,
        relative_tolerance=1e-12,
        validate=False,
        record_events=False,
        start_values=start_values or {},
        input=input,
        output=outputs,
    )
    assert np.allclose(res["time"], np.arange(len(res)) * DT)
    return np.column_stack([res[n] for n in outputs])


# -- FMUs, compiled once per module -------------------------------------------------------------
@pytest.fixture(scope="module")
def flexible(tmp_path_factory):
    model = templates.get("generic_flexible").compile(outputs=["gm", "w_wh"])
    info = export_fmu(model, tmp_path_factory.mktemp("fmu") / "flex.fmu")
    return model, info


@pytest.fixture(scope="module")
def bev(tmp_path_factory):
    model = templates.get("bev").compile()
    info = model.to_fmu(tmp_path_factory.mktemp("fmu") / "bev.fmu", {"m": 1500.0})
    return model, info


@pytest.fixture(scope="module")
def split2(tmp_path_factory):
    model = templates.get("split").compile(reduction="beta")
    assert model.inputs == ("U_ice", "U_mot")
    info = model.to_fmu(tmp_path_factory.mktemp("fmu") / "split.fmu")
    return model, info


def _names(info):
    return info.variables["outputs"] + info.variables["states"]


# -- responses ---------------------------------------------------------------------------------
@needs_cc
@needs_fmpy
def test_flexible_step_response_matches_model(flexible):
    model, info = flexible
    start = {"U_gm": 120.0, "F_road": 250.0, "dtheta_ds": 0.005, "w_tr": 2.0}
    got = _simulate(info.path, _names(info), start)
    want = _reference(model, None, [2.0, 0.0, 0.005], [(0.0, {"U_gm": 120.0, "F_road": 250.0})])
    assert np.abs(want[:, 0]).max() > 0.1  # the vehicle really moves
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL)


@needs_cc
@needs_fmpy
def test_flexible_step_response_matches_driveline_simulate(flexible):
    """The issue's check: FMPy on the FMU equals DrivelineModel.simulate on a step to 1e-6."""
    model, info = flexible
    t = np.arange(int(round(T_END / DT)) + 1) * DT
    sim = model.simulate(t, u=120.0, l=250.0, x0={"w_tr": 2.0, "dtheta_ds": 0.005})
    got = _simulate(
        info.path,
        list(model.outputs),
        {"U_gm": 120.0, "F_road": 250.0, "dtheta_ds": 0.005, "w_tr": 2.0},
    )
    assert np.abs(sim.y[:, 0]).max() > 0.1
    np.testing.assert_allclose(got, sim.y, rtol=0, atol=TOL)


@needs_cc
@needs_fmpy
def test_parameter_set_through_start_values_changes_response_like_model(flexible):
    model, info = flexible
    changed = {"k_ds": 1500.0, "m": 1800.0, "i_tr": 2.1}
    start = {"U_gm": 120.0, "dtheta_ds": 0.005}
    got = _simulate(info.path, _names(info), {**start, **changed})
    want = _reference(model, changed, [0.0, 0.0, 0.005], [(0.0, {"U_gm": 120.0})])
    default = _reference(model, None, [0.0, 0.0, 0.005], [(0.0, {"U_gm": 120.0})])
    assert np.abs(want - default).max() > 1.0  # the change matters ...
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL)  # ... and the FMU follows it


@needs_cc
@needs_fmpy
def test_bev_exported_with_params_uses_them_as_defaults(bev):
    model, info = bev
    got = _simulate(info.path, _names(info), {"U_mot": 200.0, "F_road": 150.0})
    want = _reference(model, {"m": 1500.0}, [0.0], [(0.0, {"U_mot": 200.0, "F_road": 150.0})])
    other = _reference(model, None, [0.0], [(0.0, {"U_mot": 200.0, "F_road": 150.0})])
    assert np.abs(want - other).max() > 1e-2
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL)


@needs_cc
@needs_fmpy
def test_two_inputs_with_steps_in_time(split2):
    model, info = split2
    signal = np.array(
        [
            (0.0, 80.0, 0.0, 0.0),
            (0.3, 80.0, 0.0, 0.0),
            (0.3, 80.0, -150.0, 0.0),
            (T_END, 80.0, -150.0, 0.0),
        ],
        dtype=[("time", float), ("U_ice", float), ("U_mot", float), ("F_road", float)],
    )
    got = _simulate(info.path, _names(info), input=signal)
    want = _reference(model, None, [0.0], [(0.0, {"U_ice": 80.0}), (0.3, {"U_mot": -150.0})])
    k = int(round(0.3 / DT))
    assert want[k + 10, 0] < want[k, 0]  # the motor step reverses the acceleration
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL)


# -- what is inside ----------------------------------------------------------------------------
@needs_cc
@needs_fmpy
def test_fmu_content_and_model_description(flexible):
    from fmpy.validation import validate_fmu

    model, info = flexible
    assert validate_fmu(str(info.path)) == []
    with zipfile.ZipFile(info.path) as zf:
        names = set(zf.namelist())
        root = ET.fromstring(zf.read("modelDescription.xml"))
    assert f"binaries/{fmi_platform()}/generic_flexible.so" in names
    assert {
        "sources/generic_flexible.c",
        "sources/generic_flexible_wrap.c",
        "sources/buildDescription.xml",
    } <= names
    assert root.get("fmiVersion") == "3.0"
    assert root.find("ModelExchange").get("modelIdentifier") == "generic_flexible"
    assert root.find("CoSimulation") is None
    var = {v.get("name"): v for v in root.find("ModelVariables")}
    for name, value in model.parameters.items():
        assert var[name].get("causality") == "parameter"
        assert var[name].get("variability") == "tunable"
        assert float(var[name].get("start")) == value
    assert var["J_gm"].get("unit") == "kg.m2" and var["k_ds"].get("unit") == "N.m/rad"
    assert [v.get("name") for v in var.values() if v.get("causality") == "input"] == [
        "U_gm",
        "F_road",
    ]
    assert var["U_gm"].get("unit") == "N.m" and var["F_road"].get("unit") == "N"
    outputs = [v.get("name") for v in var.values() if v.get("causality") == "output"]
    assert outputs == ["v_veh", "w_gm", "w_wh_out"]  # an output named like a state: _out
    assert var["v_veh"].get("unit") == "m/s" and var["w_gm"].get("unit") == "rad/s"
    derivs = {v.get("derivative") for v in var.values() if v.get("derivative")}
    states = [n for n, v in var.items() if v.get("valueReference") in derivs]
    assert states == list(model.states) == ["w_tr", "w_wh", "dtheta_ds"]
    assert var["dtheta_ds"].get("unit") == "rad" and var["w_tr"].get("initial") == "exact"
    units = {u.get("name") for u in root.find("UnitDefinitions")}
    assert {"kg.m2", "N.m", "N", "m/s", "rad/s", "rad"} <= units
    assert info.size_bytes == info.path.stat().st_size > 0


@needs_cc
@needs_fmpy
def test_binary_exports_only_the_fmi3_functions(flexible, tmp_path):
    import ctypes

    _, info = flexible
    with zipfile.ZipFile(info.path) as zf:
        lib_path = zf.extract(f"binaries/{fmi_platform()}/generic_flexible.so", tmp_path)
    lib = ctypes.CDLL(lib_path)
    lib.fmi3GetVersion.restype = ctypes.c_char_p
    assert lib.fmi3GetVersion() == b"3.0"
    assert hasattr(lib, "fmi3InstantiateModelExchange")
    for internal in ("evaluate", "start", "generic_flexible"):  # CasADi's globals stay hidden
        assert not hasattr(lib, internal)


@needs_cc
@needs_fmpy
def test_directional_derivatives_are_the_state_space_matrices(flexible, tmp_path):
    """The FMU declares providesDirectionalDerivatives: they must be A, B, H and C."""
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Model

    model, info = flexible
    md = read_model_description(str(info.path), validate=False)
    with zipfile.ZipFile(info.path) as zf:
        me = ET.fromstring(zf.read("modelDescription.xml")).find("ModelExchange")
    assert me.get("providesDirectionalDerivatives") == "true"
    vr = {v.name: v.valueReference for v in md.modelVariables}
    params = {"k_ds": 3000.0, "m": 1600.0}
    nm = model.numeric(params)
    fmu = FMU3Model(
        guid=md.guid,
        unzipDirectory=extract(str(info.path), str(tmp_path)),
        modelIdentifier=md.modelExchange.modelIdentifier,
        instanceName="jac",
    )
    fmu.instantiate()
    try:
        fmu.setFloat64([vr[k] for k in params], list(params.values()))
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.enterContinuousTimeMode()
        ders = [vr[f"der({x})"] for x in model.states]
        outs = [vr[y] for y in info.variables["outputs"]]

        def column(of, wrt):
            return np.array(fmu.getDirectionalDerivative(of, [vr[wrt]], [1.0]))

        A = np.column_stack([column(ders, x) for x in model.states])
        C = np.column_stack([column(outs, x) for x in model.states])
        np.testing.assert_allclose(A, nm.A, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(C, nm.C, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(column(ders, "U_gm"), nm.B[:, 0], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(column(ders, "F_road"), nm.H[:, 0], rtol=1e-12, atol=1e-15)
    finally:
        fmu.freeInstance()


# -- errors ------------------------------------------------------------------------------------
def test_bad_suffix_refused_before_any_work(tmp_path):
    model = templates.get("bev").compile()
    with pytest.raises(InputFileError, match=r"must end in \.fmu, got '\.zip'"):
        export_fmu(model, tmp_path / "bev.zip", compiler="no-such-compiler-xyz")


def test_missing_directory_refused(tmp_path):
    model = templates.get("bev").compile()
    with pytest.raises(InputFileError, match="directory .* does not exist"):
        export_fmu(model, tmp_path / "nope" / "bev.fmu", compiler="no-such-compiler-xyz")


def test_unwritable_directory_refused_before_compiling(tmp_path, monkeypatch):
    import drivelines.model.fmu as fmu

    # Root may write anywhere, so the permission answer is simulated.
    monkeypatch.setattr(fmu.os, "access", lambda *a, **k: False)
    with pytest.raises(InputFileError, match="not writable"):
        export_fmu(
            templates.get("bev").compile(), tmp_path / "bev.fmu", compiler="no-such-compiler-xyz"
        )


def test_no_c_compiler_is_one_clear_error(tmp_path):
    with pytest.raises(
        FmuBuildError, match="needs a C compiler: 'no-such-compiler-xyz' not found on PATH"
    ):
        export_fmu(
            templates.get("bev").compile(), tmp_path / "bev.fmu", compiler="no-such-compiler-xyz"
        )
    assert list(tmp_path.iterdir()) == []


def test_missing_fmi_headers(tmp_path):
    with pytest.raises(FmuBuildError, match="no fmi3Functions.h"):
        export_fmu(
            templates.get("bev").compile(),
            tmp_path / "bev.fmu",
            compiler=sys.executable,
            fmi_include=tmp_path,
        )


@pytest.fixture
def fake_headers(tmp_path):
    """A directory that passes the header check (for error paths that never compile)."""
    folder = tmp_path / "include"
    folder.mkdir()
    (folder / "fmi3Functions.h").write_text("/* not used */\n")
    return folder


def test_unknown_parameter(tmp_path, fake_headers):
    with pytest.raises(ParameterError, match="unknown parameter 'mm'.*did you mean 'm'"):
        templates.get("bev").compile().to_fmu(
            tmp_path / "bev.fmu", {"mm": 1.0}, compiler=sys.executable, fmi_include=fake_headers
        )
    assert [p.name for p in tmp_path.iterdir()] == ["include"]


def test_casadi_failure_is_a_build_error(tmp_path, fake_headers, monkeypatch):
    import casadi

    def broken(self, opts):
        raise RuntimeError("Error in DaeBuilder::export_fmu\n.../dae_builder.cpp:1: disk full")

    monkeypatch.setattr(casadi.DaeBuilder, "export_fmu", broken)
    with pytest.raises(FmuBuildError, match="'bev': CasADi code generation failed: .*disk full"):
        export_fmu(
            templates.get("bev").compile(),
            tmp_path / "bev.fmu",
            compiler=sys.executable,
            fmi_include=fake_headers,
        )
    assert not (tmp_path / "bev.fmu").exists()


def _fake_compiler(folder, exit_code, message):
    script = folder / "fakecc"
    script.write_text(
        f"#!{sys.executable}\nimport sys\nsys.stderr.write({message!r})\nsys.exit({exit_code})\n"
    )
    script.chmod(0o755)
    return str(script)


@pytest.mark.parametrize(
    "exit_code, message, match",
    [
        (
            1,
            "note: x\nbev.c:3: error: boom\n",
            r"compiling the model with .* failed: bev.c:3: error",
        ),
        (0, "", "exited without error but wrote no bev.so"),
    ],
)
def test_failed_compile_leaves_old_file_untouched(
    tmp_path, fake_headers, exit_code, message, match
):
    target = tmp_path / "bev.fmu"
    target.write_bytes(b"old")
    cc = _fake_compiler(fake_headers, exit_code, message)
    with pytest.raises(FmuBuildError, match=match):
        export_fmu(templates.get("bev").compile(), target, compiler=cc, fmi_include=fake_headers)
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bev.fmu", "include"]


# -- CLI ---------------------------------------------------------------------------------------
TWO_SPEED_TOML = """
description = "two-speed EV with a hyphenated motor name"
[blocks.e-mot]
kind = "mover"
J = 0.1
[blocks.tr]
kind = "transmission"
ratios = [2.5, 1.2]
gear = 1
J = 0.02
[blocks.wh]
kind = "wheel"
J = 0.8
radius = 0.3
mass = 1400
[[connect]]
from = "e-mot"
to = "tr"
[[connect]]
from = "tr"
to = "wh"
"""


@needs_cc
@needs_fmpy
def test_cli_export_toml_with_mode_param_and_odd_names(tmp_path, capsys):
    import fmpy
    from fmpy.validation import validate_fmu

    toml = tmp_path / "ev2.toml"
    toml.write_text(TWO_SPEED_TOML)
    out = tmp_path / "ev2.fmu"
    code, stdout, err = run_cli(
        capsys,
        "export",
        str(toml),
        "--fmu",
        str(out),
        "--mode",
        "tr=2",
        "--param",
        "m=1500",
        "--output",
        "e-mot",
        main=main,
    )
    assert (code, err) == (0, "")
    assert "FMI 3.0 model exchange" in stdout and "w_e-mot" in stdout
    assert validate_fmu(str(out)) == []
    md = fmpy.read_model_description(str(out))
    assert md.variableNamingConvention == "flat"  # 'U_e-mot' is no structured name
    start = {v.name: v.start for v in md.modelVariables}
    assert float(start["m"]) == 1500.0 and float(start["i_tr"]) == 1.2  # 2nd gear
    assert "tr=2" in md.description
    res = fmpy.simulate_fmu(
        str(out),
        fmi_type="ModelExchange",
        stop_time=0.5,
        validate=False,
        start_values={"U_e-mot": 50.0},
        output=["v_veh", "w_e-mot"],
    )
    # rigid chain: motor speed = i_tr * wheel speed = i_tr * v / r
    np.testing.assert_allclose(res["w_e-mot"][-1], 1.2 * res["v_veh"][-1] / 0.3, rtol=1e-9)
    assert res["v_veh"][-1] > 0


def test_cli_export_errors_exit_2(tmp_path, capsys, monkeypatch):
    code, _, err = run_cli(capsys, "export", "bev", "--fmu", str(tmp_path / "b.txt"), main=main)
    assert code == 2 and err.count("\n") == 1 and "must end in .fmu" in err
    monkeypatch.setenv("CC", "no-such-compiler-xyz")
    code, _, err = run_cli(capsys, "export", "bev", "--fmu", str(tmp_path / "b.fmu"), main=main)
    assert code == 2 and err.count("\n") == 1 and "needs a C compiler" in err
    assert not (tmp_path / "b.fmu").exists()


@needs_cc
@needs_fmpy
def test_fixed_step_euler_runs_without_event_indicators(bev):
    """FMPy's Euler asks for the (zero) event indicators; CasADi's wrapper answered fatal."""
    import fmpy

    model, info = bev
    res = fmpy.simulate_fmu(
        str(info.path),
        fmi_type="ModelExchange",
        solver="Euler",
        step_size=1e-3,
        stop_time=T_END,
        output_interval=DT,
        validate=False,
        start_values={"U_mot": 200.0},
        output=["v_veh"],
    )
    want = _reference(model, {"m": 1500.0}, [0.0], [(0.0, {"U_mot": 200.0})])[:, 0]
    assert want[-1] > 0.5
    np.testing.assert_allclose(res["v_veh"], want, rtol=1e-3, atol=1e-6)  # Euler's error


@needs_cc
@needs_fmpy
def test_unknown_value_reference_is_an_error_not_a_crash(bev, tmp_path):
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi3 import FMU3Model

    _, info = bev
    md = read_model_description(str(info.path), validate=False)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU3Model(
        guid=md.guid,
        unzipDirectory=extract(str(info.path), str(tmp_path)),
        modelIdentifier=md.modelExchange.modelIdentifier,
        instanceName="probe",
    )
    fmu.instantiate()
    try:
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        assert fmu.getFloat64([vr["m"]]) == [1500.0]
        for bad in (vr["time"], 10**6):
            with pytest.raises(FMICallException, match="status 3"):
                fmu.getFloat64([bad])
            with pytest.raises(FMICallException, match="status 3"):
                fmu.setFloat64([bad], [1.0])
    finally:
        fmu.freeInstance()
