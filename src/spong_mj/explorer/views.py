"""What the explorer shows of a map, in NumPy: its variables, the plane of one variable under the chosen
slice, a coarsened window of a big plane, the cell under a point and two maps' difference (the view in a URL:
`spong_mj.explorer.links`).

Nothing here knows the browser: the page (`spong_mj.explorer.page`) and the static export draw what these
functions return, and the tests check them without a browser.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from spong_mj.core.errors import InputError
from spong_mj.maps.files import map_axes, open_map, read_map_file, variable_dims
from spong_mj.viz.labels import GAIN_UNITS, gain_marks

MAX_VIEW_CELLS = 250_000  # cells the server sends for one view of a plane; a larger window is coarsened
PAD = ""  # the second axis of the plane of a variable over one axis: one column, unlabelled
ONE_COLUMN = np.zeros(1)
ONE_COLUMN.flags.writeable = False
MAX_RUNS = 4  # runs overlaid in the page's time plots (the cells a link reopens)
TITLE = "spong_mj explorer"  # the page's tab
# the gain map's variables as the page names them, with their units
LABELS = {"captured": ("captured", ""), "t_capture": ("time to capture", "s"),
          "final_error": ("final angle error", "rad"), "peak_torque": ("peak |τ|", "N m"),
          "peak_energy": ("peak energy", "J"), "n_captures": ("captures", ""), "status": ("status", ""),
          "robust_fraction": ("fraction of plants captured", "")}


@dataclasses.dataclass(frozen=True, eq=False)
class Map:
    """A map the explorer serves, in NumPy: its name (the file's stem, or 'map N'), axes with their values,
    metadata (`attrs`, with 'axes'), the axes of each variable it shows (numeric, over its leading axes) and
    `read(variable, index)`, the values at a positional index (a .npz map's page needs no xarray)."""

    name: str
    axes: tuple[str, ...]
    axis_values: Mapping[str, np.ndarray] = dataclasses.field(repr=False)
    attrs: Mapping = dataclasses.field(repr=False)
    dims: Mapping[str, tuple[str, ...]] = dataclasses.field(repr=False)
    read: Callable[[str, tuple], np.ndarray] = dataclasses.field(repr=False)

    @property
    def variables(self) -> tuple[str, ...]:
        return tuple(self.dims)

    @property
    def score_map(self) -> bool:
        return self.attrs.get("kind") == "score map"

    def coords(self, axis: str) -> np.ndarray:
        """An axis's values (float, read-only); PAD's: one column at 0."""
        return self.axis_values[axis] if axis != PAD else ONE_COLUMN

    def default_variable(self) -> str:
        for name in ("robust_fraction", "t_capture", self.attrs.get("score"), "performance"):
            if name in self.variables:
                return name
        return self.variables[0]

    def slice_axes(self) -> tuple[str, ...]:
        """The axes a selector picks a value of: all but the heatmap's two (those of more than one value)."""
        return tuple(a for a in self.axes if a not in plane_axes(self, self.axes))


def as_map(source, index: int = 0) -> Map:
    """A Map from a path (read and checked now, refused in one line if it is not a map) or a Dataset of gain_map /
    open_map."""
    if isinstance(source, (str, os.PathLike)) and not str(source).endswith(".zarr"):
        coords, arrays, meta = read_map_file(source)
        name, axes = Path(source).stem, tuple(coords)
        read = functools.partial(_read_array, arrays)
        layout = {k: (v.dtype.kind, dims) for (k, v), dims in zip(arrays.items(), variable_dims(coords, arrays))}
        values, meta = coords, {**meta, "axes": list(axes)}
    else:
        if isinstance(source, (str, os.PathLike)):
            ds, name = open_map(source), Path(source).stem
        elif hasattr(source, "attrs") and hasattr(source, "data_vars") and "axes" in source.attrs:
            ds, name = source, f"map {index + 1}"
        else:
            raise InputError(f"explore: expected a map file or a map Dataset (gain_map, open_map), got {source!r:.60}")
        axes, read, meta = tuple(map_axes(ds)), functools.partial(_read_dataset, ds), dict(ds.attrs)
        layout = {k: (ds[k].dtype.kind, ds[k].dims) for k in ds.data_vars}
        values = {a: ds[a].values for a in axes}
    dims = {k: tuple(d) for k, (kind, d) in layout.items() if kind in "biuf" and len(d) >= 1
            and tuple(d) == axes[:len(d)]}
    if not dims:
        raise InputError(f"explore: {name} has no numeric variables over its axes to show")
    return Map(name, axes, {a: _read_only(values[a]) for a in axes}, meta, dims, read)


def _read_only(values) -> np.ndarray:
    out = np.array(values, float)  # a copy: the Dataset's own coordinate stays writable
    out.flags.writeable = False
    return out


def _read_array(arrays: Mapping[str, np.ndarray], variable: str, index: tuple) -> np.ndarray:
    return np.asarray(arrays[variable][index])


def _read_dataset(ds, variable: str, index: tuple) -> np.ndarray:
    return np.asarray(ds[variable][index].values)  # only the indexed part is read (a zarr map: lazily)


def open_maps(sources: Sequence) -> list[Map]:
    """Maps from paths or Datasets, names made unique (a second 'default_pfl1' becomes 'default_pfl1 (2)')."""
    if not sources:
        raise InputError("explore: name at least one map")
    maps, seen = [], {}
    for i, source in enumerate(sources):
        m = as_map(source, i)
        seen[m.name] = seen.get(m.name, 0) + 1
        maps.append(m if seen[m.name] == 1 else dataclasses.replace(m, name=f"{m.name} ({seen[m.name]})"))
    return maps


def label(variable: str) -> str:
    """'time to capture [s]'; a score map's variable by its name."""
    text, unit = LABELS.get(variable, (variable.replace("_", " "), ""))
    return f"{text} [{unit}]" if unit else text


def axis_label(axis: str) -> str:
    if axis == PAD:
        return ""
    unit = GAIN_UNITS.get(axis, "")
    if axis in ("m1", "m2", "l1", "l2", "lc1", "lc2", "I1", "I2"):
        unit = "x nominal"
    return f"{axis} [{unit}]" if unit and unit != "-" else axis


def plane_axes(m: Map, dims: Sequence[str]) -> tuple[str, str]:
    """(y, x): the first two of `dims` with more than one value (padded with the others), as plot_map draws
    them (the first axis up, the second across); a variable over one axis: (that axis, PAD)."""
    many = [d for d in dims if len(m.coords(d)) > 1]
    picked = (many + [d for d in dims if d not in many])[:2]
    return picked[0], picked[1] if len(picked) > 1 else PAD


def uniform(values: np.ndarray) -> bool:
    """Whether axis values are evenly spaced and increasing (drawn at their values; else at their indices)."""
    return len(values) < 2 or (np.diff(values) > 0).all() and np.allclose(np.diff(values), values[1] - values[0],
                                                                          rtol=1e-6, atol=0)


def grid(values: np.ndarray) -> tuple[float, float]:
    """(centre of cell 0, cell width) of an axis on the page: its values where uniform, else its indices."""
    if len(values) == 1:
        return float(values[0]), 1.0
    if uniform(values):
        return float(values[0]), float(values[1] - values[0])
    return 0.0, 1.0


def plane(m: Map, variable: str, picks: Mapping[str, int], win: Window | None = None) -> tuple[str, str, np.ndarray]:
    """(y axis, x axis, values (ny, nx) as float64) of `variable` where the other axes take the indices
    `picks` (default 0); win: only that window's cells are read (None: the whole plane).  captured: 0 or 1;
    t_capture: NaN where not captured, as in the PNG."""
    if variable not in m.variables:
        raise InputError(f"explore: {m.name} has no variable {variable!r}; allowed: {', '.join(m.variables)}")
    y, x = plane_axes(m, m.dims[variable])
    values = _read_plane(m, variable, (y, x), picks, win).astype(float)
    if variable == "t_capture" and "captured" in m.variables:
        values = np.where(plane(m, "captured", picks, win)[2] > 0, values, np.nan)
    return y, x, values


def _read_plane(m: Map, variable: str, plane_of: tuple[str, str], picks: Mapping[str, int], win: Window | None,
                every: Sequence[str] = ()) -> np.ndarray:
    """A variable's values on the plane (y, x) (its window alone read; x PAD: one column), axes (y, x, *every): the
    axes `every` whole, the others at the indices `picks` (default 0)."""
    y, x = plane_of
    rows, cols = win.slices() if win else (slice(None), slice(None))
    dims = m.dims[variable]
    index = tuple(rows if d == y else cols if d == x else slice(None) if d in every else int(picks.get(d, 0))
                  for d in dims)
    values = np.asarray(m.read(variable, index))
    kept = [d for d in dims if d in plane_of or d in every]  # the read's axes, in order
    if x == PAD:
        kept.insert(kept.index(y) + 1, PAD)
        values = np.expand_dims(values, kept.index(PAD))
    return np.moveaxis(values, (kept.index(y), kept.index(x)), (0, 1))


def plane_shape(m: Map, variable: str) -> tuple[int, int]:
    """(ny, nx) of a variable's plane (a map of one axis: (n, 1))."""
    return tuple(len(m.coords(a)) for a in plane_axes(m, m.dims[variable]))


def diverged(m: Map, picks: Mapping[str, int], win: Window | None = None,
             dims: Sequence[str] | None = None) -> np.ndarray | None:
    """Cells of the plane (its window) of a variable over `dims` (None: status's) whose run diverged or met a
    non-finite torque; where it lacks some of status's axes (a robust map's fraction), the cells where every value
    of those diverged, as the PNG marks them.  None: a map without status, or a plane status is not over."""
    if "status" not in m.variables:
        return None
    completed = {name: int(code) for code, name in m.attrs.get("status_codes", {"0": "completed"}).items()}.get(
        "completed", 0)
    status_dims = m.dims["status"]
    dims = status_dims if dims is None else tuple(dims)
    y, x = plane_axes(m, dims)
    if y not in status_dims or x not in (*status_dims, PAD):
        return None
    lacking = [d for d in status_dims if d not in dims]
    bad = _read_plane(m, "status", (y, x), picks, win, lacking) != completed
    return bad.all(axis=tuple(range(2, bad.ndim)))


def limits(values: np.ndarray) -> tuple[float, float] | None:
    """(lowest, highest) finite value (None: none is finite): a heatmap's colour scale."""
    finite = values[np.isfinite(values)]
    return (float(finite.min()), float(finite.max())) if finite.size else None


def plane_limits(m: Map, variable: str, picks: Mapping[str, int]) -> tuple[float, float] | None:
    """The colour scale of a variable's whole plane under the slice `picks` (the same however it is zoomed)."""
    return limits(plane(m, variable, picks)[2])


@dataclasses.dataclass(frozen=True)
class PlaneView:
    """What a heatmap shows: the (y, x) axes, the window of the plane in sight, its cells' values, the colour
    scale's limits (the whole plane's), the hover's columns (the window's values of each, by the text it shows
    them with) and the diverged cells (None: a map without status)."""

    y: str
    x: str
    win: Window
    values: np.ndarray
    limits: tuple[float, float] | None
    columns: Mapping[str, np.ndarray]
    diverged: np.ndarray | None


def plane_view(m: Map, variable: str, picks: Mapping[str, int], scale: tuple[float, float] | None, rows=None,
               cols=None, max_cells: int = MAX_VIEW_CELLS) -> PlaneView:
    """The heatmap of `variable` under the slice `picks` with colour scale `scale` (`plane_limits`), in sight of
    index ranges rows, cols (None: all; coarsened to at most max_cells): only the window of each variable is
    read."""
    y, x = plane_axes(m, m.dims[variable])
    win = window(plane_shape(m, variable), rows, cols, max_cells=max_cells)
    values = plane(m, variable, picks, win)[2]
    columns = {label(v): values if v == variable else plane(m, v, picks, win)[2] for v in m.variables
               if plane_axes(m, m.dims[v]) == (y, x)}
    return PlaneView(y, x, win, values, scale, columns, diverged(m, picks, win, m.dims[variable]))


@dataclasses.dataclass(frozen=True)
class Window:
    """A coarsened window of a plane: rows y0:y1:step, columns x0:x1:step of the full grid."""

    y0: int
    y1: int
    x0: int
    x1: int
    step: int

    def slices(self) -> tuple[slice, slice]:
        return slice(self.y0, self.y1, self.step), slice(self.x0, self.x1, self.step)

    def take(self, values: np.ndarray) -> np.ndarray:
        return values[self.slices()]


def window(shape: tuple[int, int], rows: tuple[float, float] | None = None, cols: tuple[float, float] | None = None,
           max_cells: int = MAX_VIEW_CELLS) -> Window:
    """The cells of a (ny, nx) plane in sight of index ranges rows, cols (None: all; cell k spans k +- 0.5), every
    step-th cell along each axis so that at most max_cells are sent (step 1 where the window is small enough)."""
    ny, nx = shape

    def span(r, n):
        if r is None:
            return 0, n
        lo, hi = max(0, int(math.floor(min(r) + 0.5))), min(n, int(math.ceil(max(r) - 0.5)) + 1)  # cells in sight
        return (lo, hi) if hi > lo else (min(lo, n - 1), min(lo, n - 1) + 1)

    y0, y1 = span(rows, ny)
    x0, x1 = span(cols, nx)
    step = max(1, math.ceil(math.sqrt((y1 - y0) * (x1 - x0) / max_cells)))
    return Window(y0, y1, x0, x1, step)


def nearest(values: np.ndarray, point: float) -> int | None:
    """The index of the cell of an axis holding page coordinate `point` (None: outside the axis)."""
    centre, width = grid(values)
    k = round((point - centre) / width)
    return k if 0 <= k < len(values) else None


def cell_values(m: Map, index: Mapping[str, int]) -> dict[str, float]:
    """The axis values of a cell (every axis of the map) from its indices."""
    return {a: float(m.coords(a)[int(index[a])]) for a in m.axes}


def cell_record(m: Map, index: Mapping[str, int]) -> dict[str, float]:
    """Every variable of the map at a cell."""
    return {v: float(m.read(v, tuple(int(index[d]) for d in dims))) for v, dims in m.dims.items()}


def check_index(m: Map, index: Mapping[str, int]) -> dict[str, int]:
    """A cell's indices, every axis given and inside the map (else InputError): the page asks only for these."""
    out = {}
    for a in m.axes:
        k = index.get(a)
        n = len(m.coords(a))
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= int(k) < n:
            raise InputError(f"explore: cell index {a} = {k!r} outside the map {m.name} (0..{n - 1})")
        out[a] = int(k)
    return out


def same_axes(a: Map, b: Map) -> bool:
    return a.axes == b.axes and all(np.array_equal(a.coords(k), b.coords(k)) for k in a.axes)


def check_comparable(a: Map, b: Map, variable: str) -> None:
    """Refuse (InputError) a difference of maps on other axes, or of a variable the second map lacks."""
    if not same_axes(a, b):
        raise InputError(f"explore: {a.name} and {b.name} have different axes; their difference needs the same")
    if variable not in b.variables:
        raise InputError(f"explore: {b.name} has no variable {variable!r}")


def difference(a: Map, b: Map, variable: str, picks: Mapping[str, int]) -> tuple[str, str, np.ndarray]:
    """(y, x, b - a) of a variable both maps have, on the same axes (else InputError); captured: -1, 0, 1."""
    check_comparable(a, b, variable)
    y, x, va = plane(a, variable, picks)
    return y, x, plane(b, variable, picks)[2] - va


def difference_view(a: Map, b: Map, variable: str, picks: Mapping[str, int], scale: tuple[float, float] | None,
                    rows=None, cols=None) -> PlaneView:
    """The heatmap of b - a (as plane_view; the hover: the difference and each map's value), the window alone
    read."""
    check_comparable(a, b, variable)
    y, x = plane_axes(a, a.dims[variable])
    win = window(plane_shape(a, variable), rows, cols)
    va, vb = plane(a, variable, picks, win)[2], plane(b, variable, picks, win)[2]
    return PlaneView(y, x, win, vb - va, scale, {f"{b.name} − {a.name}": vb - va, a.name: va, b.name: vb}, None)


def disagreeing(a: Map, b: Map, picks: Mapping[str, int]) -> tuple[str, str, np.ndarray]:
    """(y, x, cells) of the plane where the two maps' capture verdicts differ (robust maps: their captured share)."""
    variable = "robust_fraction" if "robust_fraction" in a.variables else "captured"
    if variable not in a.variables or variable not in b.variables:
        y, x, values = plane(a, a.variables[0], picks)
        return y, x, np.zeros(values.shape, bool)
    y, x, va = plane(a, variable, picks)
    return y, x, va != plane(b, variable, picks)[2]


def slice_key(m: Map, variable: str, picks: Mapping[str, int]) -> tuple[int, ...]:
    """The indices of the slice a variable's plane is taken at (its axes beyond the plane's)."""
    plane_of = plane_axes(m, m.dims[variable])
    return tuple(int(picks.get(d, 0)) for d in m.dims[variable] if d not in plane_of)


def index_ranges(m: Map, y: str, x: str, xs: tuple[float, float], ys: tuple[float, float]):
    """(rows, cols): the index ranges of a plane in sight of page ranges xs, ys (as `window` takes them)."""
    (cy, wy), (cx, wx) = grid(m.coords(y)), grid(m.coords(x))
    return ((ys[0] - cy) / wy, (ys[1] - cy) / wy), ((xs[0] - cx) / wx, (xs[1] - cx) / wx)


def marks(m: Map) -> list[tuple[str, list[tuple[float, float]], str]]:
    """The paper's and the documented gains that lie on a Sigma1 (kp, kd) map: (label, [(kp, kd)], colour)."""
    return gain_marks(m.attrs, m.axis_values) if not m.score_map else []
