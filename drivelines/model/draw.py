"""A picture of a topology with matplotlib: blocks as labelled shapes, connections as lines.

Layout: each block gets a column by the longest path from the blocks nothing drives (movers)
along the connections, the wheel the last column; blocks within a column are ordered by the
mean row of their neighbours (a few barycentre sweeps) to keep lines short. No graphviz binary
is needed. Shapes by kind: movers as rounded boxes coloured by role, a clutch as two plates
(touching when engaged, apart when open), gears and transmissions with their ratio, rigid
shafts as a bar, flexible shafts as a spring, a planetary with its sun/carrier/ring ports, the
wheel as a circle, the ground hatched.

``drivelines draw FILE -o diagram.svg`` or :func:`draw_topology`.
"""

from __future__ import annotations

from collections.abc import Mapping
from itertools import pairwise
from pathlib import Path

from drivelines.errors import ParameterError, suggest
from drivelines.model.blocks import (
    Clutch,
    Gear,
    Ground,
    Mover,
    Planetary,
    Shaft,
    Transmission,
    Wheel,
)

#: Picture formats :func:`draw_topology` writes (by file suffix).
FORMATS = (".svg", ".png", ".pdf")
_DX, _DY = 2.4, 1.5  # column and row pitch [drawing units]
_W, _H = 1.5, 0.8  # box size
_ROLE_COLOURS = {
    "engine": "#f4a261",
    "motor": "#8ecae6",
    "generator": "#95d5b2",
    "generic": "#d9d9d9",
}
#: Where each planetary port sits on the box, as a fraction of the half height.
_PLANET_PORT_Y = {"ring": 0.6, "carrier": 0.0, "sun": -0.6}


def check_format(path: str | Path) -> str:
    """The matplotlib format of ``path`` from its suffix; anything but .svg/.png/.pdf raises."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise ParameterError(
            f"output '{path}': unknown picture format "
            f"'{suffix or '(no suffix)'}' ({suggest(suffix, FORMATS)})"
        )
    return suffix[1:]


def layout(topo) -> dict[str, tuple[int, float]]:
    """Block name -> (column, row): columns by longest path from the undriven blocks, the
    wheel last; rows ordered by barycentre sweeps, centred on 0.

    Parameters
    ----------
    topo : Topology

    Returns
    -------
    dict
        ``{name: (column, row)}``; rows are spaced by 1.
    """
    blocks = topo.blocks
    edges = [(c.source, c.target) for c in topo.resolved_connections([])]
    succ: dict[str, list[str]] = {n: [] for n in blocks}
    pred: dict[str, list[str]] = {n: [] for n in blocks}
    for a, b in edges:
        succ[a].append(b)
        pred[b].append(a)
    # longest path on the DAG (a back edge of a cycle is ignored)
    column: dict[str, int] = {}
    visiting: set[str] = set()

    def col(n: str) -> int:
        if n in column:
            return column[n]
        visiting.add(n)
        c = 0
        for p in pred[n]:
            if p not in visiting:
                c = max(c, col(p) + 1)
        visiting.discard(n)
        column[n] = c
        return c

    for n in blocks:
        col(n)
    last = max(column.values(), default=0)
    for n, b in blocks.items():
        if isinstance(b, Wheel):
            column[n] = max(last, 1 if edges else 0)
    # a ground drawn next to what it holds (the column after it)
    for n, b in blocks.items():
        if isinstance(b, Ground) and pred[n]:
            column[n] = max(column[p] for p in pred[n]) + 1
    n_cols = max(column.values(), default=0) + 1
    layers: list[list[str]] = [[] for _ in range(n_cols)]
    for n in blocks:
        layers[column[n]].append(n)
    neighbours = {n: pred[n] + succ[n] for n in blocks}
    pos = {n: float(k) for layer in layers for k, n in enumerate(layer)}
    for sweep in range(6):
        order = layers if sweep % 2 == 0 else layers[::-1]
        for layer in order:

            def key(n, layer=layer):
                near = [pos[m] for m in neighbours[n] if column[m] != column[n]]
                return (sum(near) / len(near)) if near else pos[n]

            layer.sort(key=key)
            for k, n in enumerate(layer):
                pos[n] = float(k)
    out = {}
    for c, layer in enumerate(layers):
        for k, n in enumerate(layer):
            out[n] = (c, k - (len(layer) - 1) / 2)
    return out


def _fmt(x: object) -> str:
    return f"{x:g}" if isinstance(x, (int, float)) else str(x)


def draw_topology(
    topo,
    path: str | Path,
    mode: str | Mapping[str, object] | None = None,
    *,
    title: str | None = None,
) -> Path:
    """Draw ``topo`` (in ``mode``) to ``path`` (.svg, .png or .pdf), written atomically.

    Parameters
    ----------
    topo : Topology
        A valid topology.
    path : str or Path
        Output picture; the suffix picks the format.
    mode : str or mapping, optional
        A named mode or block -> state: clutches and gears are drawn in it.
    title : str, optional
        Title (default: the name, description and mode).

    Returns
    -------
    Path
        The file written.
    """
    fmt = check_format(path)
    try:
        import matplotlib
    except ImportError:
        raise ParameterError("draw needs matplotlib (the 'plot' extra)") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drivelines.fileio import write_atomic

    topo.validate()
    states = topo.parse_mode(topo.mode_mapping(mode) if isinstance(mode, str) else mode)
    places = layout(topo)
    n_cols = max(c for c, _ in places.values()) + 1
    rows = max(abs(r) for _, r in places.values())
    height = max(2 * rows + 1, 1)
    dy = _row_pitch(topo.blocks, places)
    with matplotlib.rc_context(
        {"svg.fonttype": "none", "font.size": 8, "svg.hashsalt": "drivelines"}
    ):
        fig, ax = plt.subplots(
            figsize=(max(6.0, 1.85 * n_cols), max(2.0, 0.85 * (height - 1) * dy + 2.0))
        )
        ax.set_aspect("equal")
        ax.axis("off")
        xy = {n: (c * _DX, -r * dy) for n, (c, r) in places.items()}
        blocks = topo.blocks
        for name, block in blocks.items():
            _draw_block(ax, block, xy[name], states.get(name))
        for c in topo.resolved_connections([]):
            _draw_edge(ax, blocks, xy, c)
        wheels = [n for n, b in blocks.items() if isinstance(b, Wheel)]
        if len(wheels) > 1:  # several wheel blocks roll on one body: tie them visibly
            xw = max(xy[n][0] for n in wheels) + 0.95
            ys = [xy[n][1] for n in wheels]
            ax.plot([xw, xw], [min(ys), max(ys)], color="#555555", lw=1.2, ls="--", zorder=1)
            for n in wheels:
                ax.plot(
                    [xy[n][0] + 0.45, xw],
                    [xy[n][1]] * 2,
                    color="#555555",
                    lw=1.2,
                    ls="--",
                    zorder=1,
                )
            _label(ax, xw + 0.22, sum(ys) / len(ys), "one body\n(no slip)", fontsize=7, rotation=90)
        ax.set_xlim(-_DX * 0.5, (n_cols - 0.5) * _DX + (0.9 if len(wheels) > 1 else 0.0))
        top = max(y + _height(blocks[n]) / 2 for n, (_, y) in xy.items()) + 0.15
        bottom = min(y - _height(blocks[n]) / 2 for n, (_, y) in xy.items()) - 0.15
        ax.set_ylim(bottom, top)
        if title is None:
            title = topo.name + (f" — {topo.description}" if topo.description else "")
            if states:
                from drivelines.model.modes import named_matches

                named = named_matches(topo, states)
                title += (
                    "\nmode: "
                    + ", ".join(f"{k}={v}" for k, v in states.items())
                    + (f"  (named: {', '.join(named)})" if named else "")
                )
        ax.set_title(title, fontsize=9)
        meta = {"Date": None} if fmt in ("svg", "pdf") else {}
        try:
            return write_atomic(
                path,
                lambda fh: fig.savefig(fh, format=fmt, dpi=150, bbox_inches="tight", metadata=meta),
                binary=True,
            )
        finally:
            plt.close(fig)


def _height(block) -> float:
    """Drawn height of a block with its labels [drawing units]."""
    if isinstance(block, Planetary):
        return _H * 2.1 + 0.45
    if isinstance(block, Wheel):
        return 1.9
    return _H * 1.2 + 0.35


def _row_pitch(blocks, places) -> float:
    """One row pitch for the whole picture, so that straight lines stay straight, large
    enough for the tallest neighbours within a column."""
    pitch = _DY
    by_col: dict[int, list[tuple[float, str]]] = {}
    for n, (c, r) in places.items():
        by_col.setdefault(c, []).append((r, n))
    for members in by_col.values():
        members.sort()
        for (ra, a), (rb, b) in pairwise(members):
            need = (_height(blocks[a]) + _height(blocks[b])) / 2 + 0.25
            pitch = max(pitch, need / (rb - ra))
    return pitch


def _box(ax, x, y, w, h, face, *, rounded=False, hatch=None, edge="#333333"):
    from matplotlib.patches import FancyBboxPatch, Rectangle

    if rounded:
        patch = FancyBboxPatch(
            (x - w / 2, y - h / 2),
            w,
            h,
            boxstyle="round,pad=0.02,rounding_size=0.18",
            fc=face,
            ec=edge,
            lw=1.0,
            zorder=2,
        )
    else:
        patch = Rectangle(
            (x - w / 2, y - h / 2), w, h, fc=face, ec=edge, lw=1.0, zorder=2, hatch=hatch
        )
    ax.add_patch(patch)


def _label(ax, x, y, text, **kw):
    ax.text(x, y, text, ha="center", va="center", zorder=4, **kw)


def _draw_block(ax, block, at, state) -> None:
    from matplotlib.patches import Circle

    x, y = at
    name = block.name
    if isinstance(block, Mover):
        _box(ax, x, y, _W, _H, _ROLE_COLOURS.get(block.role, "#d9d9d9"), rounded=True)
        _label(ax, x, y + 0.13, name, weight="bold")
        _label(ax, x, y - 0.18, block.role, fontsize=7)
        if block.decoupled:
            _label(ax, x, y - _H / 2 - 0.15, "decoupled", fontsize=6.5, style="italic")
    elif isinstance(block, Clutch):
        _box(ax, x, y, _W * 0.8, _H, "white")
        gap = 0.03 if state == "engaged" else 0.16
        colour = "#2a9d8f" if state == "engaged" else "#e76f51"
        for sx in (-1, 1):
            ax.plot(
                [x + sx * gap] * 2,
                [y - 0.25, y + 0.25],
                color=colour,
                lw=3,
                solid_capstyle="butt",
                zorder=3,
            )
        ax.plot([x - _W * 0.4, x - gap], [y, y], color="#333333", lw=1, zorder=3)
        ax.plot([x + gap, x + _W * 0.4], [y, y], color="#333333", lw=1, zorder=3)
        _label(ax, x, y + _H / 2 + 0.16, f"{name}: {state}", color=colour)
    elif isinstance(block, Transmission):
        _box(ax, x, y, _W, _H * 1.2, "#fff3b0")
        n = len(block.ratios)
        ratio = block._ratio_value(state)
        _label(ax, x, y + 0.2, name, weight="bold")
        _label(ax, x, y - 0.08, f"gear {state} of {n}", fontsize=7)
        _label(ax, x, y - 0.3, f"i = {_fmt(ratio)}", fontsize=7)
    elif isinstance(block, Gear):
        _box(ax, x, y, _W, _H, "#ffe5a3")
        _label(ax, x, y + 0.13, name, weight="bold")
        _label(ax, x, y - 0.18, f"i = {_fmt(block.ratio)}", fontsize=7)
    elif isinstance(block, Shaft):
        if block.is_flexible:
            xs, ys = [x - _W / 2, x - 0.45], [y, y]
            for k in range(9):
                xs.append(x - 0.45 + 0.1 * (k + 0.5))
                ys.append(y + (0.16 if k % 2 == 0 else -0.16))
            xs += [x + 0.45, x + _W / 2]
            ys += [y, y]
            ax.plot(xs, ys, color="#6a4c93", lw=1.5, zorder=3)
            text = f"{name} (flexible)\nk = {_fmt(block.k)}"
            if block.c is not None:
                text += f", c = {_fmt(block.c)}"
            _label(ax, x, y + 0.42, text, fontsize=7)
        else:
            ax.plot(
                [x - _W / 2, x + _W / 2],
                [y, y],
                color="#555555",
                lw=4,
                solid_capstyle="butt",
                zorder=3,
            )
            _label(ax, x, y + 0.25, f"{name} (rigid)", fontsize=7)
    elif isinstance(block, Planetary):
        h = _H * 2.1
        _box(ax, x, y, _W, h, "#e0d4f5")
        _label(ax, x, y + h / 2 + 0.17, f"{name}  (γ = {_fmt(block.gamma)})", weight="bold")
        for port, fy in _PLANET_PORT_Y.items():
            py = y + fy * h / 2
            ax.plot([x - _W / 2, x - 0.35], [py, py], color="#6f5fa8", lw=0.8, zorder=2.5)
            ax.plot([x + 0.35, x + _W / 2], [py, py], color="#6f5fa8", lw=0.8, zorder=2.5)
            _label(ax, x, py, port, fontsize=7, color="#3b2f62")
    elif isinstance(block, Wheel):
        ax.add_patch(Circle((x, y), 0.45, fc="#adb5bd", ec="#333333", lw=1.5, zorder=2))
        ax.add_patch(Circle((x, y), 0.12, fc="#333333", zorder=3))
        _label(ax, x, y + 0.62, name, weight="bold")
        _label(
            ax, x, y - 0.72, f"r = {_fmt(block.radius)} m\nm = {_fmt(block.mass)} kg", fontsize=7
        )
    elif isinstance(block, Ground):
        _box(ax, x, y, _W * 0.7, _H * 0.6, "white", hatch="////")
        _label(ax, x, y + _H * 0.3 + 0.15, f"{name} (ground)", fontsize=7)
    else:
        _box(ax, x, y, _W, _H, "white")
        _label(ax, x, y, f"{name}\n({block.kind})")


def _anchor(blocks, xy, name, port, towards_x) -> tuple[float, float]:
    """Where a line meets a block: the side facing the other end, at the port's height."""
    x, y = xy[name]
    block = blocks[name]
    side = 1 if towards_x > x else -1 if towards_x < x else 1
    if isinstance(block, Planetary):
        return x + side * _W / 2, y + _PLANET_PORT_Y[port] * _H * 2.1 / 2
    if isinstance(block, Wheel):
        return x + side * 0.45, y
    if isinstance(block, Ground):
        return x + side * _W * 0.35, y
    if isinstance(block, Clutch):
        return x + side * _W * 0.4, y
    return x + side * _W / 2, y


def _draw_edge(ax, blocks, xy, c) -> None:
    (xa, _), (xb, _) = xy[c.source], xy[c.target]
    x1, y1 = _anchor(blocks, xy, c.source, c.source_port, xb)
    x2, y2 = _anchor(blocks, xy, c.target, c.target_port, xa)
    if abs(y1 - y2) < 1e-9:
        xs, ys = [x1, x2], [y1, y2]
    else:  # an elbow in the gap just before the target, clear of other columns' boxes
        gap = (_DX - _W) / 2
        xm = x2 - gap if x2 > x1 else x2 + gap if x2 < x1 else x1 + 0.3
        xs, ys = [x1, xm, xm, x2], [y1, y1, y2, y2]
    ax.plot(xs, ys, color="#333333", lw=1.2, zorder=1)
    ax.plot([x2], [y2], marker="o", ms=2.5, color="#333333", zorder=1)
