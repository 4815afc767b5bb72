"""The generic DP solver against brute-force enumeration, its own invariants, and its numba
backend against the numpy reference."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from drivelines.errors import InfeasibleError, ParameterError
from ems.dp.grid import DPProblem, solve


def brute_force(x0, controls, n_steps, step, cost, final_ok, state_ok=lambda x: True):
    best = None
    for us in itertools.product(controls, repeat=n_steps):
        x, c, ok = tuple(x0), 0.0, True
        for k, u in enumerate(us):
            c += cost(x, u, k)
            x = step(x, u, k)
            if not state_ok(x):
                ok = False
                break
        if ok and final_ok(x) and (best is None or c < best[0] - 1e-12):
            best = (c, us, x)
    return best


def test_one_dimensional_matches_brute_force():
    n = 8
    rng = np.random.default_rng(3)
    w = rng.uniform(0.5, 1.5, n)

    def model(x, u, k):
        (x0,), (u0,) = x, u
        return (x0 + 0.37 * u0,), w[k] * u0**2 + 0.05 * x0**2, np.zeros((), bool)

    prob = DPProblem(
        [np.linspace(0, 8, 801)], [np.array([-1.0, 0.0, 1.0, 2.0])], n, model, [(4.9, 5.1)]
    )
    sol = solve(prob, [1.0])
    ref = brute_force(
        (1.0,),
        [-1, 0, 1, 2],
        n,
        lambda x, u, k: (x[0] + 0.37 * u,),
        lambda x, u, k: w[k] * u * u + 0.05 * x[0] ** 2,
        lambda x: 4.9 - 1e-9 <= x[0] <= 5.1 + 1e-9,
    )
    assert sol.total_cost == pytest.approx(ref[0], rel=1e-9)
    np.testing.assert_allclose(sol.controls[:, 0], ref[1])
    assert 4.9 <= sol.states[-1, 0] <= 5.1
    assert sol.cost_to_go0 == pytest.approx(sol.total_cost, rel=1e-5)


def test_two_states_with_a_discrete_axis_match_brute_force():
    """A toy 'SOC + engine speed' problem: speed shifts by one grid step, energy must return."""
    n = 8
    demand = np.array([1.0, 2.0, 0.5, 1.5, 1.0, 0.0, 2.0, 1.0])
    speeds = np.array([0.0, 1.0, 2.0, 3.0])
    power = {0.0: 0.0, 1.0: 0.0, 2.0: 2.0, 3.0: 3.5}
    fuel = {0.0: 0.0, 1.0: 0.1, 2.0: 1.0, 3.0: 1.6}

    def model(x, u, k):
        e, s = x
        (ds,) = u
        s_next = s + ds
        idx = np.clip(s_next, 0, 3).astype(int)
        p = np.array([power[v] for v in speeds])[idx]
        f = np.array([fuel[v] for v in speeds])[idx]
        return (e + (p - demand[k]), s_next), f + 0 * e, (s_next < 0) | (s_next > 3)

    prob = DPProblem(
        [np.linspace(0, 10, 201), speeds],
        [np.array([-1.0, 0.0, 1.0])],
        n,
        model,
        [(4.99, 6.01), (0, 0)],
        discrete=[False, True],
    )
    sol = solve(prob, [6.0, 0.0])

    def step(x, u, k):
        s = x[1] + u
        return (x[0] + power.get(s, 0.0) - demand[k], s)

    ref = brute_force(
        (6.0, 0.0),
        [-1, 0, 1],
        n,
        step,
        lambda x, u, k: fuel.get(x[1] + u, 0.0),
        lambda x: 4.99 <= x[0] <= 6.01 and x[1] == 0,
        lambda x: 0 <= x[0] <= 10 and 0 <= x[1] <= 3,
    )
    assert sol.total_cost == pytest.approx(ref[0], rel=1e-9)
    assert sol.states[-1, 1] == 0 and 4.99 <= sol.states[-1, 0] <= 6.01


def test_final_window_without_a_grid_node_is_rejected():
    model = lambda x, u, k: ((x[0] + u[0],), 0 * x[0], np.zeros((), bool))  # noqa: E731
    with pytest.raises(
        ParameterError,
        match=r"final window \[1.24, 1.26\] of state 0 contains "
        r"no grid node",
    ):
        DPProblem([np.linspace(0, 10, 11)], [np.array([0.0, 0.25])], 4, model, [(1.24, 1.26)])


def test_final_state_between_nodes_inside_the_window():
    """The level-set interpolation accepts final states between nodes near the window."""

    def model(x, u, k):
        (x0,), (u0,) = x, u
        return (x0 + u0,), np.abs(u0) + 0 * x0, np.zeros((), bool)

    prob = DPProblem([np.linspace(0, 10, 11)], [np.array([0.0, 0.3, 0.5])], 4, model, [(0.9, 1.1)])
    sol = solve(prob, [0.0])
    assert 0.9 - 1e-9 <= sol.states[-1, 0] <= 1.1 + 1e-9
    assert sol.total_cost == pytest.approx(sol.states[-1, 0])


def test_unreachable_final_window_raises_with_where():
    def model(x, u, k):
        (x0,), (u0,) = x, u
        return (x0 + u0,), u0**2 + 0 * x0, np.zeros((), bool)

    prob = DPProblem(
        [np.linspace(0, 10, 101)],
        [np.array([-1.0, 0.0, 1.0])],
        3,
        model,
        [(9.0, 10.0)],
        state_names=["soc"],
    )
    with pytest.raises(
        InfeasibleError,
        match=r"soc in \[9, 10\]\) is unreachable from x0 = "
        r"\(1\).*horizon",
    ):
        solve(prob, [1.0])


def test_infeasible_controls_are_never_used():
    def model(x, u, k):
        (x0,), (u0,) = x, u
        return (x0 + u0,), -u0 + 0 * x0, np.broadcast_to((u0 > 0.5) & (k % 2 == 0), u0.shape)

    prob = DPProblem([np.linspace(0, 10, 101)], [np.array([0.0, 1.0])], 6, model, [None])
    sol = solve(prob, [0.0])
    assert np.all(sol.controls[0::2, 0] == 0.0) and np.all(sol.controls[1::2, 0] == 1.0)


def test_bad_problem_definitions():
    model = lambda x, u, k: (x, 0 * x[0], np.zeros((), bool))  # noqa: E731
    with pytest.raises(ParameterError, match="strictly increasing"):
        DPProblem([np.array([0.0, 0.0, 1.0])], [np.array([0.0])], 3, model, [None])
    with pytest.raises(ParameterError, match="final_bounds needs one entry per state"):
        DPProblem([np.linspace(0, 1, 5)], [np.array([0.0])], 3, model, [])
    prob = DPProblem([np.linspace(0, 1, 5)], [np.array([0.0])], 3, model, [None])
    with pytest.raises(ParameterError, match="outside its grid"):
        solve(prob, [2.0])


# --- backends, interpolation corners, discrete + continuous mixes --------------------------


def _affine_problem(grids, discrete, n_steps, seed):
    """States on ``grids`` (a discrete axis cycles through its nodes); controls move the
    continuous states off the nodes; stage cost affine in the state, so every cost-to-go is
    affine along the continuous axes and multilinear interpolation is exact: the DP must match
    brute force exactly while it exercises every interpolation corner."""
    rng = np.random.default_rng(seed)
    n = len(grids)
    moves = [np.array([-0.37, 0.0, 0.61]) if not d else np.array([0.0]) for d in discrete]
    grad = rng.uniform(0.2, 1.0, n)
    ucost = rng.uniform(0.0, 1.0, 3)
    u_grid = [np.arange(3.0)]

    def model(x, u, k):
        (j,) = u
        ji = j.astype(int)
        nxt = []
        for a in range(n):
            if discrete[a]:
                g = grids[a]
                # cycle to the next node, or stay, depending on the control
                idx = np.searchsorted(g, x[a])
                nxt.append(g[np.minimum(idx + (ji == 2), g.size - 1)] + 0 * x[a])
            else:
                nxt.append(x[a] + moves[a][ji] * (1 + 0.1 * k))
        cost = ucost[ji] + sum(grad[a] * x[a] for a in range(n))
        return tuple(nxt), cost, np.zeros((), bool)

    def step(x, u, k):
        out = []
        for a in range(n):
            if discrete[a]:
                g = grids[a]
                idx = int(np.searchsorted(g, x[a]))
                out.append(float(g[min(idx + (u == 2), g.size - 1)]))
            else:
                out.append(x[a] + moves[a][u] * (1 + 0.1 * k))
        return tuple(out)

    def cost(x, u, k):
        return ucost[u] + sum(grad[a] * x[a] for a in range(n))

    def state_ok(x):
        return all(g[0] - 1e-9 <= v <= g[-1] + 1e-9 for g, v in zip(grids, x, strict=True))

    prob = DPProblem(grids, u_grid, n_steps, model, [None] * n, discrete=discrete)
    return prob, step, cost, state_ok


@pytest.mark.parametrize(
    "discrete", [[False, False], [False, False, True], [True, False, False], [False, True]]
)
def test_continuous_and_discrete_mixes_match_brute_force(discrete):
    """Multilinear corners on 2 continuous axes (non-uniform grid on one), with and without a
    discrete axis in various positions."""
    grids = []
    for a, d in enumerate(discrete):
        if d:
            grids.append(np.array([0.0, 1.0, 2.5]))
        elif a % 2:
            grids.append(np.concatenate([np.linspace(0, 3, 13), [3.4, 4.1, 5.0, 6.2]]))
        else:
            grids.append(np.linspace(0, 6, 25))
    n_steps = 5
    prob, step, cost, state_ok = _affine_problem(grids, discrete, n_steps, seed=len(discrete))
    x0 = tuple(2.0 if not d else 0.0 for d in discrete)
    ref = brute_force(x0, [0, 1, 2], n_steps, step, cost, lambda x: True, state_ok)
    sol = solve(prob, list(x0))
    assert sol.total_cost == pytest.approx(ref[0], rel=1e-9)
    assert sol.cost_to_go0 == pytest.approx(ref[0], rel=1e-6)
    np.testing.assert_allclose(sol.states[-1], ref[2], atol=1e-9)


def _random_problem(seed=0, discrete_axis=False, n_steps=12):
    """A mid-size random problem: 2 continuous states (one non-uniform grid), optionally a
    discrete one, 2 control dimensions, nonlinear dynamics and cost, infeasible regions, final
    bounds on every state."""
    rng = np.random.default_rng(seed)
    gx = np.linspace(-1.0, 1.0, 41)
    gy = np.sort(np.concatenate([[-1.0, 1.0], rng.uniform(-1, 1, 35)]))
    grids = [gx, gy] + ([np.array([0.0, 1.0, 2.0, 3.0])] if discrete_axis else [])
    demand = rng.uniform(-0.1, 0.1, n_steps)

    def model(x, u, k):
        u1, u2 = u
        px, py = x[0], x[1]
        nx = px + 0.13 * u1 - 0.05 * py + demand[k]
        ny = py + 0.11 * u2 * (1 + 0.3 * np.sin(3 * px))
        cost = u1**2 + 0.5 * u2**2 + 0.2 * (px - 0.3) ** 2 + 0.1 * np.cos(2 * py) * u1
        bad = (px + py > 1.6) & (u1 > 0)
        nxt = [nx, ny]
        if discrete_axis:
            m = x[2]
            nm = np.clip(m + np.sign(u1), 0, 3)
            nxt.append(nm + 0 * px)
            cost = cost + 0.3 * nm
        return tuple(nxt), cost, bad

    final = [(-0.2, 0.2), (-0.3, 0.25)] + ([(0.0, 1.0)] if discrete_axis else [])
    prob = DPProblem(
        grids,
        [np.array([-1.0, 0.0, 1.0]), np.array([-1.0, -0.3, 0.4, 1.0])],
        n_steps,
        model,
        final,
        discrete=[False, False] + [True] * discrete_axis,
    )
    x0 = [0.55, -0.4] + ([2.0] if discrete_axis else [])
    return prob, x0


def _backend_problems():
    out = {}
    for name, factory in [
        ("random", lambda: _random_problem(1)),
        ("random+discrete", lambda: _random_problem(2, True)),
        (
            "affine-3",
            lambda: (
                _affine_problem(
                    [np.linspace(0, 6, 25), np.linspace(0, 5, 11), np.array([0.0, 1.0, 2.5])],
                    [False, False, True],
                    5,
                    3,
                )[0],
                [2.0, 2.0, 0.0],
            ),
        ),
    ]:
        out[name] = factory
    return out


@pytest.mark.parametrize(
    "name",
    [
        "brute-1d",
        "brute-discrete",
        "nonuniform+discrete",
        "random",
        "random+discrete",
        "affine-3",
        "generic-line",
        "all-discrete",
    ],
)
def test_numba_and_numpy_backends_agree(name):
    pytest.importorskip("numba")
    problems = _backend_problems()
    if name == "brute-1d":
        rng = np.random.default_rng(3)
        w = rng.uniform(0.5, 1.5, 8)
        prob = DPProblem(
            [np.linspace(0, 8, 801)],
            [np.array([-1.0, 0.0, 1.0, 2.0])],
            8,
            lambda x, u, k: (
                (x[0] + 0.37 * u[0],),
                w[k] * u[0] ** 2 + 0.05 * x[0] ** 2,
                np.zeros((), bool),
            ),
            [(4.9, 5.1)],
        )
        x0 = [1.0]
    elif name in ("brute-discrete", "nonuniform+discrete"):
        demand = np.array([1.0, 2.0, 0.5, 1.5, 1.0, 0.0, 2.0, 1.0])
        power = np.array([0.0, 0.0, 2.0, 3.5])
        fuel = np.array([0.0, 0.1, 1.0, 1.6])

        def model(x, u, k):
            s_next = x[1] + u[0]
            idx = np.clip(s_next, 0, 3).astype(int)
            return (
                (x[0] + (power[idx] - demand[k]), s_next),
                fuel[idx] + 0 * x[0],
                (s_next < 0) | (s_next > 3),
            )

        energy = np.linspace(0, 10, 201)
        if name == "nonuniform+discrete":  # a non-uniform grid: the searched locate
            energy = np.concatenate([np.linspace(0, 4, 41)[:-1], np.linspace(4, 10, 97)])
        prob = DPProblem(
            [energy, np.array([0.0, 1.0, 2.0, 3.0])],
            [np.array([-1.0, 0.0, 1.0])],
            8,
            model,
            [(4.99, 6.01), (0, 0)],
            discrete=[False, True],
        )
        x0 = [6.0, 0.0]
    elif name == "generic-line":
        # the discrete next state varies along the continuous axis: the kernel's generic path
        def model(x, u, k):
            e, s = x
            raw = s + u[0] - (e > 7.0)
            s_next = np.clip(raw, 0.0, 2.0)
            return (
                (e + 0.6 * s_next - 0.65 + 0.05 * u[0], s_next),
                0.4 * s_next**2 + 0.01 * e,
                raw > 2.0,
            )

        prob = DPProblem(
            [np.linspace(0, 10, 101), np.array([0.0, 1.0, 2.0])],
            [np.array([-1.0, 0.0, 1.0])],
            10,
            model,
            [(5.0, 6.0), None],
            discrete=[False, True],
        )
        x0 = [6.2, 1.0]
    elif name == "all-discrete":

        def model(x, u, k):
            a, b = x
            return (
                (np.clip(a + u[0], 0, 4) + 0 * b, np.clip(b + u[1], 0, 2) + 0 * a),
                (a - 2) ** 2 + 0.5 * b * u[1] ** 2 + 0.1 * k * u[0] ** 2,
                (a + u[0] < 0) | (b + u[1] > 2),
            )

        prob = DPProblem(
            [np.arange(5.0), np.arange(3.0)],
            [np.array([-1.0, 0.0, 1.0]), np.array([-1.0, 0.0, 1.0])],
            6,
            model,
            [(1.0, 3.0), (0.0, 0.0)],
            discrete=[True, True],
        )
        x0 = [4.0, 2.0]
    else:
        prob, x0 = problems[name]()
    ref = solve(prob, x0, backend="numpy")
    fast = solve(prob, x0, backend="numba")
    assert fast.total_cost == pytest.approx(ref.total_cost, rel=1e-9)
    assert fast.cost_to_go0 == pytest.approx(ref.cost_to_go0, rel=1e-9)
    np.testing.assert_array_equal(fast.controls, ref.controls)
    np.testing.assert_allclose(fast.states, ref.states, rtol=1e-12, atol=1e-12)
    assert fast.evaluations == ref.evaluations


def test_auto_backend_and_bad_backend(monkeypatch):
    prob, x0 = _random_problem(4, n_steps=4)
    ref = solve(prob, x0, backend="numpy")
    import ems.dp.problem as dp_module  # where the backend is chosen

    monkeypatch.setattr(dp_module, "numba_available", lambda: False)
    assert dp_module._resolve_backend("auto") == "numpy"
    np.testing.assert_array_equal(solve(prob, x0).controls, ref.controls)
    with pytest.raises(ParameterError, match="needs the numba package"):
        solve(prob, x0, backend="numba")
    with pytest.raises(ParameterError, match="backend must be one of"):
        solve(prob, x0, backend="cuda")


@pytest.mark.parametrize("backend", ["auto", "numpy"])
def test_model_outputs_may_be_views_and_nan_is_outside(backend):
    """Broadcast, broadcast_to and transposed model outputs give the same solution as plain
    arrays; a NaN next state counts as out of the grid (never chosen)."""

    def make(kind):
        def model(x, u, k):
            e, s = x
            (d,) = u
            full = np.broadcast_shapes(e.shape, s.shape, d.shape)
            s_next = s + d
            e_next = e + 0.5 * s_next - 0.45
            if kind == "transposed":  # (nu, n_e, n_s) with the e axis contiguous
                e_next = np.ascontiguousarray(
                    np.broadcast_to(e_next, full).transpose(0, 2, 1)
                ).transpose(0, 2, 1)
            elif kind == "broadcast_to":
                e_next = np.broadcast_to(e_next, full)
            if kind == "nan":
                e_next = np.where((d > 0) & (k == 1), np.nan, e_next)
            cost = 0.5 * s_next**2 + 0 * e
            if kind != "plain":
                cost = np.broadcast_to(
                    0.5 * s_next**2 + 0 * d, np.broadcast_shapes(s_next.shape, d.shape)
                )
            return (e_next, s_next), cost, (s_next < 0) | (s_next > 2)

        return model

    grids = [np.linspace(0, 6, 61), np.array([0.0, 1.0, 2.0])]
    sols = {}
    for kind in ["plain", "transposed", "broadcast_to", "nan"]:
        prob = DPProblem(
            grids,
            [np.array([-1.0, 0.0, 1.0])],
            6,
            make(kind),
            [(2.0, 3.0), (0, 0)],
            discrete=[False, True],
        )
        sols[kind] = solve(prob, [2.5, 0.0], backend=backend)
    for kind in ["transposed", "broadcast_to"]:
        assert sols[kind].total_cost == pytest.approx(sols["plain"].total_cost, rel=1e-12)
        np.testing.assert_array_equal(sols[kind].controls, sols["plain"].controls)
    assert sols["nan"].controls[1, 0] != 1.0


def test_model_output_of_a_wrong_shape_is_rejected():
    def model(x, u, k):
        return (x[0][..., None] + u[0][..., None],), 0 * x[0], np.zeros((), bool)

    prob = DPProblem([np.linspace(0, 1, 11)], [np.array([0.0, 0.1])], 2, model, [None])
    for backend in ["auto", "numpy"]:
        with pytest.raises((ParameterError, ValueError, IndexError)):
            solve(prob, [0.5], backend=backend)


def test_benchmark_script_runs_on_a_short_cycle():
    import json
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_dp.py"
    out = subprocess.run(
        [sys.executable, str(script), "--cycle-steps", "50", "--repeat", "1", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["fuel_agrees_0.5pct"]
    assert result["problem"]["steps"] > 50 and result["ours"]["evaluations_per_s"] > 0


@pytest.mark.parametrize("name", ["random+discrete", "affine-3"])
def test_overlapped_model_calls_give_the_same_solution(name):
    """numba backend: the model of stage k-1 evaluated on a worker thread while the kernel of
    stage k runs gives the very same solution; the model still sees every stage once."""
    pytest.importorskip("numba")
    prob, x0 = _backend_problems()[name]()
    seen = []
    inner = prob.model

    def counting(x, u, k):
        if np.shape(x[0])[1:] == prob.grid_shape[:1] + (1,) * (len(prob.grid_shape) - 1):
            seen.append(k)  # a backward-pass call (on the grid)
        return inner(x, u, k)

    prob.model = counting
    plain = solve(prob, x0, backend="numba", overlap=False)
    seen.clear()
    overlapped = solve(prob, x0, backend="numba", overlap=True)
    assert sorted(seen) == list(range(prob.n_steps))
    assert overlapped.total_cost == plain.total_cost
    np.testing.assert_array_equal(overlapped.controls, plain.controls)
    np.testing.assert_array_equal(overlapped.states, plain.states)


def test_an_error_in_an_overlapped_model_call_reaches_the_caller():
    pytest.importorskip("numba")
    prob, x0 = _random_problem(1)
    inner = prob.model

    def failing(x, u, k):
        if k == 1 and np.size(x[0]) > 1:
            raise ParameterError("model failed at stage 1")
        return inner(x, u, k)

    prob.model = failing
    with pytest.raises(ParameterError, match="model failed at stage 1"):
        solve(prob, x0, backend="numba", overlap=True)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
@pytest.mark.parametrize("name", ["random+discrete", "affine-3"])
def test_tables_recomputed_in_segments_give_the_same_solution(backend, name):
    """A table budget below the problem's tables: checkpoints + recomputed segments give the
    very same solution as keeping every stage (segment lengths 1, 2 and 3 stages)."""
    if backend == "numba":
        pytest.importorskip("numba")
    prob, x0 = _backend_problems()[name]()
    ref = solve(prob, x0, backend=backend)
    assert ref.segments == 1
    per_stage = 2 * int(np.prod(prob.grid_shape)) * 4
    for seg in (1, 2, 3):
        sol = solve(prob, x0, backend=backend, max_table_bytes=(seg + 1) * per_stage)
        assert sol.segments == -(-prob.n_steps // seg) > 1
        assert sol.total_cost == ref.total_cost and sol.cost_to_go0 == ref.cost_to_go0
        np.testing.assert_array_equal(sol.controls, ref.controls)
        np.testing.assert_array_equal(sol.states, ref.states)


def test_segmented_tables_report_an_unreachable_window_alike():
    """The infeasibility message reads every stage's level set: segmented tables give the
    same one."""
    prob = DPProblem(
        [np.linspace(0.0, 10.0, 101)],
        [np.array([-0.5, 0.0, 0.5])],
        6,
        lambda x, u, k: ((x[0] + u[0],), u[0] ** 2 + 0 * x[0], np.zeros((), bool)),
        [(8.0, 9.0)],
    )
    messages = []
    for budget in (None, 3 * 2 * 101 * 4):
        with pytest.raises(InfeasibleError, match="unreachable") as err:
            solve(prob, [1.0], max_table_bytes=budget)
        messages.append(str(err.value))
    assert messages[0] == messages[1]
    # and reachable from a later start: the same solution either way
    sols = [solve(prob, [6.0], max_table_bytes=b) for b in (None, 3 * 2 * 101 * 4)]
    assert sols[1].segments == 3
    np.testing.assert_array_equal(sols[0].controls, sols[1].controls)


@pytest.mark.parametrize("budget", [0, -5, 1.5, "1GB"])
def test_a_bad_table_budget_is_rejected(budget):
    prob, x0 = _random_problem(1, n_steps=3)
    with pytest.raises(ParameterError, match="max_table_bytes must be a positive integer"):
        solve(prob, x0, max_table_bytes=budget)
