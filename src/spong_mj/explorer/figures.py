"""The explorer's Bokeh figures: a map's heatmap (any variable, hover with every variable of the cell, the
paper's and documented gains marked, diverged cells black, clicked and disagreeing cells marked) and the clicked
runs against time (q1, q2, the torque, the energy, the mode).  Used by the served page and the static file."""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
from bokeh.models import (
    BasicTicker,
    ColorBar,
    ColumnDataSource,
    FixedTicker,
    HoverTool,
    LinearColorMapper,
    Range1d,
)
from bokeh.palettes import Category10_10, RdBu11, Viridis256
from bokeh.plotting import figure

from spong_mj.explorer.views import PAD, Map, PlaneView, axis_label, grid, label, marks, uniform
from spong_mj.viz.labels import NOT_CAPTURED

RUN_COLORS = Category10_10
TRACES = (("angles", "q1, q2 [rad]", ("q1", "q2")), ("torque", "τ [N m]", ("tau",)),
          ("energy", "energy [J]", ("energy",)), ("mode", "mode (1: balance)", ("mode",)))


class Heatmap:
    """One heatmap figure: an image of the window's cells (`name`-image in the document), the diverged cells
    over it, the marks, the clicked cells and, for a difference, the disagreeing cells."""

    def __init__(self, name: str, *, width: int = 560, height: int = 460):
        self.name = name
        self.mapper = LinearColorMapper(palette=Viridis256, nan_color=NOT_CAPTURED)
        self.source = ColumnDataSource({"image": [], "x": [], "y": [], "dw": [], "dh": []})
        self.diverged_source = ColumnDataSource({"image": [], "x": [], "y": [], "dw": [], "dh": []})
        self.fig = figure(width=width, height=height, tools="pan,wheel_zoom,box_zoom,reset,save",
                          active_scroll="wheel_zoom", x_range=Range1d(0, 1), y_range=Range1d(0, 1), name=f"{name}-figure",
                          toolbar_location="above")
        self.image = self.fig.image(image="image", x="x", y="y", dw="dw", dh="dh", source=self.source,
                                    color_mapper=self.mapper, name=f"{name}-image")
        black = LinearColorMapper(palette=["rgba(0,0,0,0)", "black"], low=0, high=1, nan_color="rgba(0,0,0,0)")
        self.fig.image(image="image", x="x", y="y", dw="dw", dh="dh", source=self.diverged_source, color_mapper=black)
        self.marks_source = ColumnDataSource({"x": [], "y": [], "color": [], "label": []})
        self.fig.scatter("x", "y", source=self.marks_source, marker="star", size=16, fill_color="color",
                         line_color="black", legend_field="label")
        self.fig.legend.location = "top_right"
        self.fig.legend.label_text_font_size = "8pt"
        self.fig.legend.background_fill_alpha = 0.7
        self.clicked = ColumnDataSource({"x": [], "y": [], "color": []})
        self.fig.scatter("x", "y", source=self.clicked, marker="square", size=13, fill_alpha=0, line_width=3,
                         line_color="color")
        self.disagree = ColumnDataSource({"x": [], "y": []})
        self.fig.scatter("x", "y", source=self.disagree, marker="x", size=7, line_color="#d62728", line_width=2)
        self.colorbar = ColorBar(color_mapper=self.mapper, width=12, title="")
        self.fig.add_layout(self.colorbar, "right")
        self.hover = HoverTool(renderers=[self.image], tooltips=[])
        self.fig.add_tools(self.hover)
        self.fig.xaxis.axis_label_text_font_style = self.fig.yaxis.axis_label_text_font_style = "normal"

    def show(self, m: Map, view: PlaneView, *, variable: str, title: str, diff: bool = False,
             reset_range: bool = True) -> None:
        """Draw a plane's window (`view`: its cells, their hover columns, the diverged ones, the colour scale)."""
        y, x, win, part = view.y, view.x, view.win, view.values
        ys, xs = m.coords(y), m.coords(x)
        (cy, wy), (cx, wx) = grid(ys), grid(xs)
        x0, y0 = cx + (win.x0 - 0.5) * wx, cy + (win.y0 - 0.5) * wy
        dw, dh = part.shape[1] * win.step * wx, part.shape[0] * win.step * wy
        data = {"image": [part.astype(np.float32)], "x": [x0], "y": [y0], "dw": [dw], "dh": [dh]}
        yy, xx = np.meshgrid(ys[win.y0:win.y1:win.step], xs[win.x0:win.x1:win.step], indexing="ij")
        data["axis_y"], data["axis_x"] = [yy.astype(np.float32)], [xx.astype(np.float32)]
        for i, v in enumerate(view.columns.values()):
            data[f"v_{i}"] = [v.astype(np.float32)]
        self.source.data = data
        if view.diverged is not None and view.diverged.any():
            self.diverged_source.data = {**{k: data[k] for k in ("x", "y", "dw", "dh")},
                                         "image": [view.diverged.astype(np.float32)]}
        else:
            self.diverged_source.data = {"image": [], "x": [], "y": [], "dw": [], "dh": []}
        lo, hi = view.limits or (0.0, 1.0)
        if diff:
            top = max(abs(lo), abs(hi)) if view.limits and max(abs(lo), abs(hi)) > 0 else 1.0
            self.mapper.update(palette=list(reversed(RdBu11)), low=-top, high=top)
        else:
            palette = list(reversed(Viridis256)) if variable == "t_capture" else Viridis256
            self.mapper.update(palette=palette, low=lo, high=hi if hi > lo else lo + 1)
        self.colorbar.title = ("difference of " if diff else "") + label(variable)
        axes = [(axis_label(y), "@axis_y{0.[0000]}")] + ([(axis_label(x), "@axis_x{0.[0000]}")] if x != PAD else [])
        self.hover.tooltips = axes + [
            (text, f"@v_{i}{{0.[000]}}") for i, text in enumerate(view.columns)]
        self.fig.title.text = title
        self.fig.xaxis.axis_label, self.fig.yaxis.axis_label = axis_label(x), axis_label(y)
        self.fig.xaxis.visible = x != PAD  # a map of one axis: one column
        if reset_range:
            full_x = (cx - 0.5 * wx, cx + (len(xs) - 0.5) * wx)
            full_y = (cy - 0.5 * wy, cy + (len(ys) - 0.5) * wy)
            self.fig.x_range.update(start=full_x[0], end=full_x[1], bounds=full_x)
            self.fig.y_range.update(start=full_y[0], end=full_y[1], bounds=full_y)
            for axis, values_, ax in ((x, xs, self.fig.xaxis), (y, ys, self.fig.yaxis)):
                index_ticks(ax, values_)
        pts = [(kp, kd, color, text) for text, points, color in marks(m) for kp, kd in points] if (y, x) == (
            "kp", "kd") else []
        self.marks_source.data = {"x": [p[1] for p in pts], "y": [p[0] for p in pts], "color": [p[2] for p in pts],
                                  "label": [p[3] for p in pts]}
        self.fig.legend.visible = bool(pts)

    def page_point(self, m: Map, y: str, x: str, iy: int, ix: int) -> tuple[float, float]:
        """The page coordinates (x, y) of a cell's centre."""
        (cy, wy), (cx, wx) = grid(m.coords(y)), grid(m.coords(x))
        return cx + ix * wx, cy + iy * wy

    def mark_clicked(self, points: Sequence[tuple[float, float, str]]) -> None:
        self.clicked.data = {"x": [p[0] for p in points], "y": [p[1] for p in points], "color": [p[2] for p in points]}

    def mark_disagreeing(self, points: Sequence[tuple[float, float]]) -> None:
        self.disagree.data = {"x": [p[0] for p in points], "y": [p[1] for p in points]}


def index_ticks(axis, values: np.ndarray) -> None:
    """An axis drawn at cell indices (not evenly spaced values) ticked with the values: at most 8 ticks."""
    if uniform(values):
        axis.ticker = BasicTicker()
        axis.major_label_overrides = {}
        return
    ticks = sorted(set(np.linspace(0, len(values) - 1, min(8, len(values))).round().astype(int).tolist()))
    axis.ticker = FixedTicker(ticks=ticks)
    axis.major_label_overrides = {k: f"{values[k]:.3g}" for k in ticks}


def trace_figures(width: int = 560, height: int = 150) -> dict[str, object]:
    """The four time plots sharing one time axis, by name (TRACES)."""
    figs = {}
    shared = None
    for name, ylabel, _ in TRACES:
        fig = figure(width=width, height=height, tools="pan,wheel_zoom,box_zoom,reset,save", name=f"trace-{name}",
                     x_range=shared if shared is not None else Range1d(0, 1), toolbar_location="right")
        shared = shared or fig.x_range
        fig.yaxis.axis_label = ylabel
        fig.yaxis.axis_label_text_font_style = "normal"
        figs[name] = fig
    figs[TRACES[-1][0]].xaxis.axis_label = "t [s]"
    return figs


def add_run(figs: Mapping[str, object], samples: Mapping[str, np.ndarray], color: str, legend: str | None = None):
    """Draw one run's samples into the time plots; returns its data source (q1 solid, q2 dashed)."""
    source = ColumnDataSource({k: np.asarray(v) for k, v in samples.items()})
    extra = {"legend_label": legend} if legend else {}
    for name, _, keys in TRACES:
        for k, dash in zip(keys, ("solid", "dashed")):
            figs[name].line("t", k, source=source, color=color, line_dash=dash, line_width=1.6, **extra)
    t = np.asarray(samples["t"])
    figs["angles"].x_range.update(start=float(t[0]), end=float(t[-1]))
    return source
