"""Time response of a bare compiled topology: DrivelineModel.simulate."""

from __future__ import annotations

import json

import control
import numpy as np
import pytest
from scipy.integrate import simpson, solve_ivp

from drivelines import ParameterError
from drivelines.model import templates


@pytest.fixture(scope="module")
def flexible():
    return templates.get("generic_flexible").compile()


def step(t, t0=0.0, value=150.0):
    return np.where(t >= t0, value, 0.0)


def test_zoh_matches_control_forced_response_on_a_step(flexible):
    t = np.linspace(0.0, 3.0, 3001)
    res = flexible.simulate(t, 150.0 * np.ones_like(t), l=200.0)
    sys_c = flexible.to_control()
    ref = control.forced_response(
        sys_c, t, U=np.vstack([150.0 * np.ones_like(t), 200.0 * np.ones_like(t)]), return_x=True
    )
    scale = np.abs(ref.states).max(axis=1)
    assert np.allclose(res.x.T, ref.states, rtol=0, atol=1e-9 * scale.max())
    assert np.allclose(res.y[:, 0], ref.outputs, rtol=1e-9, atol=1e-12)
    # a step between samples: the exact ZOH equals python-control's discretisation
    dt = 1e-2
    t = np.arange(0.0, 3.0 + dt / 2, dt)
    u = step(t, 0.5)
    res = flexible.simulate(t, u)
    disc = flexible.discretize(dt)
    ref = control.forced_response(disc, t, U=np.vstack([u, np.zeros_like(t)]), return_x=True)
    assert np.allclose(res.x.T, ref.states, rtol=1e-9, atol=1e-12)


def test_zoh_and_ode_match_an_independent_solve_ivp(flexible):
    t = np.linspace(0.0, 2.0, 801)  # the step at 0.5 s falls on a sample
    u = step(t, 0.5)
    nm = flexible.numeric()
    x0 = np.array([10.0, 10.0 / 3.87, 0.0])

    def rhs(_, x, torque):
        return nm.A @ x + nm.B[:, 0] * torque

    first = solve_ivp(
        rhs,
        (0.0, 0.5),
        x0,
        args=(0.0,),
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
        t_eval=t[t <= 0.5],
    )
    second = solve_ivp(
        rhs,
        (0.5, 2.0),
        first.y[:, -1],
        args=(150.0,),
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
        t_eval=t[t >= 0.5],
    )
    ref = np.hstack([first.y, second.y[:, 1:]]).T
    scale = np.abs(ref).max(axis=0)
    zoh = flexible.simulate(t, u, x0=x0)
    ode = flexible.simulate(t, u, x0=x0, method="ode")
    assert np.all(np.abs(zoh.x - ref) <= 1e-8 * scale)
    assert np.all(np.abs(ode.x - ref) <= 1e-6 * scale)
    assert ode.method == "ode" and zoh.method == "zoh"


def test_callable_inputs_equal_sampled_arrays(flexible):
    t = np.linspace(0.0, 1.0, 201)
    u_fun = lambda tt: 100.0 * np.sin(5 * tt)  # noqa: E731
    l_fun = lambda tt: 50.0 * tt  # noqa: E731
    a = flexible.simulate(t, u_fun, l_fun)
    b = flexible.simulate(t, 100.0 * np.sin(5 * t)[:, None], 50.0 * t)
    assert np.array_equal(a.x, b.x)
    # "ode" with callables integrates the continuous inputs: close to a fine ZOH
    fine = np.linspace(0.0, 1.0, 20001)
    ref = flexible.simulate(fine, u_fun, l_fun)
    ode = flexible.simulate(t, u_fun, l_fun, method="ode")
    assert np.allclose(ode.x[-1], ref.x[-1], rtol=1e-3)


def test_energy_balance_undamped(flexible):
    params = {"b_gm": 0.0, "b_tr": 0.0, "c_ds": 0.0}
    nm = flexible.numeric(params)
    t = np.linspace(0.0, 2.0, 4001)
    torque, force = 120.0, 300.0
    res = flexible.simulate(t, torque, force, params=params)
    d = nm.mass_matrix.shape[0]
    q, theta = res.x[:, :d], res.x[:, d:]
    energy = (
        0.5 * np.einsum("ti,ij,tj->t", q, nm.mass_matrix, q)
        + 0.5 * nm.parameters["k_ds"] * theta[:, 0] ** 2
    )
    power = torque * q @ nm.input_matrix[:, 0] + force * q @ nm.road_vector[:, 0]
    work = simpson(power, x=t)
    assert energy[-1] > 100.0
    assert energy[-1] - energy[0] == pytest.approx(work, rel=1e-7)
    # the mover's power is its torque times its own speed through the speed map
    assert np.allclose(torque * res.speed("gm"), torque * q @ nm.input_matrix[:, 0])


def test_step_steady_state_equals_dc_gain(flexible):
    t = np.linspace(0.0, 2e4, 2001)  # many slow-pole time constants (724 s)
    res = flexible.simulate(t, 20.0, 100.0)
    nm = flexible.numeric()
    x_ss = -np.linalg.solve(nm.A, nm.B[:, 0] * 20.0 + nm.H[:, 0] * 100.0)
    assert np.allclose(res.x[-1], x_ss, rtol=1e-8)
    gain = control.dcgain(flexible.to_control())
    assert res.y[-1, 0] == pytest.approx(gain[0, 0] * 20.0 + gain[0, 1] * 100.0, rel=1e-8)
    assert np.allclose(res.xdot[-1], 0.0, atol=1e-9)


def test_named_columns_speeds_and_json(flexible, tmp_path):
    model = templates.get("generic_flexible").compile(outputs=["gm", "w_wh"])
    t = np.linspace(0.0, 0.5, 11)
    res = model.simulate(t, step(t, 0.1), x0={"w_wh": 2.0})
    assert res["w_wh"][0] == 2.0
    assert np.allclose(res["v_veh"], 0.297 * res["w_wh"])
    assert np.allclose(res["w_gm"], res.speed("gm"))
    assert np.allclose(res.acceleration("wh"), res["d/dt w_wh"])
    assert np.array_equal(res["U_gm"], step(t, 0.1))
    path = tmp_path / "resp.json"
    text = res.to_json(path)
    data = json.loads(path.read_text())
    assert data == json.loads(text)
    assert data["names"]["states"] == ["w_tr", "w_wh", "dtheta_ds"]
    assert data["columns"]["dtheta_ds"] == pytest.approx(res["dtheta_ds"].tolist())
    with pytest.raises(ParameterError, match="unknown column 'w_wx'.*did you mean 'w_wh'"):
        res["w_wx"]
    with pytest.raises(ParameterError, match="unknown block 'whl'.*did you mean 'wh'"):
        res.speed("whl")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(t=[0.0, 0.2, 0.1]), r"t must be strictly increasing; t\[2\] = 0.1 s follows"),
        (dict(t=[0.0, 0.1, 0.1]), r"strictly increasing; t\[2\] = 0.1"),
        (dict(t=[0.0]), "at least 2 times"),
        (dict(t=[[0.0, 1.0]]), "1-D array"),
        (dict(t=[0.0, float("nan")]), r"t\[1\] is nan"),
        (dict(u=np.ones((3, 2))), r"u has shape \(3, 2\); expected \(3, 1\).*U_gm"),
        (dict(u=[1.0, float("nan"), 1.0]), r"u\[1\] \(U_gm\) is nan at t = 0.1 s"),
        (dict(u="abc"), "u must be numbers"),
        (dict(u=lambda tt: [1.0, 2.0]), r"u\(t\) returned 2 value\(s\)"),
        (dict(l=np.ones(4)), r"l has shape \(4,\); expected \(3, 1\)"),
        (dict(l=[0.0, 0.0, float("inf")]), r"l\[2\] \(F_road\) is inf"),
        (dict(x0=[1.0, 2.0]), r"x0 has shape \(2,\); expected \(3,\)"),
        (dict(x0={"w_wx": 1.0}), "unknown state 'w_wx'.*did you mean 'w_wh'"),
        (dict(x0=[0.0, float("nan"), 0.0]), r"x0 \(w_wh\) is nan"),
        (dict(method="rk4"), "unknown method 'rk4'"),
        (dict(rtol=0.0), "rtol must be > 0"),
        (dict(params={"k_dz": 1.0}), "unknown parameter 'k_dz'"),
    ],
)
def test_bad_input_names_what_is_wrong(flexible, kwargs, match):
    args = dict(t=[0.0, 0.1, 0.2], u=None)
    args.update(kwargs)
    t = args.pop("t")
    with pytest.raises(ParameterError, match=match):
        flexible.simulate(t, **args)
