"""The served page: one Bokeh document per browser tab, over the maps named on the command line.

Controls pick the map (or two side by side, or their difference), the variable and the value of every axis beyond
the heatmap's two; a click on a cell re-simulates it on MuJoCo C (`spong_mj.explorer.cells`) and draws it in
the time plots (up to MAX_RUNS overlaid), then plays its video; the view is kept in the page's URL
(`spong_mj.explorer.links.View`), so a link reopens it.  Zooming into a big map fetches its finer cells.
"""

from __future__ import annotations

import asyncio
import functools
import html

import numpy as np
from bokeh.events import DocumentReady, RangesUpdate, Tap
from bokeh.layouts import column, row
from bokeh.models import Button, ColumnDataSource, CustomJS, Div, Range1d, Select

from spong_mj.core.errors import InputError
from spong_mj.core.text import ordinal
from spong_mj.explorer.cells import CellRun, CellRunner, refusal
from spong_mj.explorer.figures import RUN_COLORS, TRACES, Heatmap, trace_figures
from spong_mj.explorer.links import View
from spong_mj.explorer.views import (
    MAX_RUNS,
    MAX_VIEW_CELLS,
    TITLE,
    Map,
    difference,
    difference_view,
    disagreeing,
    index_ranges,
    label,
    limits,
    nearest,
    plane_axes,
    plane_limits,
    plane_shape,
    plane_view,
    same_axes,
    slice_key,
)

MAX_MARKED = 5000  # disagreeing cells marked one by one (more: counted in the title)
CLICK_HINT = "<i>click a cell: it runs on MuJoCo C here</i>"


def heading(m: Map) -> str:
    """The map's title as the PNG writes it (a score map: its description)."""
    from spong_mj.viz.labels import map_title

    try:
        return f"{m.name}: " + map_title(m.attrs, m.read("captured", ())).replace("\n", "; ")
    except KeyError:
        return f"{m.name}: {m.attrs.get('description', m.attrs.get('kind', 'map'))}"


class Page:
    """The document of one tab: its controls, heatmaps, time plots, runs and the view in its URL."""

    def __init__(self, maps: list[Map], runner: CellRunner, view: View):
        """The page's models, in no document yet (so they may be built on another thread); `attach` shows them."""
        self.doc = None
        self.maps, self.runner, self.initial_view = maps, runner, view
        self.mode = view.map
        self.variable = view.variable or self.primary.default_variable()
        self.picks = dict(view.picks)
        self.runs: list[tuple[int, CellRun]] = []  # (its slot in the time plots, the run), oldest first
        self.scales: dict[tuple, tuple[float, float] | None] = {}  # by (map, variable, slice): a zoom reads its window
        modes = [(str(i), m.name) for i, m in enumerate(maps)]
        if len(maps) > 1:
            modes += [("side", f"{maps[0].name} | {maps[1].name}"), ("diff", f"{maps[1].name} − {maps[0].name}")]
        self.map_select = Select(title="map", value=self.mode, options=modes, name="map-select", width=260)
        self.variable_select = Select(title="variable", name="variable-select", width=200)
        self.clear_button = Button(label="clear runs", name="clear", width=100, align="end")
        # the second heatmap (two maps side by side) only where two maps are named: a page's models are built,
        # sent and drawn by the browser before the heatmap shows
        self.heats = [Heatmap("heatmap")] + ([Heatmap("heatmap-2")] if len(maps) > 1 else [])
        # the time plots (half of the page's models: built, sent and laid out by the browser before its heatmap
        # shows) come once the page is shown (`add_time_plots`), with a data source per run slot
        self.traces: dict[str, object] = {}
        self.slots = [ColumnDataSource({"t": [], "q1": [], "q2": [], "tau": [], "energy": [], "mode": []})
                      for _ in range(MAX_RUNS)]
        self.runs_div = Div(name="runs", width=560, text=CLICK_HINT)
        self.video_div = Div(name="video", width=340)
        self.message = Div(name="message", width=560, styles={"color": "#b00020"})
        self.title = Div(text="", name="title")
        self.state = Div(name="state", visible=False)
        self.state.js_on_change("text", CustomJS(code="window.history.replaceState(null, '', cb_obj.text)"))
        for k, heat in enumerate(self.heats):
            heat.fig.on_event(Tap, functools.partial(self.on_tap, k))
            heat.fig.on_event(RangesUpdate, functools.partial(self.on_range, k))
        self.map_select.on_change("value", lambda _a, _o, new: self.set_mode(new))
        self.variable_select.on_change("value", lambda _a, _o, new: self.set_variable(new))
        self.clear_button.on_click(self.clear)
        self.controls = row(self.map_select, self.variable_select, self.clear_button)
        left = column(self.title, self.controls, row(*[h.fig for h in self.heats]), self.message)
        self.right = column(self.runs_div, self.video_div)
        self.set_mode(self.mode, keep_picks=True)
        self.root = column(row(left, self.right), self.state)

    def attach(self, doc) -> "Page":
        """Show the page in the tab's document (once drawn: the document indexes its models once) and run the
        cells its view names."""
        self.doc = doc
        doc.add_root(self.root)
        doc.title = TITLE
        doc.on_event(DocumentReady, lambda _event: self.add_time_plots())
        for idx in self.initial_view.cells[:MAX_RUNS]:
            self.request(self.primary, dict(zip(self.primary.axes, idx)))
        return self

    # --- what is shown ----------------------------------------------------------------------------------------

    @property
    def primary(self) -> Map:
        return self.maps[0] if self.mode in ("side", "diff") else self.maps[int(self.mode)]

    def shown(self) -> list[Map]:
        return self.maps[:2] if self.mode == "side" else [self.primary]

    def add_time_plots(self) -> None:
        """The time plots, each slot's lines in its colour (q1 solid, q2 dashed), below the runs; once."""
        if self.traces:
            return
        self.traces = trace_figures()
        for slot, source in enumerate(self.slots):
            for name, _, keys in TRACES:
                for k, dash in zip(keys, ("solid", "dashed")):
                    self.traces[name].line("t", k, source=source, color=RUN_COLORS[slot], line_dash=dash,
                                           line_width=1.6)
        self.right.children = [*self.right.children, *self.traces.values()]

    def set_mode(self, mode: str, keep_picks: bool = False) -> None:
        self.mode = mode
        variables = [v for v in self.primary.variables if all(v in m.variables for m in self.maps[:2])] \
            if mode in ("side", "diff") else list(self.primary.variables)
        if self.variable not in variables:
            self.variable = self.primary.default_variable() if self.primary.default_variable() in variables \
                else variables[0]
        self.variable_select.options = [(v, label(v)) for v in variables]
        self.variable_select.value = self.variable
        if not keep_picks:
            self.picks = {}
        slices = [self._slice_select(a) for a in self.primary.slice_axes() if len(self.primary.coords(a)) > 1]
        self.controls.children = [self.map_select, self.variable_select, *slices, self.clear_button]
        if len(self.heats) > 1:
            self.heats[1].fig.visible = mode == "side"
            linked = mode == "side" and same_axes(*self.maps[:2])  # zoom and pan together over the same axes
            self.heats[1].fig.x_range = self.heats[0].fig.x_range if linked else Range1d(0, 1)
            self.heats[1].fig.y_range = self.heats[0].fig.y_range if linked else Range1d(0, 1)
        self.title.text = "<br>".join(html.escape(heading(m)) for m in self.shown())
        self.draw()

    def _slice_select(self, axis: str) -> Select:
        values = self.primary.coords(axis)
        k = int(self.picks.get(axis, 0))
        select = Select(title=axis, value=str(k), options=[(str(i), f"{v:g}") for i, v in enumerate(values)],
                        width=90, name=f"slice-{axis}")
        select.on_change("value", lambda _a, _o, new, axis=axis: self.set_pick(axis, int(new)))
        return select

    def set_variable(self, variable: str) -> None:
        if variable == self.variable:  # set_mode set it and draws itself
            return
        self.variable = variable
        self.draw(reset_range=False)

    def set_pick(self, axis: str, k: int) -> None:
        self.picks[axis] = k
        self.draw(reset_range=False)

    def draw(self, reset_range: bool = True, only: int | None = None, ranges=None) -> None:
        """Draw the heatmap(s) of the variable under the slice: the window in view, coarsened where large."""
        self.message.text = ""
        if self.mode == "diff":
            a, b = self.maps[:2]
            try:
                scale, (oy, ox, off) = self.difference_scale(a, b)
                sight = ranges or (self.sight(0, a) if not reset_range else (None, None))
                view = difference_view(a, b, self.variable, self.picks, scale, *sight)
            except InputError as error:
                self.message.text = html.escape(str(error))
                return
            title = (f"{b.name} − {a.name}, {label(self.variable)}: {int(off.sum())} of {off.size} cells disagree on"
                     " capture (x)")
            self.heats[0].show(a, view, variable=self.variable, title=title, diff=True, reset_range=reset_range)
            win, pts = view.win, []
            if (oy, ox) == (view.y, view.x):  # the verdicts' plane is the shown one (not a robust map's other slice)
                iy, ix = np.nonzero(win.take(off))
                pts = [self.heats[0].page_point(a, view.y, view.x, win.y0 + i * win.step, win.x0 + j * win.step)
                       for i, j in zip(iy[:MAX_MARKED], ix[:MAX_MARKED])]
            self.heats[0].mark_disagreeing(pts)
        else:
            for k, m in enumerate(self.shown()):
                if only is not None and k != only:
                    continue
                sight = ranges or (self.sight(k, m) if not reset_range else (None, None))
                view = plane_view(m, self.variable, self.picks, self.scale(m), *sight)
                step = view.win.step
                coarse = f"; every {ordinal(step)} cell shown: zoom in for all" if step > 1 else ""
                self.heats[k].show(m, view, variable=self.variable, title=f"{m.name}: {label(self.variable)}{coarse}",
                                   reset_range=reset_range)
                self.heats[k].mark_disagreeing([])
        self.mark_runs()
        self.update_url()

    def scale(self, m: Map) -> tuple[float, float] | None:
        """The colour scale of the variable's whole plane under the slice (read once per map, variable and slice)."""
        key = (m.name, self.variable, slice_key(m, self.variable, self.picks))
        if key not in self.scales:
            self.scales[key] = plane_limits(m, self.variable, self.picks)
        return self.scales[key]

    def difference_scale(self, a: Map, b: Map):
        """The colour scale of the whole difference and the cells whose verdicts differ (y, x, cells), read once per
        variable and slice (InputError: maps that cannot be compared)."""
        key = ("−", a.name, b.name, self.variable, tuple(sorted(self.picks.items())))
        if key not in self.scales:
            self.scales[key] = (limits(difference(a, b, self.variable, self.picks)[2]),
                                disagreeing(a, b, self.picks))
        return self.scales[key]

    def sight(self, k: int, m: Map, spans=None) -> tuple:
        """The index ranges heatmap k shows of a big map (its finer cells) in page ranges spans ((x0, x1), (y0, y1);
        None: the figure's, the page's zoom), else (None, None)."""
        fig = self.heats[k].fig
        spans = spans or ((fig.x_range.start, fig.x_range.end), (fig.y_range.start, fig.y_range.end))
        if np.prod(plane_shape(m, self.variable)) <= MAX_VIEW_CELLS or None in (*spans[0], *spans[1]):
            return None, None
        return index_ranges(m, *plane_axes(m, m.dims[self.variable]), *spans)

    def on_range(self, k: int, event) -> None:
        """A zoom or pan ended: send the finer cells of a big map's window."""
        m = self.maps[0] if self.mode == "diff" else self.shown()[min(k, len(self.shown()) - 1)]
        ranges = self.sight(k, m, ((event.x0, event.x1), (event.y0, event.y1)))
        if ranges != (None, None):
            self.draw(reset_range=False, only=k, ranges=ranges)

    # --- clicks and runs --------------------------------------------------------------------------------------

    def on_tap(self, k: int, event) -> None:
        m = self.maps[0] if self.mode == "diff" else self.shown()[min(k, len(self.shown()) - 1)]
        y, x = plane_axes(m, m.dims[self.variable])
        iy, ix = nearest(m.coords(y), event.y), nearest(m.coords(x), event.x)
        if iy is None or ix is None:
            return
        index = {a: int(self.picks.get(a, 0)) for a in m.axes}
        index[y] = iy
        if x in index:  # not PAD
            index[x] = ix
        self.request(m, index)
        if self.mode == "diff":
            self.request(self.maps[1], index)

    def request(self, m: Map, index: dict) -> None:
        why = refusal(m)
        if why:
            self.message.text = html.escape(why)
            return
        try:
            future = self.runner.submit_run(m.name, index)
        except InputError as error:
            self.message.text = html.escape(str(error))
            return
        self.message.text = "running " + html.escape(", ".join(f"{a} = {m.coords(a)[i]:g}" for a, i in index.items()))

        async def wait():
            try:
                run = await asyncio.wrap_future(future)
            except Exception as error:  # noqa: BLE001 (a failed run is shown, the page stays)
                self.doc.add_next_tick_callback(functools.partial(self.show_message, f"the run failed: {error}"))
                return
            self.doc.add_next_tick_callback(functools.partial(self.show_run, run))

        from bokeh.document import without_document_lock

        self.doc.add_next_tick_callback(without_document_lock(wait))

    def show_message(self, text: str) -> None:
        self.message.text = html.escape(text)

    def show_run(self, run: CellRun) -> None:
        self.message.text = ""
        same = [e for e in self.runs if (e[1].map, e[1].index) == (run.map, run.index)]
        if same:  # shown already: listed last, its lines as they are
            self.runs = [e for e in self.runs if e is not same[0]] + same
        else:  # a slot of its own (the oldest run's where all are taken): only that slot's lines are sent
            if len(self.runs) == MAX_RUNS:
                self.runs.pop(0)
            slot = min(set(range(MAX_RUNS)) - {k for k, _ in self.runs})
            self.runs.append((slot, run))
            self.slots[slot].data = dict(run.samples)
        self.add_time_plots()  # where the page was not shown yet
        t = run.samples["t"]
        self.traces["angles"].x_range.update(start=float(t[0]), end=float(t[-1]))
        rows = []
        for k, r in self.runs:
            gains = ", ".join(f"{a} = {v:g}" for a, v in r.cell.items())
            rows.append(f"<tr><td style='color:{RUN_COLORS[k]};font-size:18px'>■</td><td><b>{html.escape(r.map)}</b>"
                        f" {html.escape(gains)}<br>{html.escape(r.map_verdict)}<br>{html.escape(r.run_verdict)}"
                        "</td></tr>")
        values = ", ".join(f"{label(v)} {val:.4g}" for v, val in run.values.items())
        self.runs_div.text = (f"<table>{''.join(rows)}</table><small>map values of the last cell: {html.escape(values)}"
                              "; q1 solid, q2 dashed</small>")
        self.mark_runs()
        self.update_url()
        self.video_div.text = f"<i>rendering the video of {html.escape(', '.join(f'{a} = {v:g}' for a, v in run.cell.items()))} …</i>"
        try:
            future = self.runner.submit_video(run)
        except InputError as error:
            self.video_div.text = f"<i>{html.escape(str(error))}</i>"
            return

        async def wait():
            try:
                url = await asyncio.wrap_future(future)
            except Exception as error:  # noqa: BLE001
                self.doc.add_next_tick_callback(functools.partial(self.show_video, run, None, str(error)))
                return
            self.doc.add_next_tick_callback(functools.partial(self.show_video, run, url, ""))

        from bokeh.document import without_document_lock

        self.doc.add_next_tick_callback(without_document_lock(wait))

    def show_video(self, run: CellRun, url: str | None, error: str) -> None:
        if not self.runs or (self.runs[-1][1].map, self.runs[-1][1].index) != (run.map, run.index):
            return  # a later click's video is on its way
        if url is None:
            self.video_div.text = f"<i>no video: {html.escape(error)}</i>"
            return
        cell = ", ".join(f"{a} = {v:g}" for a, v in run.cell.items())
        self.video_div.text = (f"<video controls autoplay muted loop playsinline width='320' src='{url}'></video>"
                               f"<br><small>{html.escape(run.map)}: {html.escape(cell)}</small>")

    def mark_runs(self) -> None:
        for k, heat in enumerate(self.heats):
            m = self.maps[0] if self.mode == "diff" else self.shown()[min(k, len(self.shown()) - 1)]
            y, x = plane_axes(m, m.dims[self.variable])
            pts = []
            for j, r in self.runs:
                idx = dict(zip(self.maps_by_name(r.map).axes, r.index))
                if r.map == m.name and all(idx.get(a, 0) == self.picks.get(a, 0) for a in m.axes if a not in (y, x)):
                    px, py = heat.page_point(m, y, x, idx[y], idx.get(x, 0))
                    pts.append((px, py, RUN_COLORS[j]))
            heat.mark_clicked(pts)

    def maps_by_name(self, name: str) -> Map:
        return next(m for m in self.maps if m.name == name)

    def clear(self) -> None:
        self.runs = []
        for slot in self.slots:
            slot.data = {k: [] for k in slot.data}
        self.runs_div.text = CLICK_HINT
        self.video_div.text = ""
        self.mark_runs()
        self.update_url()

    def update_url(self) -> None:
        cells = tuple(r.index for _, r in self.runs if r.map == self.primary.name)
        picks = tuple((a, int(k)) for a, k in self.picks.items())
        self.state.text = View(self.mode, self.variable, picks, cells).query()
