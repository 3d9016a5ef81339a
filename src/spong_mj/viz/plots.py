"""Matplotlib helpers shared by the figures, the gain maps and the basin slices.

Figures are `matplotlib.figure.Figure` objects drawn without pyplot, so nothing
here selects a backend or keeps global figure state: PNGs are written by Agg,
whatever backend the user's session has.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from spong_mj.control.metrics import COMPLETED
from spong_mj.control.supervisor import BALANCE
from spong_mj.core.errors import InputError
from spong_mj.core.text import ordinal
from spong_mj.model.params import AcrobotParams
from spong_mj.viz.labels import (
    DIVERGED_COLOR,
    GAIN_UNITS,
    NOT_CAPTURED,
    edges,
    gain_label,
    gain_marks,
    geometric,
    map_title,
    pretty,
)

SWING_COLOR = "#1f5fb4"
BALANCE_COLOR = "#d2691e"


__all__ = ["Figure", "Line2D", "colormap", "save", "plot_map", "edges", "link_points", "stick_strip",
           "mark_switches", "wrap_2pi", "wrap_pi", "pretty", "gain_label", "geometric", "set_scale", "status_legend",
           "NOT_CAPTURED", "gain_marks", "map_title"]

def colormap(name: str):
    return matplotlib.colormaps[name]


def save(fig: Figure, path: str | Path) -> Path:
    """Save a figure atomically, as its suffix says (.pdf, .svg; PNG otherwise)."""
    from spong_mj.core.files import atomic_path

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, bbox_inches="tight", format=path.suffix[1:] if path.suffix in (".pdf", ".svg") else "png")
    return path


def link_points(params: AcrobotParams, q1, q2):
    """Shoulder, elbow and tip (x, z) for paper angles (arrays): shapes (..., 3, 2)."""
    q1, q2 = np.asarray(q1), np.asarray(q2)
    elbow = np.stack([params.l1 * np.cos(q1), params.l1 * np.sin(q1)], -1)
    tip = elbow + np.stack([params.l2 * np.cos(q1 + q2), params.l2 * np.sin(q1 + q2)], -1)
    return np.stack([np.zeros_like(elbow), elbow, tip], -2)


def stick_strip(ax, t, x, mode, params: AcrobotParams, n: int = 14, t_range=None):
    """The Acrobot drawn at n instants of t_range along the time axis of `ax` (like the paper's swing-up
    figures): each frame's shoulder at its time [s]; frames in swing-up mode blue, in balance mode orange."""
    lo, hi = t_range or (t[0], t[-1])
    slot = (hi - lo) / n
    idx = np.searchsorted(t, lo + slot * (np.arange(n) + 0.5)).clip(0, len(t) - 1)
    reach = params.l1 + params.l2
    scale = slot / (1.15 * reach)  # s per m: neighbouring frames 1.15 x the arm's reach apart
    for k in idx:
        pts = link_points(params, x[k, 0], x[k, 1]) * scale + [t[k], 0.0]
        color = BALANCE_COLOR if mode[k] == BALANCE else SWING_COLOR
        ax.plot(pts[:, 0], pts[:, 1], "-", color=color, lw=2.2, solid_capstyle="round")
        ax.plot(pts[0, 0], pts[0, 1], "ko", ms=3)
        ax.plot(pts[2, 0], pts[2, 1], "o", color="#c0158f", ms=3.5)
    ax.axhline(0, color="0.8", lw=0.6, zorder=0)
    ax.set_xlim(lo - 0.4 * slot, hi + 0.4 * slot)  # the outer frames' arms
    ax.set_aspect("equal", adjustable="datalim")  # the y range follows from the frames' size
    ax.yaxis.set_visible(False)
    for side in ("left", "right", "top"):
        ax.spines[side].set_visible(False)
    ax.set_xlabel("t [s]")
    ax.plot([], [], "-", color=SWING_COLOR, label="swing-up")
    ax.plot([], [], "-", color=BALANCE_COLOR, label="LQR balance")
    ax.legend(loc="lower left", bbox_to_anchor=(0, 1), fontsize=7, frameon=False, ncol=2)


def mark_switches(ax, t, mode, label: bool = True):
    """Vertical lines where the supervisor switched mode."""
    idx = np.nonzero(np.diff(mode) != 0)[0] + 1
    for i, k in enumerate(idx):
        to_balance = mode[k] == BALANCE
        ax.axvline(t[k], color=BALANCE_COLOR if to_balance else SWING_COLOR, ls="--", lw=1,
                   label=("switch to LQR" if to_balance else "release") if label and i < 2 else None)


def wrap_2pi(a):
    """Angles modulo 2 pi, in [0, 2 pi), with NaN at the wrap so plots show jumps as gaps."""
    w = np.mod(a, 2 * np.pi)
    jumps = np.abs(np.diff(w)) > np.pi
    w = w.astype(float).copy()
    w[1:][jumps] = np.nan
    return w


def wrap_pi(a):
    """Angles in [-pi, pi), with NaN at the wrap."""
    w = (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi
    jumps = np.abs(np.diff(w)) > np.pi
    w = w.astype(float).copy()
    w[1:][jumps] = np.nan
    return w


def set_scale(ax, axis: str, log: bool) -> None:
    """Log-scale the 'x' or 'y' axis of ax where `log`, ticked at 1, 2, 5 x 10^n written as plain numbers."""
    from matplotlib import ticker

    if not log:
        return
    getattr(ax, f"set_{axis}scale")("log")
    target = getattr(ax, f"{axis}axis")
    target.set_major_locator(ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
    target.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    target.set_minor_formatter(ticker.NullFormatter())


def status_legend(robust: bool = False) -> list:
    """Legend handles of the cells without a colour: not captured (grey), diverged (black)."""
    from matplotlib.patches import Patch

    return [Patch(fc=NOT_CAPTURED, ec="0.6", label="no plant captured" if robust else "not captured"),
            Patch(fc=DIVERGED_COLOR, label="every plant diverged" if robust else "diverged or non-finite torque")]


MAX_PLOT_CELLS = 512 * 512  # gain cells a heatmap draws; a larger map is drawn from every k-th cell


def coarsened(ds, gain_names: list[str], max_cells: int | None = None):
    """(ds, k): the map itself where its gain plane has at most max_cells (default MAX_PLOT_CELLS) cells, else
    every k-th value of each gain axis of more than one value (a zarr map is then read only there)."""
    max_cells = MAX_PLOT_CELLS if max_cells is None else max_cells
    varied = [n for n in gain_names if ds[n].size > 1]
    cells = math.prod(ds[n].size for n in varied)
    step = max(1, math.ceil((cells / max_cells) ** (1 / max(len(varied), 1)))) if cells > max_cells else 1
    if step == 1:
        return ds, 1
    return ds.isel({n: slice(None, None, step) for n in varied}), step


def plot_map(ds, path: str | Path) -> Path:
    """Heatmap of a gain map (a Dataset): time to capture where captured, grey where not, black where
    diverged; with varied plants or seeds, the captured share per gain cell (grey: no plant captured,
    black: every plant diverged).  A legend names the grey and black cells and the marks.

    Two gain axes: one panel; a third axis: one panel per value (up to 12).  Log-spaced axes are drawn
    log-scaled.  Sigma1 (kp, kd) maps mark the paper's (16, 8), (20, 8) and the documented setting
    where they lie on the map.  No colour bar where no cell is captured.
    """
    from spong_mj.core.files import check_writable
    from spong_mj.maps.analysis import gain_axis_names

    if not hasattr(ds, "attrs") or "axes" not in getattr(ds, "attrs", {}):
        raise InputError(f"plot_map(ds, path): ds must be a gain map (an xarray.Dataset of gain_map or open_map),"
                         f" got {type(ds).__name__}")
    from spong_mj.maps.files import check_axes

    path = check_writable(path, (".png", ".pdf", ".svg"))
    full = ds
    ds, step = coarsened(ds, gain_axis_names(ds))
    coords = {k: ds[k].values for k in ds.attrs["axes"]}
    check_axes(coords, "plot_map(ds, path): ds")
    names = gain_axis_names(ds)
    robust = "robust_fraction" in ds
    value = ds["robust_fraction"].values if robust else np.where(ds["captured"].values, ds["t_capture"].values, np.nan)
    if robust:
        value = np.where(value > 0, value, np.nan)
    diverged = ds["status"].values != COMPLETED  # diverged, or a non-finite torque
    if robust:
        diverged = diverged.reshape(value.shape + (-1,)).all(-1)
    # drop one-value gain axes; pad to two axes for a single row or cell
    keep = [i for i, n in enumerate(names) if len(coords[n]) > 1]
    value = value.reshape([len(coords[n]) for n in names if len(coords[n]) > 1])
    diverged = diverged.reshape(value.shape)
    names = [names[i] for i in keep]
    while len(names) < 2:
        value, diverged = value[..., None], diverged[..., None]
        names.append(f"_{len(names)}")
        coords = {**coords, names[-1]: np.array([0.0])}
    extra = names[2:]
    panels = [()] if not extra else [idx for idx in np.ndindex(*[len(coords[e]) for e in extra])][:12]
    cols = min(4, len(panels))
    rows = -(-len(panels) // cols)
    fig = Figure(figsize=(5.2 * cols, 4.4 * rows))
    axs = fig.subplots(rows, cols, squeeze=False)
    x, y = coords[names[1]], coords[names[0]]
    logx, logy = geometric(x), geometric(y)
    ex, ey = edges(x, logx), edges(y, logy)
    cmap = colormap("viridis_r" if not robust else "viridis").with_extremes(bad=NOT_CAPTURED)
    finite = value[np.isfinite(value)]
    vmin, vmax = (0.0, 1.0) if robust else ((finite.min(), finite.max()) if finite.size else (0, 1))
    marks = gain_marks(ds.attrs, coords)
    for ax, idx in zip(axs.flat, panels):
        v = value[(slice(None), slice(None)) + idx]
        d = diverged[(slice(None), slice(None)) + idx]
        im = ax.pcolormesh(ex, ey, np.ma.masked_invalid(v), cmap=cmap, vmin=vmin, vmax=vmax, shading="flat")
        if d.any():
            ax.pcolormesh(ex, ey, np.ma.masked_where(~d, d.astype(float)), cmap="Greys", vmin=0, vmax=1,
                          shading="flat")
        for label, points, face in marks:
            ax.plot([kd for _, kd in points], [kp for kp, _ in points], "*", ls="none", ms=13, mec="k", mfc=face,
                    label=label)
        set_scale(ax, "x", logx)
        set_scale(ax, "y", logy)
        ax.set_xlim(ex[0], ex[-1])
        ax.set_ylim(ey[0], ey[-1])
        ax.set_xlabel(gain_label(names[1]) if not names[1].startswith("_") else "")
        ax.set_ylabel(gain_label(names[0]) if not names[0].startswith("_") else "")
        if names[1].startswith("_"):
            ax.set_xticks([])
        if names[0].startswith("_"):
            ax.set_yticks([])
        if extra:
            ax.set_title(", ".join(f"{e} = {coords[e][i]:.3g} {GAIN_UNITS.get(e, '')}".removesuffix(" -").strip()
                                   for e, i in zip(extra, idx)), fontsize=9)
    for ax in list(axs.flat)[len(panels):]:
        ax.axis("off")
    if finite.size:
        fig.colorbar(im, ax=axs, label="fraction of plants captured" if robust else "time to capture [s]",
                     shrink=0.85)
    handles = status_legend(robust) + axs.flat[0].get_legend_handles_labels()[0]
    fig.legend(handles=handles, loc="upper center", ncol=len(handles), fontsize=8, frameon=False,
               bbox_to_anchor=(0.5, 0.0))  # below the panels (the PNG's tight box takes it in)
    title = map_title(ds.attrs, ds["captured"].values)
    if step > 1:
        plane = " x ".join(str(full[n].size) for n in gain_axis_names(full) if full[n].size > 1)
        title = title.replace(" captured; ", f" captured (every {ordinal(step)} cell of {plane} drawn); ", 1)
    fig.suptitle(title, fontsize=9, y=1.0 + 0.025 * title.count("\n"))
    return save(fig, path)
