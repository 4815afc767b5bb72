"""The MPC layer (ems.mpc): exact discretisation and outputs, the condensed QP against its
closed form and ipopt, bad input refused before any solve, the fallback path, the Kalman filter."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from drivelines.errors import ParameterError
from drivelines.vehicle.vehicle import get_vehicle
from ems.mpc.kalman import SteadyKalman
from ems.mpc.linear import LinearMPC
from ems.mpc.model import discretize
from ems.mpc.nonlinear import NonlinearMPC

FLEX = "examples/vehicles/spark_ev_flexible.toml"


@pytest.fixture(scope="module")
def vehicle():
    return get_vehicle(FLEX)


@pytest.fixture(scope="module")
def model(vehicle):
    return discretize(vehicle.numeric, 0.01)


def _mpc(model, **kw):
    opts = dict(
        rate_weights={"a_veh": 1e-4},
        du_weight=1e-6,
        u_bounds=(-444.0, 444.0),
        du_max=200.0,
        soft=[("dtheta_ds", -0.3, 0.3)],
        soft_rate=[("a_veh", -40.0, 40.0)],
    )
    opts.update(kw)
    return LinearMPC(model, 20, {"a_veh": 1.0, "U_mot": 1e-6}, **opts)


def test_discretisation_is_the_exact_zoh_and_outputs_are_physical(vehicle, model):
    nm = vehicle.numeric
    n = nm.A.shape[0]
    aug = np.zeros((n + 2, n + 2))
    aug[:n, :n], aug[:n, n], aug[:n, n + 1] = nm.A, nm.B[:, 0], nm.H[:, 0]
    e = expm(aug * 0.01)
    assert np.allclose(model.Ad, e[:n, :n], rtol=1e-12, atol=1e-14)
    assert np.allclose(model.Bd[:, 0], e[:n, n]) and np.allclose(model.Ed, e[:n, n + 1])
    x, u, f_road = np.array([30.0, 29.5, 0.01]), 120.0, 150.0
    xdot = nm.A @ x + nm.B[:, 0] * u + nm.H[:, 0] * f_road
    k, c = nm.parameters["k_ds"], nm.parameters["c_ds"]
    assert model.evaluate("T_ds", x, u, f_road) == pytest.approx(k * x[2] + c * (x[0] - x[1]))
    assert model.evaluate("a_veh", x, u, f_road) == pytest.approx(0.297 * xdot[1])
    assert model.evaluate("w_mot", x, u, f_road) == pytest.approx(3.87 * x[0])
    with pytest.raises(ParameterError, match="unknown output 'a_vehh'.*a_veh"):
        model.output("a_vehh")


def test_unconstrained_qp_is_the_closed_form_and_solvers_agree(model):
    p_args = (np.array([28.0, 28.0, -0.002]), [10.0], 150.0, [0.2, 20.0])
    first = {}
    for solver in ("daqp", "qpoases"):
        mpc = _mpc(model, solver=solver, u_bounds=(-1e4, 1e4), du_max=1e5, soft=(), soft_rate=())
        p = mpc.parameter(*p_args)
        z, ok = mpc.solve(p)
        assert ok
        z_star = -np.linalg.solve(mpc.H, mpc.G @ p + mpc.g0)
        assert np.allclose(z, z_star, rtol=1e-6, atol=1e-6)
        first[solver] = z[0]
    assert first["daqp"] == pytest.approx(first["qpoases"], abs=1e-6)


def test_ipopt_on_the_linear_model_gives_the_qp_first_control(model):
    lin = _mpc(model)
    nl = NonlinearMPC(
        model, 20, lin.track, rate_weights=lin.rate_weights, du_weight=lin.R,
        u_bounds=(-444.0, 444.0), du_max=200.0, soft=[("dtheta_ds", -0.3, 0.3)],
        soft_rate=[("a_veh", -40.0, 40.0)],
    )  # fmt: skip
    x = np.array([28.0, 28.0, -0.002])
    for ref in ([1.5, 200.0], [-0.4, 0.0]):
        u_qp = lin.step(x, [10.0], 150.0, ref)
        u_nl = nl.step(x, [10.0], 150.0, ref)
        assert u_nl[0] == pytest.approx(u_qp[0], abs=1e-4)
    assert lin.fallbacks == nl.fallbacks == 0


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"horizon": 0}, "horizon: must be >= 1"),
        ({"horizon": 2.5}, "horizon: must be a positive integer"),
        ({"horizon": True}, "horizon: must be a positive integer"),
        ({"horizon": 5000}, "horizon: 5000 steps is beyond"),
        ({"u_bounds": (10.0, -10.0)}, "u_bounds: lower bound above upper"),
        ({"u_bounds": (np.nan, 10.0)}, "u_bounds: bounds must not be NaN"),
        ({"du_max": 0.0}, "du_max: must be > 0"),
        ({"soft": [("dtheta_ds", 0.3, -0.3)]}, r"soft\[dtheta_ds\]: lower bound above"),
        ({"soft": [("twist", -1, 1)]}, "unknown output 'twist'"),
        ({"du_weight": -1.0}, "du_weight: must be >= 0"),
        ({"du_weight": np.nan}, "du_weight: must be finite"),
        ({"rate_weights": {"a_veh": -1.0}}, r"rate_weights\[a_veh\]: must be >= 0"),
        ({"track": {"a_veh": np.nan}}, r"track\[a_veh\]: must be finite"),
        ({"soft_penalty": (0.0, 0.0)}, "soft_penalty: at least one"),
        ({"solver": "qpoasis"}, "solver: unknown conic solver 'qpoasis'.*qpoases"),
    ],
)
def test_bad_input_is_refused_before_any_solve(model, monkeypatch, kw, match):
    import ems.mpc.linear as linear

    monkeypatch.setattr(linear.LinearMPC, "_build", lambda self: pytest.fail("built"))
    args = {"horizon": 20, "track": {"a_veh": 1.0}}
    args.update({k: kw.pop(k) for k in ("horizon", "track") if k in kw})
    with pytest.raises(ParameterError, match=match):
        _mpc_kw = dict(u_bounds=(-444.0, 444.0), du_max=200.0)
        _mpc_kw.update(kw)
        LinearMPC(model, args["horizon"], args["track"], **_mpc_kw)


def test_non_psd_weight_matrix_is_refused(vehicle):
    from ems.mpc.checks import check_weight

    with pytest.raises(ParameterError, match="du_weight: .*positive semidefinite"):
        check_weight("du_weight", np.array([[1.0, 2.0], [2.0, 1.0]]))
    with pytest.raises(ParameterError, match="symmetric"):
        check_weight("Q", np.array([[1.0, 0.5], [0.0, 1.0]]))
    assert check_weight("Q", np.eye(2)).shape == (2, 2)


def test_infeasible_step_falls_back_to_the_shifted_plan_never_nan(model):
    mpc = _mpc(model, u_bounds=(-100.0, 100.0), du_max=5.0)
    x = np.array([28.0, 28.0, 0.0])
    u = mpc.step(x, [50.0], 150.0, [1.0, 100.0])  # a normal step: a plan to shift
    assert mpc.fallbacks == 0
    plan = mpc._z.copy()
    # the previous torque far above the bound, the rate limit too slow to come back: no input
    # sequence satisfies the hard bounds -> fallback, counted, finite, within the bounds
    u = mpc.step(x, [300.0], 150.0, [1.0, 100.0])
    assert mpc.fallbacks == 1
    assert np.all(np.isfinite(u)) and -100.0 <= u[0] <= 100.0
    assert np.allclose(mpc._z[: mpc.n_du - 1], plan[1 : mpc.n_du])  # the plan shifted once
    with pytest.raises(ParameterError, match="non-finite"):
        mpc.step(x * np.nan, [0.0], 150.0, [1.0, 100.0])


def test_kalman_estimates_the_twist_from_two_noisy_speeds(vehicle, model):
    rng = np.random.default_rng(1)
    kf = SteadyKalman(model, ("w_mot", "w_wh"), (0.044, 0.05))
    x = np.array([28.0, 28.0, 0.0])
    kf.reset(x + np.array([1.0, -1.0, 0.05]), 0.0)
    C = np.array([model.output("w_mot")[0], model.output("w_wh")[0]])
    errs, road_errs = [], []
    for k in range(600):
        u = 150.0 if 50 <= k < 200 else 0.0
        road = float(vehicle.road_load.force(0.297 * x[1]))
        xh, lh = kf.update(C @ x + rng.normal(0.0, [0.044, 0.05]))
        errs.append(xh[2] - x[2])
        road_errs.append(lh - road)
        kf.predict([u])
        x = model.step(x, u, road)
    errs = np.abs(np.array(errs))
    assert errs[0] > 0.02  # it started wrong
    twist_qs = 150.0 * 3.87 / vehicle.numeric.parameters["k_ds"]
    assert np.sqrt(np.mean(errs[100:] ** 2)) < 0.01 * twist_qs  # < 1 % of the tip-in twist
    # the road force estimated too, unbiased, within its stationary standard deviation
    road_errs = np.array(road_errs[400:])
    assert abs(np.mean(road_errs)) < 0.5 * kf.std()[-1]
    assert np.sqrt(np.mean(road_errs**2)) < 1.5 * kf.std()[-1]
    with pytest.raises(ParameterError, match="noise_std"):
        SteadyKalman(model, ("w_mot", "w_wh"), (0.0, 0.05))


def test_another_qp_function_can_be_bound_and_a_wrong_one_is_refused(model):
    import casadi as ca

    mpc = _mpc(model)
    x = np.array([28.0, 28.0, -0.002])
    u_ref = mpc.step(x, [10.0], 150.0, [1.5, 200.0])
    twin = _mpc(model)
    twin.use_qp_function(mpc.qp_function)  # same signature: same control
    assert twin.step(x, [10.0], 150.0, [1.5, 200.0])[0] == pytest.approx(u_ref[0], abs=1e-9)
    p = ca.MX.sym("p", 3)
    with pytest.raises(ParameterError, match="use_qp_function: expected"):
        twin.use_qp_function(ca.Function("f", [p], [p]))


def test_qpoases_banner_stays_off_standard_output(model, capfd):
    _mpc(model, solver="qpoases")
    out, _ = capfd.readouterr()
    assert "qpOASES" not in out


def test_inter_sample_jerk_rows_are_the_exact_response(vehicle, model):
    """The soft jerk rows with ``rate_substeps = 2`` are the acceleration differences of the
    exact continuous response at the sample midpoints (checked against a fine simulation)."""
    mpc = LinearMPC(
        model, 5, {"a_veh": 1.0}, u_bounds=(-444.0, 444.0), du_max=200.0,
        soft_rate=[("a_veh", -30.0, 30.0)], rate_substeps=2,
    )  # fmt: skip
    rng = np.random.default_rng(3)
    x0, u_prev, road = np.array([28.0, 27.9, 0.01]), 20.0, 150.0
    du = rng.uniform(-50.0, 50.0, 5)
    p = mpc.parameter(x0, [u_prev], road, [1.0])
    z = np.concatenate([du, [0.0]])
    rows = slice(5, None, 2)  # after the 5 input rows: the "+ s >= lo" row of each value
    predicted = mpc.Ac[rows] @ z - mpc.La[rows] @ p
    nm = vehicle.numeric
    fine = discretize(nm, 0.005)  # exact half-sample steps
    # acceleration at t_k, t_k + dt/2, t_k+1 with u_k held over [t_k, t_k+1)
    x, u, exact = x0.copy(), u_prev, []
    for k in range(5):
        u += du[k]
        pts = [fine.evaluate("a_veh", x, u, road)]
        for _ in range(2):
            x = fine.step(x, u, road)
            pts.append(fine.evaluate("a_veh", x, u, road))
        exact.extend(np.diff(pts) / 0.005)
    assert np.allclose(predicted, exact, rtol=1e-9, atol=1e-9)


def test_time_varying_kalman_starts_faster_and_tends_to_the_stationary_gain(vehicle, model):
    from ems.mpc.kalman import TimeVaryingKalman

    C = np.array([model.output("w_mot")[0], model.output("w_wh")[0]])
    runs = {}
    for cls in (SteadyKalman, TimeVaryingKalman):
        rng = np.random.default_rng(2)
        kf = cls(model, ("w_mot", "w_wh"), (0.044, 0.05))
        x = np.array([28.0, 28.0, 0.0])
        kf.reset(x + np.array([1.0, -1.0, 0.05]), 0.0)
        road_err = []
        for _ in range(400):
            road = float(vehicle.road_load.force(0.297 * x[1]))
            xh, lh = kf.update(C @ x + rng.normal(0.0, [0.044, 0.05]))
            road_err.append(abs(lh - road))
            kf.predict([0.0])
            x = model.step(x, 0.0, road)
        runs[cls.__name__] = (np.array(road_err), kf)
    steady, tv = runs["SteadyKalman"], runs["TimeVaryingKalman"]
    # the road force (the slowest estimate) is found much sooner from the wide covariance
    assert np.mean(tv[0][20:100]) < 0.5 * np.mean(steady[0][20:100])
    assert np.allclose(tv[1].K, steady[1].K_steady, rtol=0.05, atol=1e-6)
    with pytest.raises(ParameterError, match="initial_std"):
        TimeVaryingKalman(model, initial_std=[1.0, 1.0])


def test_a_solver_returning_nan_falls_back_and_the_torque_stays_finite(model):
    mpc = _mpc(model)
    x = np.array([28.0, 28.0, 0.0])
    u1 = mpc.step(x, [50.0], 150.0, [1.0, 100.0])
    mpc._eval = lambda: mpc._z_out.fill(np.nan)  # a solver that fails silently
    for _ in range(3):
        u = mpc.step(x, u1, 150.0, [1.0, 100.0])
        assert np.all(np.isfinite(u)) and abs(u[0] - u1[0]) <= 200.0 + 1e-9
        u1 = u
    assert mpc.fallbacks == 3


def test_compiled_qp_gives_the_same_closed_loop_steps(model, tmp_path, monkeypatch):
    monkeypatch.setenv("DRIVELINES_CODEGEN_DIR", str(tmp_path))
    plain, gen = _mpc(model), _mpc(model)
    res = gen.compile_qp()
    assert res.compiled and gen.codegen is res and gen.qp_function is res.function
    x, u = np.array([28.0, 28.0, 0.0]), 0.0
    for k in range(30):  # a tip-in: the soft jerk bound is active in the first steps
        ref = [1.5 if k >= 3 else 0.0, 200.0 if k >= 3 else 0.0]
        u_plain = plain.step(x, [u], 150.0, ref)
        u_gen = gen.step(x, [u], 150.0, ref)
        assert u_gen == pytest.approx(u_plain, abs=1e-7)
        u = float(u_plain[0])
        x = model.Ad @ x + model.Bd[:, 0] * u + model.Ed * 150.0
    qp = _mpc(model, solver="qpoases").compile_qp()  # not generatable: kept, with the reason
    assert not qp.compiled and "cannot be code-generated" in qp.note
