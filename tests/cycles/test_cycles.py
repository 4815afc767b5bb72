"""Tests of drivelines.cycles on the real EPA schedules (bundled UDDS, HWFET, US06, SC03)."""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from _shared import SHARED_CYCLES
from drivelines.cycles import (
    Cycle,
    add_soak,
    available_cycles,
    check_trace,
    cycles_summary,
    ftp75,
    ftp75_bags,
    load_cycle,
    repeat,
    stitch,
)
from drivelines.cycles import library as cy
from drivelines.errors import InputFileError, ParameterError

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / "drivelines" / "data" / "cycles"
MPH = 0.44704
MILE = 1609.344


def _shared_cycles_dir() -> Path:
    return SHARED_CYCLES


@pytest.fixture
def shared_dir() -> Path:
    d = _shared_cycles_dir()
    if not (d / "sc03.csv").is_file():
        pytest.skip(
            f"shared cycle directory with sc03.csv not found at {d} (set DRIVELINES_SHARED_CYCLES)"
        )
    return d


@pytest.fixture(autouse=True)
def _no_user_env(monkeypatch):
    monkeypatch.delenv(cy.CYCLE_DIR_ENV, raising=False)


# --------------------------------------------------------------------------- bundled data
@pytest.mark.parametrize(
    ("name", "rows", "duration_s", "distance_mi", "max_mph"),
    [
        ("udds", 1370, 1369.0, 7.45, 56.7),
        ("hwfet", 766, 765.0, 10.26, 59.9),
        ("us06", 601, 600.0, 8.01, 80.3),
        ("sc03", 601, 600.0, 3.58, 54.8),
    ],
)
def test_bundled_cycles_match_epa_figures(name, rows, duration_s, distance_mi, max_mph):
    c = load_cycle(name)
    assert len(c.time_s) == rows  # 1 Hz from 0 s to the end inclusive
    assert c.time_s[0] == 0.0
    assert c.duration_s == duration_s
    np.testing.assert_array_equal(np.diff(c.time_s), 1.0)
    assert c.distance_mi == pytest.approx(distance_mi, abs=0.005)
    assert c.max_speed_mps / MPH == pytest.approx(max_mph, abs=0.01)
    assert c.speed_mps[0] == 0.0 and c.speed_mps[-1] == 0.0
    assert np.all(c.grade == 0.0)


def test_bundled_names_case_insensitive_and_listed():
    assert load_cycle("UDDS").distance_m == load_cycle("udds").distance_m
    assert available_cycles() == ["ftp75", "hwfet", "sc03", "udds", "us06"]


def test_provenance_sha256_and_row_counts_match_files():
    text = (DATA / "PROVENANCE.md").read_text()
    for name, rows in (("udds", 1370), ("hwfet", 766), ("us06", 601), ("sc03", 601)):
        path = DATA / f"{name}.csv"
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        assert digest in text, f"{name}.csv sha256 not recorded in PROVENANCE.md"
        lines = path.read_text().splitlines()
        assert lines[0] == "time_s,speed_mps,grade"
        assert len(lines) - 1 == rows


def test_bundled_sc03_is_the_shared_schedule_renamed_header():
    """The bundled SC03 holds the shared file's rows unchanged; only the header was renamed."""
    # the workspace's shared copy ($DRIVELINES_SHARED_CYCLES when it points elsewhere)
    folder = SHARED_CYCLES if SHARED_CYCLES != DATA else REPO.parent / "shared" / "data" / "cycles"
    shared = folder / "sc03.csv"
    if not shared.is_file():
        pytest.skip(f"no shared copy of sc03.csv at {shared} to compare with")
    ours = (DATA / "sc03.csv").read_text().splitlines()
    theirs = shared.read_text().splitlines()
    assert theirs[0] == "time_seconds,speed_meters_per_second,grade"
    assert ours[1:] == theirs[1:]
    text = (DATA / "PROVENANCE.md").read_text()
    assert hashlib.sha256(shared.read_bytes()).hexdigest() in text


def test_distance_is_trapezoidal():
    c = Cycle("tri", [0.0, 10.0, 20.0], [0.0, 10.0, 0.0])
    assert c.distance_m == 100.0
    assert c.mean_speed_mps == 5.0


def test_udds_stats():
    c = load_cycle("udds")
    s = c.stats()
    json.dumps(s)  # JSON-ready
    assert s["duration_s"] == 1369.0
    assert s["distance_mi"] == pytest.approx(7.45, abs=0.005)
    assert s["max_speed_kph"] == pytest.approx(91.25, abs=0.01)
    assert s["mean_speed_mph"] == pytest.approx(19.59, abs=0.01)  # EPA: 19.59 mph
    assert s["stops"] == 17
    assert s["mean_driving_speed_mps"] > s["mean_speed_mps"]
    # idle time = intervals at standstill at both ends
    v = c.speed_mps
    idle = np.count_nonzero((v[:-1] == 0) & (v[1:] == 0))
    assert c.idle_fraction == pytest.approx(idle / 1369)
    assert c.mean_driving_speed_mps == pytest.approx(c.distance_m / (1369 - idle))


def test_stops_counts_final_stop_not_initial_standstill():
    c = Cycle("x", np.arange(8.0), [0, 0, 3, 0, 0, 2, 2, 0])
    assert c.stops == 2
    assert load_cycle("hwfet").stops == 1  # only the stop at the end


def test_acceleration_forward_difference():
    c = Cycle("x", [0.0, 1.0, 3.0], [0.0, 2.0, 0.0])
    np.testing.assert_allclose(c.acceleration_mps2(), [2.0, -1.0, 0.0])
    u = load_cycle("udds")
    a = u.acceleration_mps2()
    assert a.shape == u.speed_mps.shape
    assert a.max() == pytest.approx(1.475, abs=1e-3)  # 3.3 mph/s, the UDDS peak
    # integrating a over each interval reproduces the speed trace
    np.testing.assert_allclose(
        u.speed_mps[0] + np.concatenate([[0], np.cumsum(a[:-1])]), u.speed_mps, atol=1e-9
    )


def test_cycle_arrays_read_only_and_validated():
    c = load_cycle("udds")
    with pytest.raises(ValueError):
        c.speed_mps[0] = 1.0
    with pytest.raises(ParameterError, match="strictly increasing at index 2"):
        Cycle("bad", [0, 1, 1], [0, 1, 0])
    with pytest.raises(ParameterError, match="negative"):
        Cycle("bad", [0, 1], [0, -1])
    with pytest.raises(ParameterError, match="at least 2 samples"):
        Cycle("bad", [0], [0])


def test_resample():
    u = load_cycle("udds")
    fine = u.resample(0.1)
    assert fine.duration_s == pytest.approx(u.duration_s)
    assert len(fine) == 13691
    assert fine.distance_m == pytest.approx(u.distance_m, rel=1e-12)  # linear up-sampling
    coarse = u.resample(2.0)
    assert coarse.duration_s == pytest.approx(1369.0)  # last sample appended
    assert coarse.time_s[-2:].tolist() == [1368.0, 1369.0]
    assert coarse.distance_mi == pytest.approx(7.45, abs=0.02)
    with pytest.raises(ParameterError, match="dt_s"):
        u.resample(0)


def test_to_csv_round_trip(tmp_path):
    u = load_cycle("us06")
    path = u.to_csv(tmp_path / "copy.csv")
    back = load_cycle(path)
    assert back.name == "copy"
    np.testing.assert_array_equal(back.time_s, u.time_s)
    np.testing.assert_array_equal(back.speed_mps, u.speed_mps)
    np.testing.assert_array_equal(back.grade, u.grade)


# --------------------------------------------------------------------------- SC03 (shared)
def test_sc03_bundled_and_from_a_file(shared_dir):
    c = load_cycle(shared_dir / "sc03.csv")
    assert len(c) == 601
    assert c.duration_s == 600.0
    assert c.distance_mi == pytest.approx(3.58, abs=0.005)
    assert c.max_speed_mps / MPH == pytest.approx(54.8, abs=0.01)
    bundled = load_cycle("SC03")
    assert bundled.name == "sc03" and "drivelines/data/cycles/sc03.csv" in bundled.source
    np.testing.assert_array_equal(bundled.speed_mps, c.speed_mps)
    np.testing.assert_array_equal(bundled.time_s, c.time_s)
    # the bundled name wins over a user file of the same name
    by_name = load_cycle("sc03", cycle_dir=shared_dir)
    assert by_name is bundled


def test_cycle_dir_from_env(tmp_path, monkeypatch):
    load_cycle("hwfet").to_csv(tmp_path / "route.csv")
    monkeypatch.setenv(cy.CYCLE_DIR_ENV, str(tmp_path))
    assert load_cycle("ROUTE").duration_s == 765.0
    names = [d["name"] for d in cycles_summary()]
    assert names == ["udds", "hwfet", "us06", "ftp75", "sc03", "route"]


# --------------------------------------------------------------------------- FTP-75
def test_ftp75_with_soak():
    f = ftp75()
    u = load_cycle("udds")
    assert f.duration_s == 1874.0 + 600.0
    assert f.distance_mi == pytest.approx(11.04, abs=0.005)
    bags = ftp75_bags()
    assert bags["bag3"] == (1969.0, 2474.0)
    # bag 3 repeats bag 1, the soak is at standstill
    np.testing.assert_array_equal(f.segment(*bags["bag3"]).speed_mps, u.segment(0, 505).speed_mps)
    assert np.all(f.segment(*bags["soak"]).speed_mps == 0.0)
    np.testing.assert_array_equal(f.segment(0, 1369).speed_mps, u.speed_mps)
    assert np.all(np.diff(f.time_s) > 0)
    assert load_cycle("FTP75").duration_s == 2474.0


def test_ftp75_without_soak_is_the_epa_1874_s():
    f = ftp75(include_soak=False)
    assert f.duration_s == 1874.0
    assert len(f) == 1875
    assert f.distance_mi == pytest.approx(11.04, abs=0.005)
    assert f.mean_speed_mps / MPH == pytest.approx(21.2, abs=0.05)  # EPA: 21.2 mph
    bag_mi = [f.segment(*b).distance_mi for b in ftp75_bags(False).values()]
    assert sum(bag_mi) == pytest.approx(f.distance_mi, rel=1e-12)
    assert bag_mi[0] == pytest.approx(3.59, abs=0.01)


# --------------------------------------------------------------------------- composition
def test_stitch_is_additive_and_merges_joins():
    u, h, s = load_cycle("udds"), load_cycle("hwfet"), load_cycle("us06")
    c = stitch([u, h, s])
    assert c.name == "udds+hwfet+us06"
    assert c.duration_s == u.duration_s + h.duration_s + s.duration_s
    assert len(c) == len(u) + len(h) + len(s) - 2  # join samples merged
    assert c.distance_m == pytest.approx(u.distance_m + h.distance_m + s.distance_m, rel=1e-12)
    assert np.all(np.diff(c.time_s) > 0)
    assert c.stops == u.stops + h.stops + s.stops


def test_stitch_with_speed_mismatch_inserts_one_step():
    a = Cycle("a", [0.0, 1.0], [0.0, 2.0])
    b = Cycle("b", [0.0, 1.0], [4.0, 0.0])
    c = stitch([a, b], name="ab")
    np.testing.assert_array_equal(c.time_s, [0.0, 1.0, 2.0, 3.0])
    assert c.distance_m == pytest.approx(a.distance_m + 3.0 + b.distance_m)
    with pytest.raises(ParameterError, match="no cycles"):
        stitch([])


def test_repeat():
    h = load_cycle("hwfet")
    r = repeat(h, 3)
    assert r.name == "hwfetx3"
    assert r.duration_s == 3 * 765.0
    assert r.distance_mi == pytest.approx(3 * h.distance_mi, rel=1e-12)
    assert np.all(np.diff(r.time_s) > 0)
    for bad in (0, 1.5, True):
        with pytest.raises(ParameterError, match="n must be an integer"):
            repeat(h, bad)


def test_add_soak_end_and_start():
    s = load_cycle("us06")
    end = add_soak(s, 120)
    assert end.duration_s == 720.0 and len(end) == 721
    assert end.distance_m == s.distance_m
    start = add_soak(s, 30, where="start")
    assert start.duration_s == 630.0 and start.time_s[0] == 0.0
    np.testing.assert_array_equal(start.speed_mps[30:], s.speed_mps)
    assert np.all(start.speed_mps[:30] == 0)
    assert np.all(np.diff(start.time_s) > 0)
    moving = Cycle("m", [0.0, 1.0], [0.0, 5.0])
    with pytest.raises(ParameterError, match="moving at its end"):
        add_soak(moving, 10)
    with pytest.raises(ParameterError, match="where must be"):
        add_soak(s, 10, where="middle")


# --------------------------------------------------------------------------- unit handling
def test_kph_and_mph_csv_equal_mps(tmp_path):
    u = load_cycle("udds")
    kph = tmp_path / "u_kph.csv"
    kph.write_text(
        "t,speed_kph\n"
        + "".join(f"{t:g},{float(v) * 3.6!r}\n" for t, v in zip(u.time_s, u.speed_mps, strict=True))
    )
    mph = tmp_path / "u_mph.csv"
    mph.write_text(
        "time,speed_mph,grade\n"
        + "".join(
            f"{t:g},{float(v) / MPH!r},0\n" for t, v in zip(u.time_s, u.speed_mps, strict=True)
        )
    )
    bare = tmp_path / "u_bare.csv"
    bare.write_text(
        "time_seconds,speed\n"
        + "".join(f"{t:g},{float(v) / MPH!r}\n" for t, v in zip(u.time_s, u.speed_mps, strict=True))
    )
    for c in (
        load_cycle(kph),
        load_cycle(mph),
        load_cycle(bare, units="mph"),
        load_cycle(str(bare), units="MPH"),
    ):
        np.testing.assert_allclose(c.speed_mps, u.speed_mps, rtol=1e-12, atol=1e-12)
        assert c.distance_mi == pytest.approx(u.distance_mi, rel=1e-12)


def test_fastsim_header_accepted(tmp_path):
    p = tmp_path / "fs.csv"
    p.write_text("cycSecs,cycMps,cycGrade,cycRoadType\n0,0,0,0\n1,2.5,0.01,0\n2,0,0.01,0\n")
    c = load_cycle(p)
    assert c.distance_m == 2.5
    np.testing.assert_array_equal(c.grade, [0.0, 0.01, 0.01])


# --------------------------------------------------------------------------- error paths
def _csv(tmp_path, text, name="c.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    ("text", "units", "pattern"),
    [
        ("time_s,speed_mps\n0,0\n1,x\n", None, r"row 3, column 'speed_mps': not a number, got 'x'"),
        ("time_s,speed_mps\n0,0\n1,\n", None, r"row 3, column 'speed_mps': not a number, got ''"),
        ("time_s,speed_mps\n0,0\n1,nan\n", None, r"row 3, column 'speed_mps': speed is NaN"),
        ("time_s,speed_kph\n0,0\n1,-3.5\n", None, r"row 3, .*negative speed, got -3.5 km/h"),
        (
            "time,speed_mps\n0,0\n1,1\n1,2\n",
            None,
            r"column 'time' is not monotonic at row 4 \(t=1.0 s after 1.0 s\)",
        ),
        ("time_s,speed_mps\n0,0\n", None, r"1 data row, a cycle needs at least 2"),
        ("", None, r"empty file"),
        (
            "tme_s,speed_mps\n0,0\n1,1\n",
            None,
            r"no time column, found 'tme_s', 'speed_mps' \(expected one of .*did you mean 'time_s'",
        ),
        ("time_s,velocity\n0,0\n1,1\n", None, r"no speed column, found 'time_s', 'velocity'"),
        ("time_s,speed\n0,0\n1,1\n", None, r"column 'speed' does not state its unit"),
        ("time_s,speed\n0,0\n1,1\n", "furlongs", r"unknown speed unit, got units='furlongs'"),
        ("time_s,speed_mph\n0,0\n1,1\n", "kph", r"'speed_mph' is in mph but units='kph'"),
        ("time_s,speed_mps,grade\n0,0,0\n1,1,5\n", None, r"row 3, .*grade outside \[-1, 1\]"),
        ("time_s,speed_mps\n0,0\n1\n", None, r"row 3 has 1 cells, expected at least 2"),
    ],
)
def test_csv_errors(tmp_path, text, units, pattern):
    p = _csv(tmp_path, text)
    with pytest.raises(InputFileError, match=pattern) as info:
        load_cycle(p, units=units)
    msg = str(info.value)
    assert "\n" not in msg
    if units != "furlongs":
        assert msg.startswith(f"cycle file '{p}': ")


def test_unknown_name_lists_valid_with_suggestion():
    with pytest.raises(
        InputFileError,
        match=r"cycle 'udsd': unknown cycle name.*did you mean 'udds'\? "
        r"valid: ftp75, hwfet, sc03, udds, us06",
    ):
        load_cycle("udsd")


def test_missing_file_and_dir(tmp_path):
    with pytest.raises(InputFileError, match=r"cycle file '.*nope\.csv': file not found"):
        load_cycle(tmp_path / "nope.csv")
    with pytest.raises(InputFileError, match=r"cycle directory '.*absent': not found"):
        load_cycle("myroute", cycle_dir=tmp_path / "absent")
    with pytest.raises(InputFileError, match=r"cycle directory '.*absent': not found"):
        load_cycle("sc03", cycle_dir=tmp_path / "absent")  # even for a bundled name


def test_user_dir_name_lookup(tmp_path):
    load_cycle("hwfet").to_csv(tmp_path / "MyRoute.csv")
    assert "myroute" in available_cycles(tmp_path)
    assert load_cycle("myroute", cycle_dir=tmp_path).duration_s == 765.0
    with pytest.raises(InputFileError, match=r"did you mean 'myroute'"):
        load_cycle("myroot", cycle_dir=tmp_path)


# --------------------------------------------------------------------------- trace tolerance
def _reference_band(schedule, t, tol_mph, window_s):
    """Brute force: sample the linear schedule densely over each window."""
    lo, hi = [], []
    for ti in t:
        w = np.linspace(ti - window_s, ti + window_s, 2001)
        v = np.interp(w, schedule.time_s, schedule.speed_mps) / MPH
        lo.append(v.min() - tol_mph)
        hi.append(v.max() + tol_mph)
    return np.array(lo), np.array(hi)


def test_check_trace_accepts_the_schedule_itself():
    u = load_cycle("udds")
    r = check_trace(u, u.time_s, u.speed_mps)
    assert r.ok and r.violations == [] and r.max_error_mph == 0.0
    assert r.max_violation_mph == 0.0
    assert "within tolerance" in r.summary()


@pytest.mark.parametrize("shift_s", [0.9, -0.9])
def test_check_trace_accepts_time_shift_below_window(shift_s):
    # A shift of less than the 1 s window keeps every driven point between the lowest and
    # highest schedule points of its window: it passes even with zero speed tolerance.
    s = load_cycle("us06")
    driven = np.interp(s.time_s - shift_s, s.time_s, s.speed_mps)
    r = check_trace(s, s.time_s, driven, tol_mph=0.0)
    assert r.ok, r.summary()
    assert r.max_error_mph > 5.0  # far off the schedule point-wise, yet within the rule
    # ... but not once the window is shrunk below the shift
    assert not check_trace(s, s.time_s, driven, tol_mph=0.0, window_s=0.5).ok
    # driven samples between schedule samples: the window ends are interpolated
    t_half = s.time_s[:-1] + 0.5
    driven_half = np.interp(t_half - shift_s, s.time_s, s.speed_mps)
    assert check_trace(s, t_half, driven_half, tol_mph=0.0).ok


def test_check_trace_rejects_larger_shift_on_us06():
    s = load_cycle("us06")
    driven = np.interp(s.time_s - 1.5, s.time_s, s.speed_mps)
    r = check_trace(s, s.time_s, driven)
    assert not r.ok
    assert r.first_violation_s == 11.0  # US06 launch at 8.46 mph/s
    lo, hi = _reference_band(s, s.time_s, 2.0, 1.0)
    outside = (driven / MPH > hi + 1e-6) | (driven / MPH < lo - 1e-6)
    assert [v[0] for v in r.violations] == s.time_s[outside].tolist()


def test_check_trace_rejects_3_mph_too_fast_with_first_time():
    u = load_cycle("udds")
    driven = u.speed_mps + np.where(u.time_s >= 100.0, 3.0 * MPH, 0.0)
    r = check_trace(u, u.time_s, driven)
    assert not r.ok
    lo, hi = _reference_band(u, u.time_s, 2.0, 1.0)
    first = u.time_s[np.flatnonzero(driven / MPH > hi + 1e-6)[0]]
    assert first >= 100.0
    assert r.first_violation_s == first
    t, v_mph, lo_mph, hi_mph = r.violations[0]
    assert v_mph > hi_mph
    i = int(first)
    assert hi_mph == pytest.approx(hi[i]) and lo_mph == pytest.approx(lo[i])
    assert r.max_error_mph == pytest.approx(3.0)
    assert 0.0 < r.max_violation_mph <= 1.0 + 1e-9
    assert f"first at t={first:g} s" in r.summary()
    # uniformly 3 mph too fast: the first violation is at t=0 (schedule at rest, limit 2 mph)
    assert check_trace(u, u.time_s, u.speed_mps + 3 * MPH).first_violation_s == 0.0


def test_check_trace_input_errors():
    u = load_cycle("udds")
    with pytest.raises(ParameterError, match="same length"):
        check_trace(u, [0, 1], [0])
    with pytest.raises(ParameterError, match="outside the schedule"):
        check_trace(u, [0, 2000], [0, 0])
    with pytest.raises(ParameterError, match="tol_mph"):
        check_trace(u, [0, 1], [0, 0], tol_mph=-1)


# --------------------------------------------------------------------------- summary, example
def test_cycles_summary():
    rows = cycles_summary()
    json.dumps(rows)
    by = {r["name"]: r for r in rows}
    assert list(by) == ["udds", "hwfet", "us06", "ftp75", "sc03"]
    assert by["sc03"]["distance_mi"] == pytest.approx(3.58, abs=0.005)
    assert by["udds"]["duration_s"] == 1369.0
    assert by["ftp75"]["distance_mi"] == pytest.approx(11.04, abs=0.005)
    assert by["us06"]["max_speed_mph"] == pytest.approx(80.3)
    assert by["hwfet"]["stops"] == 1
    for r in rows:
        assert {"name", "duration_s", "distance_mi", "max_speed_mph", "stops"} <= set(r)


def test_example_script_runs(tmp_path):
    out = tmp_path / "trace.png"
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
    proc = subprocess.run(
        [sys.executable, str(REPO / "examples" / "cycles_overview.py"), "--plot", str(out)],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    for name in ("udds", "hwfet", "us06", "ftp75", "sc03"):
        assert len(re.findall(rf"^{name}\b", proc.stdout, re.M)) == 1, proc.stdout
    assert "7.45" in proc.stdout and "11.04" in proc.stdout and "3.58" in proc.stdout
    assert out.stat().st_size > 10_000
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --------------------------------------------------------------------------- layout
def test_old_module_path_re_exports_the_package_names():
    import drivelines.cycles as pkg
    from drivelines.cycles import cycles as old

    for name in old.__all__:
        if not name.startswith(("M_", "MPS_")):  # unit constants: drivelines.units
            assert getattr(old, name) is getattr(pkg, name), name
    assert old.M_PER_MI == 1609.344
    assert set(pkg.__dir__()) >= {"Cycle", "load_cycle", "check_trace", "ftp75", "bundled_cycle"}
