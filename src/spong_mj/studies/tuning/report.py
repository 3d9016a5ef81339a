"""A tuning run's report: the winner verified on MuJoCo C and MJX, the JSON and the figures
(convergence; the final population over a gain map).  See `spong_mj.studies.tuning.search`."""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from spong_mj.control.laws import resolve_law
from spong_mj.core.errors import InputError
from spong_mj.studies.robustness import plant_set_values
from spong_mj.studies.tuning.config import TuneConfig
from spong_mj.studies.tuning.result import TuneResult, plain, precision


def verify_winner(config: TuneConfig, model, gains: Mapping[str, float], tuned: list | None = None,
                  log: Callable[[str], None] | None = None) -> dict:
    """The winner over the plant set on MJX (one batch) and on MuJoCo C (one rollout per plant), both float64:
    per engine the share captured and the per-plant verdicts (a capture after max_time does not count),
    and how many plants agree with the tuning engine's verdicts `tuned` (where the plant set ran).

    Both engines run what the tuner ran: the controller keeps the nominal model (its M and bias in the
    torque, its K, S and energy) on every plant.  out['mujoco']['nominal_plant'] marks which plants are
    the nominal one."""
    from spong_mj.engines.batch import BatchRunner, CellSpec
    from spong_mj.engines.trajectory import simulate
    from spong_mj.model.mjcf import load_model

    controller = config.controller_config(gains)
    plants = plant_set_values(model, config.vary, dict(config.plant_set))
    n = len(next(iter(plants.values()))) if plants else 1
    out = {"gains": dict(gains), "n_plants": n, "tuning_engine": config.engine}
    t0 = time.perf_counter()
    c_verdicts = []
    log = log or (lambda text: None)
    for i in range(n):
        log(f"verifying the winner on MuJoCo C (float64): plant {i + 1} of {n}")
        plant = load_model(model.source, {**model.params.as_dict(), **{k: float(v[i]) for k, v in plants.items()}})
        v = simulate(plant, controller, np.asarray(config.x0), config.duration, config.dt, engine="mujoco",
                     rule=config.rule, controller_model=model).verdict
        c_verdicts.append(bool(v.captured) and float(v.t_capture) <= config.max_time)
    nominal = [all(math.isclose(float(v[i]), getattr(model.params, k)) for k, v in plants.items()) for i in range(n)]
    out["mujoco"] = {"captured": c_verdicts, "nominal_plant": nominal, "wall_s": time.perf_counter() - t0,
                     "torque_from": "the nominal model's M and bias (and K, S, energy)"}
    log(f"verifying the winner on MJX (float64): one batch of {n} plant(s), compiling first")
    t0 = time.perf_counter()
    with precision("float64"):
        runner = BatchRunner(model, controller, CellSpec(gains=config.names(), plant=tuple(plants)),
                             duration=config.duration, dt=config.dt, x0=config.x0, engine="mjx", dtype="float64",
                             rule=config.rule, controller_params=model.params)
        v = runner({**{k: np.full(n, gains[k]) for k in config.names()}, **plants})
    out["mjx"] = {"captured": (v["captured"].astype(bool) & (v["t_capture"] <= config.max_time)).tolist(),
                  "wall_s": time.perf_counter() - t0}
    for engine in ("mujoco", "mjx"):
        cap = out[engine]["captured"]
        out[engine]["capture_rate"] = float(np.mean(cap))
        if tuned is not None:
            out[engine]["agree_with_tuning"] = int(sum(a == b for a, b in zip(cap, tuned)))
    return out


def open_gain_map(path, config: TuneConfig):
    """A gain map over exactly the two tuned gains (other axes of one value): (x axis, y axis, value, label)."""
    from spong_mj.maps.analysis import gain_axis_names
    from spong_mj.maps.files import open_map

    if len(config.space) != 2:
        raise InputError(f"--map draws the population over a map of two gains; {len(config.space)} are tuned"
                         f" ({', '.join(config.names())})")
    ds = open_map(path)
    names = [n for n in gain_axis_names(ds) if ds[n].size > 1]
    law = resolve_law(ds.attrs.get("config", {}).get("controller", "pfl1")).name
    if law != config.law.name or names != list(config.names()):
        raise InputError(f"--map {path} maps {law} over {' x '.join(names) or 'no gain'}; the tuner varies"
                         f" {config.law.name} over {' x '.join(config.names())}")
    robust = "robust_fraction" in ds
    value = ds["robust_fraction"].values if robust else np.where(ds["captured"].values, ds["t_capture"].values, np.nan)
    value = value.reshape([ds[n].size for n in names] + [-1])[..., 0]
    return (ds[config.names()[1]].values, ds[config.names()[0]].values, value,
            "fraction of plants captured (map)" if robust else "time to capture [s] (map)")


def write_outputs(result: TuneResult, folder: Path, gain_map=None) -> TuneResult:
    """history.json, result.json, convergence.png and (two tuned gains) population.png in `folder`."""
    from spong_mj.core.files import atomic_path

    files = {"checkpoint": folder / "checkpoint.pkl", "history": folder / "history.json",
             "result": folder / "result.json", "convergence": plot_convergence(result, folder / "convergence.png")}
    if len(result.config.space) == 2:
        files["population"] = plot_population(result, folder / "population.png", gain_map)
    result = dataclasses.replace(result, files={k: str(v) for k, v in files.items()})
    for key, payload in (("history", {"config": result.config.as_dict(), "history": result.history}),
                         ("result", result.as_dict())):
        with atomic_path(files[key]) as tmp:
            tmp.write_text(json.dumps(plain(payload), indent=1))
    return result


def _objective_label(config: TuneConfig) -> tuple[str, float]:
    return {"capture_rate": ("plants captured [%]", 100.0), "time": ("mean time to capture [s]", 1.0)}.get(
        config.objective, (f"{config.objective} score", 1.0))


def plot_convergence(result: TuneResult, path: Path) -> Path:
    """Best and median objective of each generation and the best so far, against evaluations."""
    from spong_mj.viz.plots import Figure, pretty, save

    label, scale = _objective_label(result.config)
    h = result.history
    evals = [r["evaluations"] for r in h]
    fig = Figure(figsize=(7.5, 4.2))
    ax = fig.subplots()
    num = lambda key: [scale * (np.nan if r[key] is None else r[key]) for r in h]  # noqa: E731
    ax.plot(evals, num("median"), "-", color="0.6", label="median of the generation")
    ax.plot(evals, num("best"), "o", ms=3, color="#1f5fb4", label="best of the generation")
    ax.step(evals, num("best_so_far"), where="post", color="#c0392b", label="best so far")
    for a, b in zip(h, h[1:]):
        if b["restart"] != a["restart"]:
            ax.axvline(a["evaluations"], color="0.3", ls=":", lw=1)
    ax.set_xlabel("gain settings evaluated (dotted: restarts, population doubled)")
    ax.set_ylabel(label)
    ax.legend(fontsize=8)
    c = result.config
    limit = "no torque limit" if math.isinf(c.torque_limit) else f"|τ| ≤ {c.torque_limit:g} N m"
    ax.set_title(pretty(f"{c.law.title.format(**{**c.law.defaults(), **dict(c.fixed)})}: {c.objective}, {limit}; best "
                        + ", ".join(f"{k} {v:.4g}" for k, v in result.gains.items())), fontsize=9)
    return save(fig, path)


def plot_population(result: TuneResult, path: Path, gain_map=None) -> Path:
    """Every evaluated setting (grey), the final generation (coloured by value) and the best (star) in the
    plane of the two tuned gains (log-scaled where searched so), over the gain map where one is given;
    the axes span the search box and the map's cells."""
    from matplotlib.patches import Patch

    from spong_mj.viz.plots import NOT_CAPTURED, Figure, colormap, edges, gain_label, geometric, pretty, save, set_scale

    c = result.config
    (ydim, xdim), h = c.space, result.history
    fig = Figure(figsize=(6.4, 4.8))
    ax = fig.subplots()
    spans = {"x": [xdim.lo, xdim.hi], "y": [ydim.lo, ydim.hi]}
    if gain_map is not None:
        x, y, value, label = gain_map
        ex, ey = edges(x, geometric(x)), edges(y, geometric(y))
        spans = {"x": [*spans["x"], ex[0], ex[-1]], "y": [*spans["y"], ey[0], ey[-1]]}
        im = ax.pcolormesh(ex, ey, np.ma.masked_invalid(value), shading="flat",
                           cmap=colormap("viridis" if "fraction" in label else "viridis_r").with_extremes(bad=NOT_CAPTURED))
        if np.isfinite(value).any():
            fig.colorbar(im, ax=ax, label=label, shrink=0.85)
    every = np.array([g for r in h for g in r["gains"]])
    ax.plot(every[:, 1], every[:, 0], ".", ms=2, color="0.45", alpha=0.5, label="evaluated")
    last = np.array(h[-1]["gains"])
    if gain_map is None:  # the final generation coloured by its values; over a map, the map's colours say them
        label, scale = _objective_label(c)
        sc = ax.scatter(last[:, 1], last[:, 0], c=scale * np.asarray(h[-1]["value"], float), cmap="viridis", s=28,
                        edgecolors="k", linewidths=0.6, label="final generation", zorder=3)
        fig.colorbar(sc, ax=ax, label=label, shrink=0.85)
    else:
        ax.plot(last[:, 1], last[:, 0], "o", ms=5, mfc="white", mec="k", mew=0.7, label="final generation", zorder=3)
    ax.plot(result.gains[xdim.name], result.gains[ydim.name], "*", ms=16, mfc="#ffd84d", mec="k", label="best", zorder=4)
    for dim, axis in ((xdim, "x"), (ydim, "y")):
        getattr(ax, f"set_{axis}lim")(min(spans[axis]), max(spans[axis]))
        getattr(ax, f"set_{axis}label")(gain_label(dim.name))
        set_scale(ax, axis, dim.log)
    handles = ax.get_legend_handles_labels()[0]
    if gain_map is not None:
        handles.append(Patch(fc=NOT_CAPTURED, ec="0.6", label="not captured (map)"))
    ax.legend(handles=handles, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=4, frameon=False)
    title = c.law.title.format(**{**c.law.defaults(), **dict(c.fixed)})
    ax.set_title(pretty(f"{title}: {c.objective}, {result.evaluations} settings evaluated"), fontsize=9)
    return save(fig, path)
