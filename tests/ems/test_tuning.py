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
    TuneSettings,
    box_statistics,
    evaluation,  # the module tune() evaluates through (patched below)
    pareto_mask,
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
        # the tuning counts the steps the plant's safety layer corrected as violations
        assert batch["window_violations"][i] == s["window_violations"] + s["interventions"]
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
    # 2 cycles x 3 generations, each one call with the whole population; the selection runs
    # the candidates not archived on a cycle there in one call (the other cycle's sets and the
    # thesis set; both cycles share their seeded first generation); then the re-runs of the
    # chosen and the thesis set together
    missing = len(res.selection.table) - 24
    assert calls[:6] == [8] * 6 and calls[6:] == [missing, missing, 2, 2]
    assert len(res.selection.table) == 1 + 24 + 24 - 8
    assert res.evaluations == 48
    for ar in res.archives.values():
        assert len(ar) == 24 and sorted(set(ar.generation)) == [1, 2, 3]


# ---- selection rule (synthetic archives: tests/ems/test_selection_rule.py) -----------------
def test_selection_in_a_run_is_the_least_fuel_set_sustaining_both_cycles(vehicle, short_cycles):
    res = tune("recms", vehicle, cycles=short_cycles, gens=2, **SMALL)
    sel, tol = res.selection, res.settings["soc_tol_pct"]
    table = sel.table
    assert table.cycles == ("udds300", "hwfet200")
    # every archived set (and the thesis set) has a result on both cycles
    assert not np.isnan(table.fuel_g).any() and len(table) >= 16
    assert table.origin[0] == "thesis" and sel.table.evaluated["udds300"] >= 8
    ok = table.charge_sustaining(tol)
    if ok.any():
        total = table.fuel_g.sum(axis=1)
        assert not sel.fallback and total[sel.index] == total[ok].min()
    else:
        assert sel.fallback and res.notes
    # the re-runs of the chosen set give the selection's per-cycle figures exactly
    for c, r in sel.chosen.items():
        assert res.results[c]["fuel_g"] == r["fuel_g"]
        assert res.results[c]["soc_deviation_pct"] == r["soc_deviation_pct"]
    # the thesis set is re-run beside it
    thesis = res.thesis
    assert thesis["parameters"] == pytest.approx({"r_chg": 1.5577, "r_dis": 5.9779, "d_ex": 0.4118})
    assert thesis["inside_bounds"] and set(thesis["results"]) == set(res.results)
    row = table.row(0)
    assert thesis["results"]["udds300"]["fuel_g"] == row["udds300"]["fuel_g"]
    d = res.summary()
    assert d["selection"]["rule"] == sel.rule and "least total fuel" in sel.rule
    assert d["selection"]["chosen"] == sel.chosen and d["thesis"] == thesis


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
    with pytest.raises(DrivelineError, match="not an NPZ archive"):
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


def test_dp_references_are_attached_to_the_tuned_and_the_thesis_set(vehicle, short_cycles):
    cycle = short_cycles[1]
    res = tune("ecms", vehicle, cycles=[cycle], gens=1, **SMALL)
    from ems.tuning import attach_dp_references

    attach_dp_references(res, vehicle, [cycle])
    for r in (res.results[cycle.name], res.thesis["results"][cycle.name]):
        assert r["dp_fuel_g"] > 0 and r["fuel_ratio_to_dp"] == r["fuel_g"] / r["dp_fuel_g"]
        assert r["soc_value_g_per_pct"] > 0  # a shortfall costs the DP fuel
        assert r["soc_corrected_fuel_g"] == pytest.approx(
            r["fuel_g"] - r["soc_value_g_per_pct"] * r["soc_deviation_pct"]
        )
        assert r["fuel_ratio_to_dp_at_final_soc"] == r["fuel_g"] / r["dp_at_final_soc_g"]
        # the DP reached the run's own final SOC (within one tolerance window)
        soc_final = 0.065 + r["soc_deviation_pct"] / 100
        assert abs(r["dp_at_final_soc"] - soc_final) <= 2e-4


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
    assert set(d["thesis"]["parameters"]) == {"r_chg", "r_dis", "d_ex"}
    assert d["selection"]["rule"].startswith("the least total fuel")
    assert (tmp_path / f"fig_{name}_pareto.png").stat().st_size > 1000
    assert json.loads(save.read_text())["recms"]["parameters"] == d["parameters"]


def test_cli_tune_report_shows_the_thesis_set_beside_the_tuned_one(capsys, tmp_path, short_cycles):
    csv = tmp_path / "short.csv"
    short_cycles[1].to_csv(csv)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        code, out, err = _run(
            capsys, "tune", "bevx", "--strategy", "ecms", "--pop", "8", "--gens", "1",
            "--cycles", str(csv), "--check-cycles", "",
        )  # fmt: skip
    assert code == 0, err
    assert re.search(r"chosen \((least total fuel of \d+ sets|FALLBACK)", out), out
    assert "thesis: s_chg = 0.9368, s_dis = 5.7046" in out
    assert re.search(r"tuned  short *: [\d.]+ g", out) and re.search(
        r"thesis short *: [\d.]+ g", out
    )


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
    from ems.tuning import select_parameters

    with pytest.raises(ParameterError, match="no archives given"):
        select_parameters({})
