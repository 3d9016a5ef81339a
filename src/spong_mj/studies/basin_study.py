"""The basin study as `python -m spong_mj.basin` runs it: `basin_of_attraction(...)` with the command's
keywords, and its files and figures (the slices, the capture rate against the capture level).  The
computation is `spong_mj.studies.basin`'s."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from spong_mj.control.metrics import SuccessRule
from spong_mj.control.supervisor import TORQUE_LIMIT_OPTION, Capture
from spong_mj.core.checks import real_number
from spong_mj.core.deprecation import keyword_only
from spong_mj.core.errors import InputError
from spong_mj.core.options import Option, check_keywords, declare
from spong_mj.model.params import MODEL_OPTION, SET_OPTION
from spong_mj.studies._keywords import DTYPE, ENGINE, FORCE
from spong_mj.studies.basin import (
    DEFAULT_BOX,
    DEFAULT_SLICES,
    STATE_NAMES,
    BasinResult,
    check_sample_counts,
    check_sublevel,
    compute_basin,
    ellipsoid_volume,
    rho_sweep_rates,
)

BASIN_ALIASES = {"slices": "slice", "level_range": "levels"}  # the names of earlier versions (compute_basin's)
RHO_SWEEP_GRID = (tuple(np.linspace(8, 48, 11)), tuple(np.linspace(2, 14, 13)))  # the command's 8:48:11,2:14:13
DEFAULT_LEVELS = (1.0, 3000.0)  # the x~'Sx~ levels of the level samples, (LO, HI)
RHO_SWEEP_DURATION = 20.0  # [s] per rollout of the rho sweep's Sigma1 map, as the command runs it


@keyword_only("model")
@declare(
    model=MODEL_OPTION, set=SET_OPTION,
    box=Option("half-widths of the sampling box around upright, q1=A,q2=B,dq1=C,dq2=D", kind="text",
               default_text=",".join(f"{k}={v:g}" for k, v in DEFAULT_BOX.items())),
    slice=Option("a 2-D slice, two state names (repeatable)", kind="text", repeat=True, metavar="A,B",
                 default_text=" ".join(DEFAULT_SLICES)),
    grid=Option("points per slice axis", kind="whole", minimum=2),
    samples=Option("states uniform in the box, for the volume", kind="whole", minimum=1),
    level_samples=Option("states in random directions at log-uniform x~'Sx~ levels, for rho*", kind="whole", minimum=1),
    levels=Option("range of those levels", kind="text", metavar="LO:HI",
                  default_text=f"{DEFAULT_LEVELS[0]:g}:{DEFAULT_LEVELS[1]:g}"),
    seed=Option("seed of the samples", kind="whole", minimum=0),
    duration=Option("per rollout", unit="s", minimum=0, strict=True),
    torque_limit=TORQUE_LIMIT_OPTION,
    capture=Option("the supervisor's capture level to compare with", minimum=0, strict=True,
                   default_text=f"{Capture().level:g}"),
    check=Option("fresh states inside rho* to re-check", kind="whole", minimum=0),
    rho_sweep=Option("also map Sigma1's capture rate over these capture levels (LO:HI:N or a list A,B,C)", kind="text",
                     metavar="LEVELS"),
    rho_sweep_grid=Option("kp and kd axes of that map", kind="text", metavar="KP,KD",
                          default_text=",".join(f"{a[0]:g}:{a[-1]:g}:{len(a)}" for a in RHO_SWEEP_GRID)),
    out=Option("result file (.npz), PNGs beside it", kind="text"),
    force=FORCE,
    engine=ENGINE, dtype=DTYPE,
    chunk=Option("states per batch", kind="whole", minimum=1),
)
def basin_of_attraction(*, model=None, box: Mapping[str, float] | None = None, slice=None, grid: int = 31,
                        samples: int = 2000, level_samples: int = 2000, levels: tuple[float, float] | None = None,
                        seed: int = 0, duration: float = 6.0, window: float | None = None, tol: float | None = None,
                        hold_tol: float | None = None, torque_limit: float = math.inf, capture: float | None = None,
                        check: int = 500, rho_sweep=None, rho_sweep_grid=None, out: str | Path | None = None,
                        force: bool = False, engine: str = "mjx", dtype: str = "float32",
                        set: Mapping[str, float] | None = None, chunk: int = 4096,
                        log: Callable[[str], None] | None = None, **old) -> BasinResult:
    """The basin of attraction of the LQR, sampled, as `python -m spong_mj.basin` computes it; keywords:
    its long options with '_' for '-', and its defaults.

    model: an AcrobotModel, an MJCF path or None (the packaged model), with `set` (NAME -> value).
    box: half-widths of the sampling box around upright, NAME -> value for q1, q2, dq1, dq2 (those not
    given: DEFAULT_BOX's).  slice: the 2-D slices, a pair of state names or 'A,B', or a sequence of
    them (default DEFAULT_SLICES).  grid: points per slice axis.  samples: states uniform in the box
    (the volume); level_samples: states in random directions at log-uniform x~'Sx~ levels in
    levels = (LO, HI) (default (1, 3000); rho*).  seed; duration [s] per rollout; window, tol,
    hold_tol: the success rule (defaults SuccessRule's); torque_limit [N m]; capture: the supervisor's
    capture level compared with rho* (default 30); check: fresh states inside rho* re-checked (0: none).
    rho_sweep: capture levels at which to map Sigma1's capture rate over rho_sweep_grid = (kp values,
    kd values) (default kp 8:48:11, kd 2:14:13; 20 s rollouts).  out: also write the command's files:
    the .npz and, beside it, the slices' PNG (and the rho sweep's map and PNG); an existing `out` is
    refused before any work unless force.  log(text): a line before the work.  engine 'mjx' or
    'analytic', dtype 'float32' or 'float64' (float64 under jax.enable_x64, the global flag unchanged).

    Returns a `BasinResult`: its `check` the re-check ({'n', 'captured_fraction'}; None for check=0),
    `rho_sweep` {'rho', 'capture_rate', 'map'} or None, `capture_level`, and `files` written.
    The names of earlier versions slices= and level_range= (and rule=, a SuccessRule for window, tol and
    hold_tol) still work, with a DeprecationWarning."""
    import contextlib
    import warnings

    import jax

    from spong_mj.core.files import check_writable
    from spong_mj.studies._keywords import keyword_names, renamed, study_model

    who = "basin_of_attraction"
    rule = old.pop("rule", None)
    given = renamed(who, {"slice": slice, "levels": levels}, old, BASIN_ALIASES, keyword_names(basin_of_attraction))
    if rule is not None:
        warnings.warn(f"{who}(rule=...) is deprecated: write window=, tol=, hold_tol= (the command's --window, --tol,"
                      " --hold-tol)", DeprecationWarning, stacklevel=2)
        if not isinstance(rule, SuccessRule):
            raise InputError(f"{who}: rule must be a SuccessRule, got {rule!r}")
        if any(v is not None for v in (window, tol, hold_tol)):
            raise InputError(f"{who}: give window, tol and hold_tol or the old rule=, not both")
    else:
        rule = SuccessRule(**{k: v for k, v in (("window", window), ("tol", tol), ("hold_tol", hold_tol))
                              if v is not None})
    box = _box(who, box)
    slices = _slices(who, given["slice"])
    level_range = _level_range(who, given["levels"])
    checked = check_keywords(  # grid >= 2: a slice axis of one point is no slice
        basin_of_attraction, who, grid=grid, samples=samples, level_samples=level_samples, check=check, chunk=chunk,
        seed=seed, duration=duration, torque_limit=torque_limit, engine=engine, dtype=dtype,
        capture=Capture().level if capture is None else capture)
    grid, samples, level_samples, check, chunk, seed = (
        checked[k] for k in ("grid", "samples", "level_samples", "check", "chunk", "seed"))
    duration, torque_limit, capture_level = (float(checked[k]) for k in ("duration", "torque_limit", "capture"))
    if rho_sweep is not None:
        from spong_mj.maps.config import axis_values

        rhos = axis_values(rho_sweep, "rho_sweep")
        if min(rhos) <= 0:
            raise InputError(f"{who}: rho_sweep levels must be > 0, got {list(rhos)}")
        grid_kp, grid_kd = RHO_SWEEP_GRID if rho_sweep_grid is None else _pair_of_axes(who, rho_sweep_grid)
    elif rho_sweep_grid is not None:
        raise InputError(f"{who}: rho_sweep_grid is the grid of rho_sweep: give rho_sweep too")
    if not 0 < rule.window <= duration:
        raise InputError(f"{who}: window {rule.window:g} s must be > 0 and at most the run (duration {duration:g} s)",
                         options=("window", "duration"))
    out = check_writable(out, (".npz",)) if out is not None else None
    if out is not None and out.exists() and not force:
        raise InputError(f"{who}: out {out} exists: choose another out, or give force=True to overwrite it")
    check_sample_counts(grid=grid, n_slices=len(slices), samples=samples, level_samples=level_samples, check=check)
    model = study_model(who, model, set)
    if log:
        n = len(slices) * grid**2 + samples + level_samples + check
        log(f"basin: {n:,} rollouts of {duration:g} s on the {engine} engine, {chunk:,} at a time (compiled first:"
            f" seconds){', then the capture-level map' if rho_sweep is not None else ''} ...")
    x64 = jax.enable_x64(True) if dtype == "float64" else contextlib.nullcontext()
    with x64:
        result = compute_basin(model, box=box, slices=slices, grid=grid, samples=samples, level_samples=level_samples,
                               level_range=level_range, seed=seed, duration=duration, torque_limit=torque_limit,
                               engine=engine, dtype=dtype, rule=rule, chunk=chunk)
        checked = None
        if check:
            frac = check_sublevel(model, result, check, duration=duration, engine=engine, dtype=dtype, rule=rule)
            checked = {"n": check, "captured_fraction": frac}
        swept = None
        if rho_sweep is not None:
            map_path = out.with_name(out.stem + "_rho_sweep.npz") if out is not None else None
            r, rate, _ = rho_sweep_rates(rhos, engine, dtype, grid_kp, grid_kd, duration=RHO_SWEEP_DURATION,
                                         out=map_path)
            swept = {"rho": r.tolist(), "capture_rate": rate.tolist(),
                     "map": None if map_path is None else str(map_path)}
    result = dataclasses.replace(result, capture_level=capture_level, check=checked, rho_sweep=swept)
    if out is not None:
        result = dataclasses.replace(result, files=write_basin(result, out))
    return result


def write_basin(result: BasinResult, out: Path) -> tuple[Path, ...]:
    """The command's files of a result: `out` (.npz: the samples, verdicts, levels, S and the slices;
    meta with rho*, the volume and provenance), the slices' PNG beside it and the rho sweep's PNG."""
    from spong_mj.core.files import save_npz
    from spong_mj.maps.files import provenance

    written = [plot_slices(result, result.capture_level, out.with_name(out.stem + "_slices.png"))]
    extra = {}
    if result.check is not None:
        extra["sublevel_check"] = result.check
    if result.rho_sweep is not None:
        extra["rho_sweep"] = result.rho_sweep
        written.append(plot_rho_sweep(result.rho_sweep["rho"], np.asarray(result.rho_sweep["capture_rate"]),
                                      result.rho_star, result.capture_level,
                                      out.with_name(out.stem + "_rho_sweep.png")))
    arrays = {"samples": result.samples, "captured": result.captured, "level_samples": result.level_samples,
              "level_captured": result.level_captured, "levels": result.levels, "S": result.S}
    for key, sl in result.slices.items():
        a, b = key.split(",")
        arrays[f"slice_{a}_{b}"] = sl["captured"]
        arrays[f"slice_{a}_{b}_{a}"] = sl[a]
        arrays[f"slice_{a}_{b}_{b}"] = sl[b]
    v, lo, hi = result.volume_estimate()
    meta = {**result.meta, "rho_star": result.rho_star, "volume": [v, lo, hi], "box_volume": result.box_volume,
            "capture_level": result.capture_level, **extra, **provenance()}
    save_npz(out, arrays, meta)
    return (out, *written)


def _box(who: str, box) -> dict[str, float]:
    from spong_mj.studies._keywords import number

    if box is None:
        return dict(DEFAULT_BOX)
    if not isinstance(box, Mapping):
        raise InputError(f"{who}: box must be a mapping of half-widths NAME -> value ({', '.join(STATE_NAMES)}),"
                         f" got {box!r}")
    unknown = [k for k in box if k not in STATE_NAMES]
    if unknown:
        raise InputError(f"{who}: box {unknown[0]!r} is not a state; allowed: {', '.join(STATE_NAMES)}")
    return {**DEFAULT_BOX, **{k: number(who, f"box {k}", v) for k, v in box.items()}}


def _slices(who: str, value) -> list[tuple[str, str]]:
    """'A,B', (A, B) or a sequence of them -> [(A, B), ...]."""
    if value is None:
        value = DEFAULT_SLICES
    if isinstance(value, str) or (isinstance(value, (tuple, list)) and len(value) == 2
                                  and all(isinstance(v, str) and "," not in v for v in value)):
        value = [value]
    out = []
    for item in value:
        a, b = (item.split(",") + [""])[:2] if isinstance(item, str) else (list(item) + ["", ""])[:2]
        a, b = str(a).strip(), str(b).strip()
        if a not in STATE_NAMES or b not in STATE_NAMES or a == b or (not isinstance(item, str) and len(item) != 2):
            raise InputError(f"{who}: slice {item!r}: expected two different names of {', '.join(STATE_NAMES)},"
                             " e.g. 'q1,q2' or ('q1', 'q2')")
        if (a, b) in out or (b, a) in out:
            raise InputError(f"{who}: slice {a},{b} is given twice")
        out.append((a, b))
    if not out:
        raise InputError(f"{who}: slice names no slice")
    return out


def _level_range(who: str, value) -> tuple[float, float]:
    if value is None:
        return DEFAULT_LEVELS
    try:
        lo, hi = (real_number(v) for v in value)
    except (TypeError, ValueError):
        lo = hi = None
    if lo is None or hi is None or not (0 < lo < hi < math.inf):
        raise InputError(f"{who}: levels must be (LO, HI) with 0 < LO < HI < inf, got {value!r}")
    return float(lo), float(hi)


def _pair_of_axes(who: str, value):
    from spong_mj.maps.config import axis_values

    try:
        kp, kd = value
    except (TypeError, ValueError):
        raise InputError(f"{who}: rho_sweep_grid must be (kp values, kd values), got {value!r}") from None
    return axis_values(kp, "rho_sweep_grid kp"), axis_values(kd, "rho_sweep_grid kd")


def plot_slices(result: BasinResult, capture_level: float, path: Path) -> Path:
    from matplotlib.patches import Patch

    from spong_mj.viz.plots import Figure, Line2D, colormap, save

    n = len(result.slices)
    fig = Figure(figsize=(4.6 * n, 4.3))
    axs = fig.subplots(1, n, squeeze=False)
    for ax, (key, sl) in zip(axs[0], result.slices.items()):
        a, b = key.split(",")
        va, vb, cap = sl[a], sl[b], sl["captured"]
        ax.pcolormesh(vb, va, cap.astype(float), cmap="Greens", vmin=-0.2, vmax=1.2, shading="nearest")
        # sublevel sets on this slice (the other two components zero), on a fine grid
        ia, ib = STATE_NAMES.index(a), STATE_NAMES.index(b)
        fa, fb = np.linspace(va[0], va[-1], 400), np.linspace(vb[0], vb[-1], 400)
        A, B = np.meshgrid(fa, fb, indexing="ij")
        V = result.S[ia, ia] * A**2 + 2 * result.S[ia, ib] * A * B + result.S[ib, ib] * B**2
        ax.contour(fb, fa, V, levels=[result.rho_star], colors="#c0392b", linewidths=1.6)
        ax.contour(fb, fa, V, levels=[capture_level], colors="#1f5fb4", linewidths=1.3, linestyles="--")
        ax.set_xlabel(_label(b))
        ax.set_ylabel(_label(a))
        ax.set_title(f"slice {a} x {b} (other components 0)", fontsize=9)
    handles = [Patch(color=colormap("Greens")(0.85), label="captured"),
               Patch(color=colormap("Greens")(0.15), label="not captured"),
               Line2D([], [], color="#c0392b", label=f"largest clean sublevel set, rho* = {result.rho_star:.3g}"),
               Line2D([], [], color="#1f5fb4", ls="--", label=f"supervisor's capture level {capture_level:g}")]
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=8, frameon=False)
    v, lo, hi = result.volume_estimate()
    tl = result.meta["controller"]["torque_limit"]
    fig.suptitle(f"Basin of the LQR (Q = I, R = 1){'' if math.isinf(tl) else f', |tau| <= {tl:g} N m'}: "
                 f"volume {v:.3g} [{lo:.3g}, {hi:.3g}] (95 %) of a box of {result.box_volume:.3g}; "
                 f"ellipsoid rho* volume {ellipsoid_volume(result.S, result.rho_star):.3g}", fontsize=9)
    fig.subplots_adjust(bottom=0.22, wspace=0.3)
    return save(fig, path)


def _label(name: str) -> str:
    return {"q1": r"$q_1 - \pi/2$ [rad]", "q2": r"$q_2$ [rad]", "dq1": r"$\dot q_1$ [rad/s]",
            "dq2": r"$\dot q_2$ [rad/s]"}[name]


def plot_rho_sweep(rhos, rate, rho_star: float, capture_level: float, path: Path) -> Path:
    from spong_mj.viz.plots import Figure, save

    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    ax.semilogx(rhos, 100 * rate, "o-", color="#1f5fb4")
    ax.axvline(rho_star, color="#c0392b", label=f"rho* = {rho_star:.3g} (largest clean sublevel set)")
    ax.axvline(capture_level, color="0.4", ls="--", label=f"default capture level {capture_level:g}")
    ax.set_xlabel(r"capture level $\rho$ (switch to LQR when $\tilde x^T S \tilde x < \rho$)")
    ax.set_ylabel("Sigma1 cells captured [%]")
    ax.legend(fontsize=8)
    ax.set_title("How the capture region decides the Sigma1 map's success", fontsize=10)
    return save(fig, path)
