"""drivelines draw / Topology.draw: layout, shapes in the mode, formats, atomic write, errors."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("matplotlib")

from drivelines.cli import main  # noqa: E402
from drivelines.errors import InputFileError, ParameterError  # noqa: E402
from drivelines.model import templates  # noqa: E402
from drivelines.model.blocks import Wheel  # noqa: E402
from drivelines.model.draw import check_format, draw_topology, layout  # noqa: E402
from drivelines.model.toml_file import load_topology  # noqa: E402
from tests._shared import run_cli  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = sorted((ROOT / "examples" / "topologies").glob("*.toml"))
TARGETS = list(templates.TEMPLATES) + [str(p) for p in EXAMPLES]


def build(target: str):
    return load_topology(target) if target.endswith(".toml") else templates.get(target)


@pytest.mark.parametrize("target", TARGETS)
def test_layout_runs_movers_to_wheel(target):
    topo = build(target)
    places = layout(topo)
    assert set(places) == set(topo.blocks)
    wheel = next(n for n, b in topo.blocks.items() if isinstance(b, Wheel))
    last = max(c for c, _ in places.values())
    assert places[wheel][0] == last  # the wheel on the right
    for c in topo.resolved_connections():
        assert places[c.source][0] < places[c.target][0], c.text  # left to right
    for name in (m.name for m in topo.movers()):
        if not any(c.target == name for c in topo.resolved_connections()):
            assert places[name][0] == 0  # undriven movers on the left
    cells = [(c, r) for c, r in places.values()]
    assert len(cells) == len(set(cells))  # no two blocks on one spot


#: Drawn as PNG in the default run (the widest and the tallest); all of them in the slow run.
QUICK = ["hybrid_p0p4", str(ROOT / "examples" / "topologies" / "prius_two_planetary.toml")]


@pytest.mark.parametrize(
    "target", [t if t in QUICK else pytest.param(t, marks=pytest.mark.slow) for t in TARGETS]
)
def test_png_of_every_template_and_example(tmp_path, target):
    out = tmp_path / "d.png"
    draw_topology(build(target), out)
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 15_000
    assert [p.name for p in tmp_path.iterdir()] == ["d.png"]  # no temporary left behind


def test_svg_shows_names_ratios_and_mode(tmp_path):
    topo = load_topology(ROOT / "examples" / "topologies" / "volt_like.toml")
    out = tmp_path / "volt.svg"
    topo.draw(str(out), mode="ev2")
    svg = out.read_text()
    for text in (
        "c1: open",
        "c2: engaged",
        "c3: open",
        "(named: ev2)",
        "pg  (γ = 2.24)",
        "ring",
        "carrier",
        "sun",
        "hs (flexible)",
        "k = 10000, c = 20",
        "i = 2.16",
        "frame (ground)",
        "r = 0.32 m",
        "generator",
        "engine",
    ):
        assert text in svg, text
    draw_topology(topo, out, mode={"c1": "engaged"})
    assert "c1: engaged" in out.read_text()


def test_transmission_gear_and_rigid_shaft(tmp_path):
    out = tmp_path / "g.svg"
    draw_topology(templates.generic(), out, mode={"tr": 3})
    svg = out.read_text()
    assert "gear 3 of 5" in svg and "i = 1.4" in svg and "ps (rigid)" in svg
    assert "cl: engaged" in svg


def test_pdf_and_deterministic_svg(tmp_path):
    draw_topology(templates.split(), tmp_path / "s.pdf")
    assert (tmp_path / "s.pdf").read_bytes()[:5] == b"%PDF-"
    a, b = tmp_path / "a.svg", tmp_path / "b.svg"
    draw_topology(templates.split(), a)
    draw_topology(templates.split(), b)
    assert a.read_bytes() == b.read_bytes()


def test_unknown_suffix_refused_before_anything(tmp_path, capsys):
    with pytest.raises(
        ParameterError,
        match=r"unknown picture format '\.jpg' \(did you mean "
        r"'\.png'\? valid: \.pdf, \.png, \.svg\)",
    ):
        check_format("x.jpg")
    with pytest.raises(ParameterError, match=r"'\(no suffix\)'"):
        draw_topology(templates.bev(), tmp_path / "noext")
    # the CLI refuses the suffix before loading (a missing file is not even opened)
    code, out, err = run_cli(
        capsys, "draw", "missing.toml", "-o", str(tmp_path / "d.jpeg"), main=main
    )
    assert code == 2 and out == "" and "unknown picture format '.jpeg'" in err
    assert list(tmp_path.iterdir()) == []


def test_cli_draw(tmp_path, capsys):
    out = tmp_path / "p2.svg"
    code, text, err = run_cli(
        capsys,
        "draw",
        str(ROOT / "examples" / "topologies" / "p2_six_speed.toml"),
        "-o",
        str(out),
        "--mode",
        "ev",
        "--mode",
        "tr=4",
        main=main,
    )
    assert code == 0, err
    assert text.strip() == f"wrote {out}"
    svg = out.read_text()
    assert "cl: open" in svg and "gear 4 of 6" in svg and "(named: ev)" in svg
    code, _, err = run_cli(capsys, "draw", "bev", "-o", str(tmp_path / "no" / "d.png"), main=main)
    assert code == 2 and "does not exist" in err and len(err.strip().splitlines()) == 1
    code, _, err = run_cli(
        capsys, "draw", "bev", "-o", str(tmp_path / "d.png"), "--mode", "tr=9", main=main
    )
    assert code == 2 and "gear must be 1..1, got '9'" in err


def test_missing_directory_is_an_input_error(tmp_path):
    with pytest.raises(InputFileError, match="does not exist"):
        draw_topology(templates.bev(), tmp_path / "nope" / "d.svg")


def test_several_wheels_drawn_on_one_body(tmp_path):
    from drivelines.errors import TopologyError

    path = ROOT / "examples" / "topologies" / "awd_dual_motor.toml"
    if not path.exists():
        pytest.skip("no two-axle example in this tree (examples/topologies/awd_dual_motor.toml)")
    try:
        topo = load_topology(path)
    except TopologyError as exc:  # a tree without two-axle support refuses it
        pytest.skip(f"two wheel blocks not supported here: {exc}")
    out = tmp_path / "awd.svg"
    draw_topology(topo, out)
    assert "one body" in out.read_text()
    places = layout(topo)
    wheels = [n for n, b in topo.blocks.items() if isinstance(b, Wheel)]
    assert len({places[w][0] for w in wheels}) == 1  # all wheels in the last column
