"""Structured equations (drivelines.model.equations): exact, short, readable, LaTeX and JSON."""

from __future__ import annotations

import dataclasses
import json
import re
import tomllib
from functools import cache, partial
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from hypothesis import given
from test_properties import build_chain, fast, flexible_chains, wheels

from _shared import run_cli
from drivelines.cli import main
from drivelines.model import templates
from drivelines.model.equations import FORM, latex_name, structured_equations
from drivelines.model.topology import topology_from_mapping

ROOT = Path(__file__).resolve().parents[2]
TOPOLOGY_FILES = sorted((ROOT / "examples" / "topologies").glob("*.toml"))
cli = partial(run_cli, main=main)


def _load_file(path: Path):
    """A topology file without its ``[modes.*]`` tables (named modes are another feature),
    and the block modes those tables name, so each named mode is compiled too."""
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    named = data.pop("modes", {}) or {}
    topo = topology_from_mapping(data, name=path.stem)
    modes = [{}] + [
        {k: v for k, v in table.items() if k in topo.blocks}
        for table in named.values()
        if isinstance(table, dict)
    ]
    return topo, modes


def _cases():
    out = []
    for name in templates.TEMPLATES:
        out.append(pytest.param(name, {}, None, id=name))
    out += [
        pytest.param("generic", {"cl": "open", "tr": 3}, None, id="generic-open"),
        pytest.param("generic_flexible", {"tr": 5}, None, id="generic_flexible-tr5"),
        pytest.param("split", {}, "beta", id="split-beta"),
        pytest.param("split", {"cl": "open"}, None, id="split-open"),
    ]
    for path in TOPOLOGY_FILES:
        out.append(pytest.param(path, {}, None, id=path.stem))
        _, modes = _load_file(path)
        out += [
            pytest.param(path, m, None, id=f"{path.stem}-{k}", marks=pytest.mark.slow)
            for k, m in enumerate(modes[1:], 1)
        ]
    return out


def _model(target, mode, reduction):
    return _compiled(target, tuple(mode.items()), reduction)


@cache
def _compiled(target, mode, reduction):
    if isinstance(target, Path):
        return _load_file(target)[0].compile(dict(mode))
    return templates.get(target).compile(dict(mode), reduction=reduction)


def _random_params(model, rng):
    """Every parameter scaled by a random factor in [0.5, 2] (defaults where loops tie them)."""
    if model.loop_constraints:
        return dict(model.parameters)
    return model.resolve_parameters(
        {
            k: v * rng.uniform(0.5, 2.0) if v else rng.uniform(0, 1)
            for k, v in model.parameters.items()
        }
    )


def _rebuild_from_strings(s: dict, params: dict[str, float]) -> dict[str, np.ndarray]:
    """A, B, H from the JSON strings only: parse each quantity in order, then the matrices."""
    env = {sp.Symbol(k): float(v) for k, v in params.items()}
    local = {k: sp.Symbol(k) for k in list(params) + list(s["quantities"])}
    for name, text in s["quantities"].items():
        env[local[name]] = float(sp.sympify(text, locals=local).xreplace(env))

    def mat(key, shape):
        rows = s[key]
        if not rows or not rows[0]:
            return np.zeros(shape)
        return np.array(
            [[float(sp.sympify(e, locals=local).xreplace(env)) for e in r] for r in rows]
        )

    d, nf, nu = len(s["q"]), len(s["theta"]), len(s["u"])
    M, D, K = mat("M", (d, d)), mat("D", (d, d)), mat("K", (d, nf))
    G, h, E = mat("G", (d, nu)), mat("h", (d, 1)), mat("E", (nf, d))
    Mi = np.linalg.inv(M)
    A = np.block([[-Mi @ D, -Mi @ K], [E, np.zeros((nf, nf))]])
    B = np.vstack([Mi @ G, np.zeros((nf, nu))])
    H = np.vstack([Mi @ h, np.zeros((nf, 1))])
    return {"A": A, "B": B, "H": H}


@pytest.mark.parametrize("target, mode, reduction", _cases())
def test_structured_form_is_exactly_the_model(target, mode, reduction):
    """Named modes of the example files ([modes.*], another feature) run with -m slow."""
    rng = np.random.default_rng(8)
    model = _model(target, mode, reduction)
    st = model.structured_equations()
    # symbolically: M, D, K, G, h, E, C with the quantities substituted are the model's own
    full = st.expanded_matrices()
    for key, ref in (
        ("M", model.mass_matrix),
        ("D", model.damping_matrix),
        ("K", model.stiffness_matrix),
        ("G", model.input_matrix),
        ("h", model.road_vector),
        ("E", model.twist_matrix),
        ("C", model.C),
    ):
        diff = (full[key] - ref).applyfunc(sp.cancel)
        assert diff == sp.zeros(*ref.shape), (key, diff)
    # numerically, at random parameters, from the JSON strings and from the objects
    data = json.loads(json.dumps(st.to_dict()))
    for _ in range(2):
        params = _random_params(model, rng)
        nm = model.numeric(params)
        for got in (_rebuild_from_strings(data, params), st.matrices(params)):
            for key in ("A", "B", "H"):
                ref = getattr(nm, key)
                np.testing.assert_allclose(
                    got[key], ref, rtol=1e-9, atol=1e-12 * max(1.0, abs(ref).max())
                )


@fast(10)
@given(chain=flexible_chains(max_flex=2, max_rigid=4), wheel=wheels)
def test_structured_form_of_random_chains(chain, wheel):
    """Random chains of gears, movers, clutches and up to two flexible shafts."""
    model = build_chain(chain, wheel).compile()
    st = model.structured_equations()
    full = st.expanded_matrices()
    for key, ref in (
        ("M", model.mass_matrix),
        ("D", model.damping_matrix),
        ("K", model.stiffness_matrix),
        ("E", model.twist_matrix),
    ):
        assert (full[key] - ref).applyfunc(sp.cancel) == sp.zeros(*ref.shape), key
    got, nm = st.matrices(dict(model.parameters)), model.numeric()
    for key in ("A", "B", "H"):
        np.testing.assert_allclose(got[key], getattr(nm, key), rtol=1e-9, atol=1e-12)


def test_expanded_equations_keep_the_old_form():
    model = _model("generic_flexible", {}, None)
    assert "d/dt dtheta_ds = -w_wh + w_tr/i_fd" in model.equations(expanded=True)
    lines = model.equations()
    assert lines[0] == FORM
    assert "dtheta_ds' = n_ds_in_tr*w_tr - w_wh" in lines
    assert "  n_fd_tr = 1/i_fd" in lines and "  J_eq_wh = J_wh + m*r_wh**2" in lines


def test_bev_reads_like_the_thesis():
    """Eq. 4.37: J_eq w' = -b_eq w + i_fd i_tr U - r F with the reflected inertia spelled out."""
    lines = _model("bev", {}, None).equations()
    assert "J_eq_wh*w_wh' = -b_eq_wh*w_wh + n_mot*U_mot - r_wh*F_road" in lines
    assert "  n_mot = i_fd*i_tr" in lines
    assert "  J_eq_wh = J_fd + J_mot*n_mot**2 + J_tr*n_tr**2 + J_wh + m*r_wh**2" in lines


def test_prius_names_its_couplings_and_common_ratio():
    st = structured_equations(
        _model(ROOT / "examples/topologies/prius_two_planetary.toml", {}, None)
    )
    q = st.quantities
    assert sp.sstr(q["n_rg_wh"]) == "i_cg*i_fd"  # common factor, named after rg
    assert sp.sstr(q["n_mg2_wh"]) == "-gamma_mrd*n_rg_wh"  # mg2 sun, carrier held
    assert sp.sstr(q["J_ice_wh"]) == "J_mg1*n_mg1_ice*n_mg1_wh"
    assert st.M[0, 1] == st.M[1, 0] == sp.Symbol("J_ice_wh", real=True)


def test_reduced_split_is_the_full_form_combined_by_p_and_v():
    """The thesis' one-state split (w_ice = beta w_mot, U_gen reacting) as P (full) V."""
    lines = _model("split", {}, "beta").equations()
    assert (
        "J_red_wh*w_wh' = -b_red_wh*w_wh + U_ice + n_mot_wh*p_ice_wh*U_mot "
        "- p_ice_wh*r_wh*F_road" in lines
    )
    assert "  v_ice_wh = beta*i_fd" in lines and "  p_ice_wh = -n_gen_ice/n_gen_wh" in lines
    assert "  J_eq_ice = J_gen*n_gen_ice**2 + J_ice" in lines  # the full model's


@pytest.mark.parametrize("name, reduction", [("split", "beta"), ("generic_flexible", None)])
def test_models_without_loads_name_matrix_entries_with_cse(name, reduction):
    """A model built without its loads (hand-made) still gets an exact structured form."""
    model = dataclasses.replace(_model(name, {}, reduction), loads=(), reduction_maps=None)
    st = structured_equations(model)
    assert any(re.fullmatch(r"s\d+", k) for k in st.quantities)  # sympy.cse names
    assert "J_eq_wh" in st.quantities and not any(k.startswith("n_") for k in st.quantities)
    full = st.expanded_matrices()
    for key, ref in (
        ("M", model.mass_matrix),
        ("D", model.damping_matrix),
        ("G", model.input_matrix),
        ("h", model.road_vector),
    ):
        assert (full[key] - ref).applyfunc(sp.cancel) == sp.zeros(*ref.shape), key
    got, nm = st.matrices(dict(model.parameters)), model.numeric()
    for key in ("A", "B", "H"):
        np.testing.assert_allclose(got[key], getattr(nm, key), rtol=1e-9, atol=1e-12)


def test_matrices_needs_every_parameter():
    from drivelines.errors import ParameterError

    st = _model("bev", {}, None).structured_equations()
    params = dict(_model("bev", {}, None).parameters)
    del params["J_fd"]
    with pytest.raises(ParameterError, match="no value for parameter 'J_fd'"):
        st.matrices(params)


def test_quantity_names_never_clash_with_parameters():
    from drivelines.model.blocks import Gear, Mover, Wheel
    from drivelines.model.topology import Topology

    t = Topology("clash")
    t.add(Mover("n", J=0.1))  # its speed ratio would be called n_n ...
    t.add(Gear("g", ratio=2.0))
    t.add(Wheel("wh", radius=0.3, mass=1000.0, J=0.5))
    t.chain("n", "g", "wh")
    model = t.compile({})
    st = model.structured_equations()
    assert not set(st.quantities) & set(model.parameters)
    assert "n_n" in st.quantities and sp.sstr(st.quantities["n_n"]) == "i_g"


_PRIUS = ROOT / "examples/topologies/prius_two_planetary.toml"


@pytest.mark.parametrize(
    "target, reduction",
    [(n, None) for n in templates.TEMPLATES] + [("split", "beta"), (_PRIUS, None)],
)
def test_latex_fragment_is_balanced(target, reduction):
    st = _model(target, {}, reduction).structured_equations()
    body = "\n".join(line for line in st.latex().splitlines() if not line.startswith("%"))
    depth = 0
    for ch in body:
        depth += {"{": 1, "}": -1}.get(ch, 0)
        assert depth >= 0
    assert depth == 0
    envs = re.findall(r"\\(begin|end)\{([^}]*)\}", body)
    assert envs == [("begin", "align"), ("end", "align"), ("begin", "align*"), ("end", "align*")]
    assert body.count(r"\left(") == body.count(r"\right)")
    rows = [line for line in body.splitlines() if "&=" in line]
    # one row per equation and per quantity, each "lhs &= rhs" in LaTeX (no sympy str syntax)
    n_eq = len(st.speed_states) + len(st.twist_states) + len(st.outputs)
    assert len(rows) == n_eq + len(st.quantities)
    for r in rows:
        assert r.count("&=") == 1 and "**" not in r and "'" not in r and r.count("$") == 0


def test_latex_uses_the_names():
    tex = _model("generic_flexible", {}, None).latex()
    assert r"J_{\mathrm{eq,tr}}\,\dot{\omega}_{\mathrm{tr}} &=" in tex
    assert r"n_{\mathrm{fd,tr}} &= \frac{1}{i_{\mathrm{fd}}}" in tex
    assert r"\dot{\Delta\theta}_{\mathrm{ds}} &= n_{\mathrm{ds,in,tr}}\,\omega_{\mathrm{tr}}" in tex


@pytest.mark.parametrize(
    "name, expected",
    [
        ("w_wh", r"\omega_{\mathrm{wh}}"),
        ("dtheta_ds", r"\Delta\theta_{\mathrm{ds}}"),
        ("gamma_psd", r"\gamma_{\mathrm{psd}}"),
        ("J_carrier_psd", r"J_{\mathrm{carrier,psd}}"),
        ("beta", r"\beta"),
        ("m", "m"),
    ],
)
def test_latex_names(name, expected):
    assert latex_name(name) == expected


def test_cli_show_prius_is_short_and_structured(capsys):
    code, out, err = cli(capsys, "show", str(ROOT / "examples/topologies/prius_two_planetary.toml"))
    assert code == 0, err
    assert len(out.encode()) < 20_000  # it was 90 kB multiplied out
    assert "J_eq_ice*w_ice' + J_ice_wh*w_wh' = " in out
    assert "controllable: yes (rank 2 of 2)" in out
    assert max(len(line) for line in out.splitlines()) < 200


@pytest.mark.parametrize("name", ["generic_flexible", "bev", "split", "hybrid_p0p4"])
def test_cli_show_templates_stay_short(capsys, name):
    code, out, _ = cli(capsys, "show", name)
    assert code == 0 and len(out.encode()) < 3_000 and "where (" in out


def test_cli_show_expanded_prints_the_old_equations(capsys):
    code, out, _ = cli(capsys, "show", "generic_flexible", "--expanded")
    assert code == 0
    assert "equations (x' = A x + B u + H l, y = C x):" in out
    assert "d/dt dtheta_ds = -w_wh + w_tr/i_fd" in out and "J_eq_tr" not in out


def test_cli_show_latex(capsys):
    code, out, err = cli(capsys, "show", "bev", "--latex")
    assert code == 0, err
    assert out.startswith("% Structured equations of the driveline model 'bev'")
    assert r"\begin{align}" in out and "controllable" not in out


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--json"], "drop --json"),
        (["--expanded"], "drop --expanded"),
        (["--param", "nope=1"], "unknown parameter 'nope'"),
    ],
)
def test_cli_show_latex_errors(capsys, extra, match):
    code, out, err = cli(capsys, "show", "bev", "--latex", *extra)
    assert code == 2 and out == "" and re.search(match, err)
    assert len(err.strip().splitlines()) == 1


def test_cli_json_symbolic_has_structured_and_old_keys(capsys):
    code, out, _ = cli(capsys, "show", "split", "--json", "--symbolic")
    data = json.loads(out)
    assert code == 0 and "symbolic" in data and set(data["symbolic"]) == {"A", "B", "H", "C"}
    s = data["structured"]
    assert s["form"] == FORM and s["q"] == ["w_ice", "w_wh"] and s["u"] == data["inputs"]
    assert s["M"][0][1] == "J_ice_wh" and s["quantities"]["n_gen_ice"] == "gamma_pg + 1"
    got = _rebuild_from_strings(s, data["parameters"])
    np.testing.assert_allclose(got["A"], data["A"], rtol=1e-9)
    code, out, _ = cli(capsys, "show", "split", "--json")
    assert "structured" not in json.loads(out)
