"""`explore_static(maps, out)`: one self-contained HTML file (Bokeh's scripts inlined, no server) with a map's
heatmap, hover included, and the runs of chosen cells against time: the marked gains and a sample of each
verdict (captured, not captured, diverged), re-simulated on MuJoCo C."""

from __future__ import annotations

import dataclasses
import html
from pathlib import Path

import numpy as np

from spong_mj.core.errors import InputError
from spong_mj.core.files import atomic_path, check_writable
from spong_mj.core.options import Option, check_keywords, declare
from spong_mj.core.text import ordinal
from spong_mj.explorer.views import (
    Map,
    diverged,
    label,
    limits,
    marks,
    nearest,
    open_maps,
    plane,
    plane_limits,
    plane_view,
)

MAX_STATIC_CELLS = 1_000_000  # cells a static file holds (a bigger plane is coarsened: the file stays small)


def chosen_cells(m: Map, variable_plane: tuple[str, str], n: int, seed: int = 0) -> list[dict[str, int]]:
    """Up to n cells (the other axes at index 0): the marked gains of the plane first, then in turn a captured, a
    not-captured and a diverged cell drawn at random (seeded) from the plane of the verdicts (captured's and status's,
    of the first plant of a robust map: the plant run), as long as there are such cells."""
    picked: list[dict[str, int]] = []

    def add(axes: tuple[str, str], iy: int, ix: int) -> None:
        index = {a: 0 for a in m.axes}
        index[axes[0]] = int(iy)
        if axes[1] in index:  # not PAD
            index[axes[1]] = int(ix)
        if index not in picked and len(picked) < n:
            picked.append(index)

    y, x = variable_plane
    for _, points, _ in marks(m):
        for kp, kd in points:
            iy, ix = nearest(m.coords(y), kp), nearest(m.coords(x), kd)
            if iy is not None and ix is not None:
                add((y, x), iy, ix)
    if "captured" not in m.variables:
        return picked
    rng = np.random.default_rng(seed)
    cy, cx, captured = plane(m, "captured", {})
    captured = captured > 0
    bad = diverged(m, {}, dims=m.dims["captured"])
    bad = np.zeros_like(captured) if bad is None else bad
    pools = [list(zip(*np.nonzero(b))) for b in (captured & ~bad, ~captured & ~bad, bad)]
    pools = [[pool[i] for i in rng.permutation(len(pool))] for pool in pools]
    while len(picked) < n and any(pools):
        for pool in pools:
            if pool:
                add((cy, cx), *pool.pop())
    return picked


@declare(
    variable=Option("the variable the heatmap shows (default: the time to capture, or the map's score)", kind="text",
                    optional=True),
    cells=Option("cells whose runs the file holds (the marked gains, then a sample of each verdict)", kind="whole",
                 minimum=0, maximum=32),
)
def explore_static(maps, out: str | Path, *, variable: str | None = None, cells: int = 8) -> Path:
    """Write the explorer's view of a map as one HTML file that opens with no server (the first map given; its
    cells re-simulated on MuJoCo C).  Returns the path written (atomically)."""
    from bokeh.embed import file_html
    from bokeh.layouts import column, row
    from bokeh.models import Div
    from bokeh.resources import INLINE

    from spong_mj.explorer.cells import CellRunner, refusal
    from spong_mj.explorer.figures import RUN_COLORS, Heatmap, add_run, trace_figures
    from spong_mj.explorer.page import heading
    from spong_mj.explorer.server import as_sources

    values = check_keywords(explore_static, "explore_static", cells=cells)
    path = check_writable(out, (".html",))
    m = open_maps(as_sources(maps))[0]
    variable = variable or m.default_variable()
    if variable not in m.variables:
        raise InputError(f"variable {variable!r}: allowed {', '.join(m.variables)}", options=("variable",),
                         context="explore_static")
    view = plane_view(m, variable, {}, None, max_cells=MAX_STATIC_CELLS)
    scale = limits(view.values) if view.win.step == 1 else plane_limits(m, variable, {})  # the whole plane's
    view = dataclasses.replace(view, limits=scale)
    y, x = view.y, view.x
    heat = Heatmap("heatmap")
    coarse = f"; every {ordinal(view.win.step)} cell" if view.win.step > 1 else ""
    heat.show(m, view, variable=variable, title=f"{m.name}: {label(variable)}{coarse}")
    figs = trace_figures()
    rows = []
    why = refusal(m)
    runs = []
    if why is None and values["cells"]:
        runner = CellRunner([m], video=False)
        try:
            runs = [runner.run(m.name, index) for index in chosen_cells(m, (y, x), values["cells"])]
        finally:
            runner.close()
    for k, run in enumerate(runs):
        color = RUN_COLORS[k % len(RUN_COLORS)]
        gains = ", ".join(f"{a} = {v:g}" for a, v in run.cell.items())
        add_run(figs, run.samples, color, legend=gains)
        rows.append(f"<tr><td style='color:{color};font-size:18px'>■</td><td>{html.escape(gains)}:"
                    f" {html.escape(run.map_verdict)}; {html.escape(run.run_verdict)}</td></tr>")
    cells = [dict(zip(m.axes, r.index)) for r in runs]
    heat.mark_clicked([(*heat.page_point(m, y, x, c[y], c.get(x, 0)), RUN_COLORS[k % len(RUN_COLORS)])
                       for k, c in enumerate(cells)])
    for fig in figs.values():
        if runs:
            fig.legend.click_policy = "hide"
            fig.legend.label_text_font_size = "7pt"
            fig.legend.visible = fig is figs["angles"]
    note = html.escape(why) if why else "q1 solid, q2 dashed; click a legend entry to hide a run"
    text = Div(name="runs", width=560, text=f"<table>{''.join(rows)}</table><small>{note}</small>")
    title = Div(text=html.escape(heading(m)), name="title")
    layout = row(column(title, heat.fig), column(text, *figs.values()))
    with atomic_path(path) as tmp:
        Path(tmp).write_text(file_html(layout, resources=INLINE, title=f"spong_mj: {m.name}"), encoding="utf-8")
    return path
