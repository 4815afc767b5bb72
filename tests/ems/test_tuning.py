"""NSGA-II tuning of ECMS / R-ECMS (ems.tuning): settings, batch evaluation, selection rule,
checkpoints, executors and the ``ems tune`` command. Short cycle pieces and small populations
keep it fast."""

from __future__ import annotations

import functools
import json
import re
import warnings
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

pytest.importorskip("pymoo")

from _shared import loopback_dask_client, run_cli  # noqa: E402
from drivelines.cycles import load_cycle  # noqa: E402
from drivelines.errors import DrivelineError, ParameterError  # noqa: E402
from drivelines.vehicle import get_vehicle  # noqa: E402
from ems import cli  # noqa: E402
from ems.strategies import ECMS, RECMS, EnergyProblem, simulate  # noqa: E402
from ems.tuning import (  # noqa: E402
    Archive,
    TuneSettings,
    box_statistics,
    evaluation,  # the module tune() evaluates through (patched below)
    pareto_mask,
    select_parameters,
    tune,
)
from ems.tuning import nsga as tuning  # noqa: E402

SMALL = dict(pop=8, progress=False, check_cycles=())
# tiny populations on short cycles rarely sustain the charge with the median set
pytestmark = pytest.mark.filterwarnings("ignore:.*the chosen set ends:RuntimeWarning")


@pytest.fixture(scope="module")
def vehicle():
    return get_vehicle("bevx")


@pytest.fixture(scope="module")
def short_cycles():
    return [
        load_cycle("udds").segment(0, 300, name="udds300"),
        load_cycle("hwfet").segment(0, 200, name="hwfet200"),
    ]


def _same_archives(a, b):
    assert list(a.archives) == list(b.archives)
    for c in a.archives:
        x, y = a.archives[c], b.archives[c]
        np.testing.assert_array_equal(x.X, y.X)
        np.testing.assert_array_equal(x.fuel_g, y.fuel_g)
        np.testing.assert_array_equal(x.soc_deviation_pct, y.soc_deviation_pct)
        np.testing.assert_array_equal(x.engine_starts, y.engine_starts)
        np.testing.assert_array_equal(x.generation, y.generation)
    assert a.parameters == b.parameters


# ---- the population is one batch run --------------------------------------------------------
@pytest.mark.parametrize("strategy", ["recms", "ecms"])
def test_batch_evaluation_equals_member_by_member_runs(vehicle, short_cycles, strategy):
    problem = EnergyProblem(vehicle, short_cycles[0])
    rng = np.random.default_rng(3)
    lo, hi = np.array(list(tuning.DEFAULT_BOUNDS[strategy].values())).T
    X = lo + (hi - lo) * rng.random((6, lo.size))
    batch = tuning.evaluate_population(problem, strategy, X)
    reference = tuning.evaluate_population(problem, strategy, X, backend="numpy")
    for i, x in enumerate(X):
        single = simulate(problem, RECMS(*x) if strategy == "recms" else ECMS(*x))
        s = single.summary
        assert batch["fuel_g"][i] == pytest.approx(s["fuel_g"], rel=1e-12, abs=1e-12)
        assert batch["soc_deviation_pct"][i] == pytest.approx(s["soc_deviation_pct"], abs=1e-10)
        assert batch["engine_starts"][i] == s["engine_starts"]
        assert batch["window_violations"][i] == s["window_violations"]
    np.testing.assert_allclose(batch["fuel_g"], reference["fuel_g"], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        batch["soc_deviation_pct"], reference["soc_deviation_pct"], atol=1e-10
    )


def test_tune_evaluates_each_population_in_one_batch(vehicle, short_cycles, monkeypatch):
    calls = []
    real = evaluation.evaluate_population

    def spy(problem, strategy, X, *args, **kwargs):
        calls.append(np.asarray(X).shape[0])
        return real(problem, strategy, X, *args, **kwargs)

    monkeypatch.setattr(evaluation, "evaluate_population", spy)
    res = tune("recms", vehicle, cycles=short_cycles, gens=3, **SMALL)
    # 2 cycles x 3 generations, each one call with the whole population, then 2 re-runs
    assert calls[:6] == [8] * 6 and calls[6:] == [1, 1]
    assert res.evaluations == 48
    for ar in res.archives.values():
        assert len(ar) == 24 and sorted(set(ar.generation)) == [1, 2, 3]


# ---- selection rule -------------------------------------------------------------------------
def _archive(rows, names=("a", "b")):
    ar = Archive.empty(names)
    X = np.array([r[0] for r in rows], float)
    res = {
        "fuel_g": np.array([r[1] for r in rows], float),
        "soc_deviation_pct": np.array([r[2] for r in rows], float),
        "engine_starts": np.zeros(len(rows), np.int64),
        "window_violations": np.array([r[3] if len(r) > 3 else 0 for r in rows], np.int64),
    }
    ar.add(X, res, 1)
    return ar


def test_median_selection_on_a_hand_made_archive():
    one = _archive(
        [
            ([1.0, 10.0], 300.0, 0.005),  # kept
            ([2.0, 20.0], 310.0, -0.01),  # kept (on the tolerance)
            ([3.0, 30.0], 250.0, -0.5),  # outside the tolerance
            ([9.0, 90.0], 200.0, 0.0, 4),
        ]
    )  # within, but with window violations
    two = _archive(
        [
            ([4.0, 40.0], 500.0, -0.002),  # kept
            ([5.0, 50.0], 490.0, 0.0099),  # kept
            ([6.0, 60.0], 480.0, 0.02),
        ]
    )  # outside
    sel = select_parameters({"one": one, "two": two}, soc_tol_pct=0.01)
    assert {c: k.tolist() for c, k in sel.kept.items()} == {"one": [0, 1], "two": [0, 1]}
    assert sel.parameters == {"a": pytest.approx(3.0), "b": pytest.approx(30.0)}  # of 1,2,4,5
    assert sel.best == {"one": 0, "two": 1}
    assert sel.fallback == {"one": False, "two": False} and sel.notes == []
    assert sel.statistics["a"]["n"] == 4
    # only the Pareto front of the clean solutions: (310, .01) is dominated by (300, .005)
    front = select_parameters({"one": one, "two": two}, soc_tol_pct=0.01, kept_from="front")
    assert {c: k.tolist() for c, k in front.kept.items()} == {"one": [0], "two": [0, 1]}
    assert front.parameters == {"a": pytest.approx(4.0), "b": pytest.approx(40.0)}


def test_a_cycle_without_kept_solutions_falls_back_loudly():
    one = _archive([([1.0, 1.0], 300.0, 0.001), ([3.0, 3.0], 290.0, 0.002)])
    bad = _archive([([7.0, 7.0], 500.0, 0.5), ([8.0, 8.0], 400.0, 1.0), ([9.0, 9.0], 600.0, 0.3)])
    with pytest.warns(RuntimeWarning, match="bad: no solution within"):
        sel = select_parameters({"one": one, "bad": bad}, soc_tol_pct=0.01, fallback_count=2)
    assert sel.fallback == {"one": False, "bad": True}
    assert sel.kept["bad"].tolist() == [0, 2]  # the two closest to the tolerance
    assert "falling back" in sel.notes[0]
    assert sel.parameters["a"] == pytest.approx(np.median([1.0, 3.0, 7.0, 9.0]))


def test_pareto_mask_and_box_statistics():
    F = np.array([[1, 5], [2, 2], [3, 3], [5, 1], [2, 2], [6, 6]], float)
    assert pareto_mask(F).tolist() == [True, True, False, True, True, False]
    st = box_statistics([1, 2, 3, 4, 100])
    assert st["median"] == 3 and st["q25"] == 2 and st["q75"] == 4
    assert st["upper_adjacent"] == 4 and st["lower_adjacent"] == 1 and st["n"] == 5


# ---- checkpoints ----------------------------------------------------------------------------
def test_interrupted_run_resumes_to_the_same_result(vehicle, short_cycles, tmp_path):
    full = tune("recms", vehicle, cycles=short_cycles, gens=4, seed=7, **SMALL)
    path = tmp_path / "ck.pkl"

    def stop_after_two(generation, state):
        if generation == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        tune(
            "recms",
            vehicle,
            cycles=short_cycles,
            gens=4,
            seed=7,
            checkpoint=path,
            callback=stop_after_two,
            **SMALL,
        )
    assert tuning.read_checkpoint(path)["generation"] == 2
    assert [p.name for p in tmp_path.iterdir()] == ["ck.pkl"]  # no temp files left
    resumed = tune("recms", vehicle, cycles=short_cycles, gens=4, seed=7, checkpoint=path, **SMALL)
    assert resumed.resumed_from == 2 and resumed.evaluations == 2 * 2 * 8
    _same_archives(full, resumed)
    assert resumed.results == full.results
    # a finished run extended by more generations equals the longer run
    path2 = tmp_path / "ck2.pkl"
    tune("recms", vehicle, cycles=short_cycles, gens=2, seed=7, checkpoint=path2, **SMALL)
    _same_archives(
        full, tune("recms", vehicle, cycles=short_cycles, gens=4, seed=7, checkpoint=path2, **SMALL)
    )


def test_checkpoint_with_other_settings_is_refused(vehicle, short_cycles, tmp_path):
    path = tmp_path / "ck.pkl"
    tune("ecms", vehicle, cycles=short_cycles, gens=2, checkpoint=path, **SMALL)
    with pytest.raises(ParameterError, match=r"other settings: seed 0 != 1"):
        tune("ecms", vehicle, cycles=short_cycles, gens=2, seed=1, checkpoint=path, **SMALL)
    with pytest.raises(ParameterError, match="pop 8 != 10"):
        tune("ecms", vehicle, cycles=short_cycles, gens=2, checkpoint=path, **(SMALL | {"pop": 10}))
    with pytest.raises(ParameterError, match="strategy"):
        tune("recms", vehicle, cycles=short_cycles, gens=2, checkpoint=path, **SMALL)
    with pytest.raises(ParameterError, match="beyond the requested 1 generations"):
        tune("ecms", vehicle, cycles=short_cycles, gens=1, checkpoint=path, **SMALL)
    junk = tmp_path / "junk.pkl"
    junk.write_bytes(b"not a pickle")
    with pytest.raises(ParameterError, match="not readable"):
        tune("ecms", vehicle, cycles=short_cycles, gens=2, checkpoint=junk, **SMALL)


# ---- executors ------------------------------------------------------------------------------
def test_thread_pool_gives_the_in_process_result(vehicle, short_cycles):
    local = tune("recms", vehicle, cycles=short_cycles, gens=3, **SMALL)
    with ThreadPoolExecutor(max_workers=2) as pool:
        assert tuning.executor_slots(pool) == 2
        threaded = tune(
            "recms", vehicle, cycles=short_cycles, gens=3, executor=pool, chunks=3, **SMALL
        )
    _same_archives(local, threaded)


def test_dask_client_gives_the_in_process_result(vehicle, short_cycles):
    local = tune("ecms", vehicle, cycles=short_cycles, gens=2, **SMALL)
    with loopback_dask_client() as client:
        assert tuning.executor_slots(client) == 2
        remote = tune(
            "ecms", vehicle, cycles=short_cycles, gens=2, executor=client, chunks=2, **SMALL
        )
    _same_archives(local, remote)


# ---- result and file format -----------------------------------------------------------------
def test_result_dict_and_saved_parameters(vehicle, short_cycles, tmp_path):
    res = tune("recms", vehicle, cycles=short_cycles, gens=2, **SMALL)
    d = res.to_dict()
    json.dumps(d, allow_nan=False)
    assert set(d["parameters"]) == {"r_chg", "r_dis", "d_ex"}
    assert set(d["results"]) == {"udds300", "hwfet200"}
    for r in d["results"].values():
        assert {"fuel_g", "soc_deviation_pct", "engine_starts", "within_tolerance"} <= set(r)
    assert d["selection"]["kept_counts"] == {c: v["kept"] for c, v in d["cycles"].items()}
    assert all(v["front"] for v in d["cycles"].values())
    path = tmp_path / "tuned.json"
    path.write_text(json.dumps({"ecms": {"parameters": {"s_chg": 1.0, "s_dis": 5.0}}}))
    res.save_parameters(path)
    saved = json.loads(path.read_text())
    assert saved["ecms"] == {"parameters": {"s_chg": 1.0, "s_dis": 5.0}}  # kept
    assert saved["recms"]["parameters"] == pytest.approx(res.parameters)
    assert saved["recms"]["settings"]["pop"] == 8 and "date" in saved["recms"]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(strategy_name="rule"), "cannot tune strategy 'rule'"),
        (dict(pop=3), "pop must be an integer >= 4"),
        (dict(gens=0), "gens must be an integer >= 1"),
        (dict(cycles=("udds", "nope")), "unknown cycle"),
        (dict(bounds={"r_dis": (5.0, 1.0)}), "0 <= low < high"),
        (dict(bounds={"s_dis": (1.0, 5.0)}), "has no parameter 's_dis'"),
        (dict(soc_tol_pct=0.0), "soc_tol_pct must be > 0"),
    ],
)
def test_bad_arguments(vehicle, kwargs, match):
    args = dict(strategy_name="recms", vehicle=vehicle, pop=8, gens=1, progress=False)
    args.update(kwargs)
    with pytest.raises(DrivelineError, match=match):
        tune(**args)


# ---- ems tune -------------------------------------------------------------------------------
_run = functools.partial(run_cli, main=cli.main)


def test_cli_tune_json_plot_and_save(capsys, tmp_path, short_cycles):
    csv = tmp_path / "short.csv"
    short_cycles[0].to_csv(csv)
    save = tmp_path / "tuned.json"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        code, out, err = _run(
            capsys,
            "tune",
            "bevx",
            "--strategy",
            "recms",
            "--pop",
            "8",
            "--gens",
            "1",
            "--cycles",
            str(csv),
            "--check-cycles",
            "",
            "--plot",
            str(tmp_path / "fig"),
            "--save",
            str(save),
            "--json",
        )
    assert code == 0, err
    d = json.loads(out)
    for key in ("parameters", "results", "selection", "cycles", "settings", "runtime_s"):
        assert key in d
    name = next(iter(d["results"]))
    assert {"fuel_g", "soc_deviation_pct", "engine_starts"} <= set(d["results"][name])
    assert set(d["parameters"]) == {"r_chg", "r_dis", "d_ex"}
    assert (tmp_path / f"fig_{name}_pareto.png").stat().st_size > 1000
    assert json.loads(save.read_text())["recms"]["parameters"] == d["parameters"]


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--strategy", "dp"], "cannot tune strategy 'dp'"),
        (["--pop", "3"], "pop must be an integer >= 4"),
        (["--gens", "0"], "gens must be an integer >= 1"),
        (["--cycles", "udds,nope"], "unknown cycle"),
        (["--pop", "many"], "invalid int value"),
    ],
)
def test_cli_tune_bad_input_is_one_line_exit_2(capsys, argv, match):
    code, out, err = _run(capsys, "tune", "bevx", *argv)
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and re.match(r"ems( tune)?: error: ", lines[0]), err
    assert match in lines[0]


# ---- settings -------------------------------------------------------------------------------
def test_settings_own_the_defaults_and_the_cli_help_reads_them():
    s = TuneSettings()
    assert (s.pop, s.gens, s.seed, s.soc_tol_pct, s.kept_from) == (200, 15, 0, 0.01, "all")
    assert s.cycles == ("udds", "hwfet") and s.check_cycles == ("us06",)
    assert TuneSettings.default("pop") == 200
    import argparse

    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    tune_parser = sub.choices["tune"]
    defaults = {a.dest: a.default for a in tune_parser._actions}
    assert defaults["pop"] == s.pop and defaults["gens"] == s.gens
    assert defaults["soc_tol"] == s.soc_tol_pct and defaults["kept"] == s.kept_from
    assert defaults["cycles"] == ",".join(s.cycles)


@pytest.mark.parametrize(
    "overrides, match",
    [
        ({"popsize": 8}, r"unknown tuning setting 'popsize' \(did you mean 'pop'\?"),
        ({"chunks": 0}, "chunks must be an integer >= 1"),
        ({"mdt_s": -1.0}, "mdt_s must be >= 0 s"),
        ({"kept_from": "best"}, "kept_from must be 'front' or 'all'"),
        ({"backend": "gpu"}, "backend must be auto, numba or numpy"),
        ({"seed": 1.5}, "seed must be an integer"),
    ],
)
def test_bad_settings_are_one_parameter_error(overrides, match):
    with pytest.raises(ParameterError, match=match):
        TuneSettings.from_overrides(None, overrides)
    with pytest.raises(ParameterError, match=match):
        tune("bevx", "recms", **overrides)


def test_call_forms_and_result_protocol(vehicle, short_cycles, tmp_path):
    from drivelines.results import Result

    settings = TuneSettings(cycles=tuple(short_cycles), gens=2, **SMALL)
    new = tune(vehicle, "ecms", settings)
    old = tune("ecms", vehicle, short_cycles, gens=2, **SMALL)  # the former order
    _same_archives(new, old)
    assert new.settings == old.settings
    assert isinstance(new, Result)
    summary = new.summary()
    json.dumps(summary, allow_nan=False)
    assert summary["parameters"] == pytest.approx(new.parameters)
    assert "front" not in next(iter(summary["cycles"].values()))
    path = new.to_json(tmp_path / "tuning.json")
    written = json.loads(path.read_text())
    assert written["parameters"] == summary["parameters"]
    assert all(v["front"] for v in written["cycles"].values())
    with pytest.raises(ParameterError, match="cycles given twice"):
        tune("ecms", vehicle, short_cycles, cycles=short_cycles, **SMALL)


def test_selection_needs_an_archive():
    with pytest.raises(ParameterError, match="no archives given"):
        select_parameters({})
