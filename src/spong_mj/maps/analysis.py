"""What a gain map says: summaries, its best cells, re-simulation on MuJoCo C, and map-to-map comparison."""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Callable, Iterator

import numpy as np

from spong_mj.control.metrics import COMPLETED, DIVERGED, NONFINITE_TORQUE, STATUS_NAMES
from spong_mj.core.deprecation import deprecated_alias
from spong_mj.core.errors import InputError
from spong_mj.core.records import Record
from spong_mj.maps.files import map_axes, open_map
from spong_mj.model.params import PLANT_AXES


def check_gain_map(ds, who: str, instead: str = ""):
    """Refuse what is not a gain map of capture verdicts: not a Dataset (None, a path: open_map it first), or a
    score map (leaderboard scores; `instead`: what to use for it)."""
    if not (hasattr(ds, "attrs") and hasattr(ds, "data_vars")):
        raise InputError(f"expected a gain map (an xarray Dataset from gain_map or open_map), got {ds!r:.60}",
                         context=who)
    if ds.attrs.get("kind") == "score map":
        raise InputError(f"this is a score map (leaderboard scores, not capture verdicts){instead}", context=who)
    return ds


def gain_axis_names(ds) -> list[str]:
    """The map's gain axes (the law's gains and rho), in order: all axes but plant factors and seed."""
    return gain_names(map_axes(ds))


def gain_names(axes) -> list[str]:
    """The gain axes among a map's axes (in order): all but plant factors and seed."""
    return [k for k in axes if k not in PLANT_AXES and k != "seed"]


SLAB_CELLS = 1 << 22  # cells a summary or a comparison reads at a time (a zarr map is read slab by slab)


def slabs(shape: tuple[int, ...], halo: int = 0) -> Iterator[tuple[int, int, int, int]]:
    """Row ranges a..b of the first axis of at most SLAB_CELLS cells each (at least one row), with `halo` rows
    more on either side where the map has them: (a, b, a - halo clipped, b + halo clipped)."""
    rows, row = (shape[0], math.prod(shape[1:])) if shape else (1, 1)
    step = max(1, SLAB_CELLS // max(row, 1))
    for a in range(0, rows, step):
        b = min(rows, a + step)
        yield a, b, max(0, a - halo), min(rows, b + halo)


class _Best:
    """The first cell (C order) with the smallest value (largest: the largest) of the slabs fed so far."""

    def __init__(self, largest: bool = False):
        self.largest, self.index, self.value = largest, None, None

    def feed(self, values: np.ndarray, offset: int) -> None:
        """A slab of rows offset.. (values: +-inf where a cell does not count)."""
        k = int(np.argmax(values) if self.largest else np.argmin(values))
        value = float(values.flat[k])
        if value == (-np.inf if self.largest else np.inf):
            return
        if self.value is None or (value > self.value if self.largest else value < self.value):
            local = np.unravel_index(k, values.shape)
            self.index, self.value = (int(local[0]) + offset,) + tuple(int(i) for i in local[1:]), value


def _scan(ds) -> tuple[tuple[int, int, int], list[tuple[str, dict, float]]]:
    """One pass over a map, slab by slab: (captured, diverged, non-finite torque cells) and its best cells."""
    robust = "robust_fraction" in ds
    fastest, lowest = _Best(), _Best()
    captured = diverged = bad_torque = 0
    for a, b, _, _ in slabs(ds["captured"].shape):
        cap, status = ds["captured"][a:b].values, ds["status"][a:b].values
        captured += int(cap.sum())
        diverged += int((status == DIVERGED).sum())
        bad_torque += int((status == NONFINITE_TORQUE).sum())
        if not robust:
            fastest.feed(np.where(cap, np.asarray(ds["t_capture"][a:b].values, float), np.inf), a)
            lowest.feed(np.where(cap, np.asarray(ds["peak_torque"][a:b].values, float), np.inf), a)
    names = gain_axis_names(ds)

    def cell(index) -> dict[str, float]:
        return {n: float(ds[n].values[i]) for n, i in zip(names, index)}

    best = []
    if robust:
        most = _Best(largest=True)
        for a, b, _, _ in slabs(ds["robust_fraction"].shape):
            most.feed(np.asarray(ds["robust_fraction"][a:b].values, float), a)
        best.append(("most robust", cell(most.index), most.value))
    elif fastest.index is not None:
        best += [("fastest capture", cell(fastest.index), fastest.value),
                 ("lowest peak torque", cell(lowest.index), lowest.value)]
    return (captured, diverged, bad_torque), best


def best_cells(ds) -> list[tuple[str, dict, float]]:
    """The fastest capture, the lowest peak torque and the most robust cell (if plants vary)."""
    return _scan(ds)[1]


def summary(ds) -> str:
    """A few lines: what was mapped, how much was captured, the best cells, the timing."""
    check_gain_map(ds, "summary", "; its summary: spong_mj.studies.scores.maps.score_map_summary(ds)")
    meta = ds.attrs
    n = ds["captured"].size
    (captured, diverged, bad_torque), best = _scan(ds)
    t = meta.get("timing", {})
    dev = meta.get("device", {})
    lines = [f"{meta['description']}",
             f"{captured} of {n} cells captured ({100 * captured / n:.1f} %); "
             f"{diverged} diverged"
             + (f", {bad_torque} with a non-finite torque" if bad_torque else "")
             + f".  Rule: {meta['success_rule_text']}."]
    if "robust_fraction" in ds:
        frac = ds["robust_fraction"].values  # over the gain cells only
        lines.append(f"robust fraction (captured share of the varied plants per gain cell): "
                     f"max {frac.max():.2f}, mean {frac.mean():.2f}")
    for label, cell, value in best:
        gains = ", ".join(f"{k} = {v:.4g}" for k, v in cell.items())
        shown = f"{100 * value:.0f} % of plants" if label == "most robust" else \
            f"{value:.4g}{' s' if label == 'fastest capture' else ' N m'}"
        lines.append(f"{label}: {gains} ({shown})")
    if t:
        sps = t.get("steps_per_s")
        setup = f"set-up {t['setup_s']:.1f} s, " if "setup_s" in t else ""  # maps written before 2026-12-13 lack it
        lines.append(f"wall {t['wall_s']:.1f} s ({setup}compile {t['compile_s']:.1f} s, run {t['run_s']:.1f} s); "
                     + (f"{sps:.3g} steps/s; " if sps else "")
                     + f"{dev.get('count', '?')} x {dev.get('kind', '?')} ({dev.get('platform', '?')}), "
                       f"{meta['engine']} engine" + (f" ({meta['kernel']} kernel)" if meta.get("kernel") == "pallas" else "")
                     + f", {meta['dtype']}")
    return "\n".join(lines)


def simulate_cell(config, cell: dict[str, float], nominal=None):
    """Re-simulate one cell of a map on MuJoCo C (float64).

    config: the map's SweepConfig.  cell: the cell's gain values and plant factors (names as the
    map's axes).  The controller keeps the nominal model (`nominal`, loaded if not given) while the
    plant gets set, plant_set and the factors; a delay is the map's (MuJoCo C runs the same disturbance).
    """
    from spong_mj.engines.trajectory import simulate
    from spong_mj.model.mjcf import load_model

    if config.obs_noise:
        raise InputError("re-simulating on MuJoCo C: a map's observation noise is drawn by jax.random, which"
                         " MuJoCo C does not draw")
    nominal = nominal or load_model(config.model, dict(config.set))
    gains = {k: v for k, v in cell.items() if k not in PLANT_AXES and k != "seed"}
    plant = {k: v * getattr(nominal.params, k) for k, v in cell.items() if k in PLANT_AXES}
    varied = bool(plant or config.plant_set)
    plant_model = load_model(config.model, {**dict(config.set), **dict(config.plant_set), **plant}) if varied \
        else nominal
    return simulate(plant_model, config.controller_config(gains), np.asarray(config.x0), config.duration, config.dt,
                    engine="mujoco", rule=config.rule(), controller_model=nominal,
                    disturbances=config.disturbances() if config.delay else None)


def verdict_text(captured, t_capture, status, final_error) -> str:
    """A run's verdict in words: 'captured at t = 2.345 s', 'not captured (final angle error ...)', 'diverged'."""
    if int(status) != COMPLETED:
        return STATUS_NAMES.get(int(status), f"status {int(status)}")
    if bool(captured):
        return f"captured at t = {float(t_capture):.3f} s"
    return f"not captured (final angle error {float(final_error):.3g} rad)"


@dataclasses.dataclass(frozen=True)
class VerifiedCell(Record):
    """One re-simulated cell: its axis values, the map's verdict, MuJoCo C's, whether they agree and
    whether a grid neighbour has the other verdict."""

    cell: dict[str, float]
    map: bool
    mujoco_c: bool
    agree: bool
    boundary: bool


@dataclasses.dataclass(frozen=True)
class VerifyReport(Record):
    """`verify_map`'s result: n cells re-simulated, how many verdicts agree, the disagreements next to the
    success boundary and elsewhere, and each cell (`as_dict()`: what the map's metadata keeps as 'verify')."""

    n: int
    agree: int
    disagree_on_boundary: int
    disagree_off_boundary: int
    cells: list[VerifiedCell]


def verify_map(ds, n: int, *, config=None, seed: int = 0, log: Callable[[str], None] = lambda _: None,
               progress: Callable[[int, int], None] | None = None) -> VerifyReport:
    """Re-simulate n random cells of a map on MuJoCo C (float64) and compare verdicts.

    n is clamped to the number of cells.  A disagreement counts as 'on the boundary' when a grid
    neighbour of the cell (along the gain axes) has the other verdict.  config: the map's
    SweepConfig (default: rebuilt from its metadata).  progress(cells_done, n): called before the
    first cell and after each.
    """
    from spong_mj.maps.config import config_from_meta
    from spong_mj.model.mjcf import load_model

    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise InputError(f"verify_map: the number of cells must be a whole number >= 0, got {n!r}")
    check_gain_map(ds, "verify_map", ": there are no verdicts to re-simulate")
    config = config or config_from_meta(ds.attrs)
    nominal = load_model(config.model, dict(config.set))
    names = map_axes(ds)
    captured = ds["captured"].values
    rng = np.random.default_rng(seed)
    picks = rng.choice(captured.size, size=min(n, captured.size), replace=False)
    n_gain = len(gain_axis_names(ds))
    rows, agree, boundary = [], 0, 0
    if progress:
        progress(0, len(picks))
    for flat in picks:
        idx = np.unravel_index(flat, captured.shape)
        cell = {k: float(ds[k].values[i]) for k, i in zip(names, idx)}
        traj = simulate_cell(config, cell, nominal)
        ours, theirs = bool(captured[idx]), bool(traj.captured)
        same = ours == theirs
        agree += same
        on_edge = on_boundary(captured, idx, n_gain)
        boundary += (not same) and on_edge
        rows.append(VerifiedCell(cell, ours, theirs, same, on_edge))
        if not same:
            log(f"  disagreement at {cell}: map {ours}, MuJoCo C {theirs} ({'next to' if on_edge else 'NOT next to'}"
                " the success boundary)")
        if progress:
            progress(len(rows), len(picks))
    return VerifyReport(len(picks), int(agree), int(boundary), int(len(picks) - agree - boundary), rows)


def on_boundary(captured: np.ndarray, idx: tuple, n_gain: int) -> bool:
    """Whether a grid neighbour of cell idx along the first n_gain axes has the other verdict."""
    v = captured[idx]
    for ax in range(n_gain):
        for step in (-1, 1):
            j = list(idx)
            j[ax] += step
            if 0 <= j[ax] < captured.shape[ax] and captured[tuple(j)] != v:
                return True
    return False


def compare_maps(a, b) -> str:
    """Cell-by-cell agreement of two maps over the same axes (Datasets or paths), as one line."""
    path_a, path_b = (str(m) if not hasattr(m, "attrs") else "in memory" for m in (a, b))
    a, b = (check_gain_map(open_map(m) if isinstance(m, (str, os.PathLike)) else m, "compare_maps",
                           ": compare_maps compares capture verdicts") for m in (a, b))
    axes_a, axes_b = map_axes(a), map_axes(b)
    if axes_a != axes_b:
        raise InputError(f"{path_a} and {path_b} have different axes ({', '.join(axes_a)} vs {', '.join(axes_b)})")
    for k in axes_a:
        if a[k].size != b[k].size or not np.allclose(a[k].values, b[k].values):
            raise InputError(f"{path_a} and {path_b} have different axes: {k} has {a[k].size} values"
                             f" ({a[k].values.min():g}..{a[k].values.max():g}) vs {b[k].size}"
                             f" ({b[k].values.min():g}..{b[k].values.max():g})")
    agree, n, edge = 0, a["captured"].size, []
    n_gain = len(gain_axis_names(a))
    for lo, hi, h0, h1 in slabs(a["captured"].shape, halo=1):  # a row more on either side: the neighbours
        ca, cb = a["captured"][h0:h1].values, b["captured"][h0:h1].values
        same = (ca == cb)[lo - h0:hi - h0]
        agree += int(same.sum())
        edge += [on_boundary(ca, (i + lo - h0,) + tuple(rest), n_gain) for i, *rest in zip(*np.nonzero(~same))]
    ma, mb = a.attrs, b.attrs
    return (f"{agree} of {n} verdicts agree ({100 * agree / n:.2f} %) between"
            f" {ma['engine']}/{ma['dtype']} ({path_a}) and {mb['engine']}/{mb['dtype']} ({path_b});"
            f" {sum(edge)} of {len(edge)} disagreements lie next to the success boundary")


verify = deprecated_alias(verify_map, "verify", "verify_map")
compare = deprecated_alias(compare_maps, "compare", "compare_maps")
