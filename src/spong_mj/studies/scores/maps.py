"""Score maps: a leaderboard score over the gain plane (`python -m spong_mj.sweep --score ...`).

Every gain cell is one setting; its 723 runs (or those of the criteria asked for) and those of
the other cells of a chunk are one batch (`spong_mj.studies.scores.scoring.Scorer`).  Finished chunks go to a
checkpoint folder (`spong_mj.maps.checkpoint.ChunkStore`), so an interrupted map resumes.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from spong_mj.control import leaderboard
from spong_mj.control.supervisor import Capture
from spong_mj.core.errors import InputError
from spong_mj.engines.compiled import program_counts
from spong_mj.studies.scores.scoring import Scorer, supervisor_keywords

SCORES = ("performance", "robustness")


def score_arrays(criteria: Sequence[str]) -> tuple[str, ...]:
    """The (P,) arrays of a score map: the two scores, success, the costs, each criterion's share."""
    return ("performance", "robustness", "swung_up", *leaderboard.COST_NAMES, *(f"share_{k}" for k in criteria))


def flat_scores(scores: dict) -> dict[str, np.ndarray]:
    """An `aggregate` dict as the (P,) arrays of `score_arrays`."""
    values = {"performance": scores["performance"], "robustness": scores["robustness"],
              "swung_up": np.asarray(scores["costs"]["height_success"], bool),
              **{k: np.asarray(scores["costs"][k], float) for k in leaderboard.COST_NAMES},
              **{f"share_{k}": v["fraction"] for k, v in scores["criteria"].items()}}
    return {k: values[k] for k in score_arrays(scores["criteria"])}


def score_map(config, *, score: str = "robustness", profile: str = "spong", criteria: Sequence[str] | None = None,
              engine: str | None = None, seed: int = 0, torque_limit: float | None = None, checkpoint: str | Path | None = None,
              progress: Callable[[int, int], None] | None = None, log: Callable[[str], None] = print,
              chunk_cells: int | None = None, compile_threads: int | None = None):
    """The map (xarray.Dataset over the config's gain axes) of the leaderboard scores of every gain cell
    of a SweepConfig: data variables performance, robustness, swung_up, the five costs and
    share_<criterion>; attrs: the settings, the score asked for (`score`, what the heatmap shows).
    The config's kernel, dtype, model and controller settings apply; the leaderboard fixes the rest
    (dt, duration, start, feedback zoh, torque limit: the profile's unless torque_limit).  engine:
    'analytic' by default, the leaderboard's arithmetic (eqs. (1)-(2); MJX agrees to 1e-11), or 'mjx'.
    compile_threads: `Scorer`'s."""
    from spong_mj.maps.checkpoint import ChunkStore
    from spong_mj.maps.files import map_dataset
    from spong_mj.model.mjcf import load_model

    if score not in SCORES:
        raise InputError(f"score {score!r}: allowed {', '.join(SCORES)}", options=("score",))
    config = dataclasses.replace(config, engine=engine or "analytic")
    if score == "performance":
        criteria = ()  # the performance run alone
    t0 = time.perf_counter()
    axes = {k: np.asarray(v, float) for k, v in config.gain_axes().items()}
    if "rho" in axes:
        raise InputError("a score map maps the law's gains; rho (the capture level) is not one", options=("rho",))
    mapped = [k for k, v in axes.items() if len(v) > 1]
    if not mapped:
        raise InputError("a score map needs at least one gain axis with more than one value")
    model = load_model(config.model, dict(config.set))
    # the supervisor: the map's capture and release where given, else the profile's (scoring.card_supervisor)
    base = config.controller_config({k: float(v[0]) for k, v in axes.items()}).replace(capture=Capture())
    scorer = Scorer(base, tuple(mapped), profile=profile, criteria=criteria, engine=config.engine,
                    model=model, seed=seed, dtype=config.dtype, torque_limit=torque_limit,
                    kernel=config.kernel, chunk_cells=chunk_cells or config.chunk, compile_threads=compile_threads,
                    **supervisor_keywords(config))
    shape = tuple(len(axes[k]) for k in mapped)
    grid = np.meshgrid(*[axes[k] for k in mapped], indexing="ij")
    gains = {k: g.ravel() for k, g in zip(mapped, grid)}
    n = len(gains[mapped[0]])
    chunk = min(scorer.per_call, n)
    n_chunks = -(-n // chunk)
    settings = scorer.settings
    what = {"config": config.fingerprint(), "score": score, "profile": profile, "criteria": list(scorer.plan.criteria),
            "seed": seed, "torque_limit": scorer.torque_limit}
    manifest = {"fingerprint": hashlib.sha256(json.dumps(what, sort_keys=True).encode()).hexdigest(),
                "physics_sha256": model.physics_sha256, "n_cells": n, "chunk": chunk}
    store = ChunkStore(checkpoint, manifest, score_arrays(scorer.plan.criteria), log) if checkpoint else None
    parts: dict[int, dict] = {}
    t_run = time.perf_counter()
    done = 0
    for i in range(n_chunks):
        lo, hi = i * chunk, min(n, (i + 1) * chunk)
        if store is not None and i in store.done:
            done += hi - lo
            continue
        flat = flat_scores(scorer({k: v[lo:hi] for k, v in gains.items()}))
        if store is not None:
            store.save(i, flat, lo, hi)
        else:
            parts[i] = flat
        done += hi - lo
        if progress:
            progress(done, n)
    if store is not None:
        arrays = store.assemble(n_chunks)
    else:
        arrays = {k: np.concatenate([parts[i][k] for i in range(n_chunks)]) for k in parts[0]}
    arrays = {k: v.reshape(shape) for k, v in arrays.items()}
    meta = {"kind": "score map", "score": score, "version": leaderboard.VERSION, "profile": profile,
            "criteria": list(scorer.plan.criteria) if score == "robustness" else [],
            "settings": {"dt": settings.dt, "duration": settings.duration, "torque_limit": scorer.torque_limit,
                         "x0": list(settings.x0), "normalize": settings.normalize},
            "controller": base.law.name, "fixed_gains": {k: float(v[0]) for k, v in axes.items() if k not in mapped},
            "engine": config.engine, "dtype": config.dtype, "seed": seed, "axes": mapped,
            "runs_per_cell": scorer.plan.n_cells, "model_sha256": model.sha256,
            "timing": {"wall_s": time.perf_counter() - t0, "run_s": time.perf_counter() - t_run,
                       "programs": program_counts(runner for runner, _ in scorer.runners)}}
    if score == "performance":
        arrays.pop("robustness")
    ds = map_dataset({k: axes[k] for k in mapped}, arrays, meta)
    if store is not None:
        store.remove()
    return ds


def score_map_summary(ds) -> str:
    """What a score map holds: the score of how many cells, the best cell, the cells with a swing-up."""
    score = ds.attrs["score"]
    value = ds[score].values
    best = np.unravel_index(np.nanargmax(value), value.shape)
    cell = ", ".join(f"{n} = {ds[n].values[i]:.4g}" for n, i in zip(ds.attrs["axes"], best))
    t = ds.attrs["timing"]
    return "\n".join([
        f"{ds.attrs['version']}; {score} score of {value.size} gain cells ({ds.attrs['runs_per_cell']} runs"
        f" each, profile {ds.attrs['profile']}, |tau| <= {ds.attrs['settings']['torque_limit']:g} N m)",
        f"best: {cell}: {value[best]:.3f}; cells with a swing-up: {int(ds['swung_up'].values.sum())};"
        f" mean {np.nanmean(value):.3f}",
        f"wall {t['wall_s']:.1f} s ({ds.attrs['engine']} engine, {ds.attrs['dtype']})"])


def plot_score_map(ds, path: str | Path) -> Path:
    """Heatmap of a score map's score (the first two gain axes)."""
    from matplotlib.figure import Figure

    from spong_mj.core.files import check_writable

    path = check_writable(path, (".png",))
    score = ds.attrs["score"]
    names = list(ds.attrs["axes"])
    value = ds[score].values
    fig = Figure(figsize=(6.2, 4.8))
    ax = fig.add_subplot(1, 1, 1)
    if len(names) == 1:
        ax.plot(ds[names[0]].values, value, "o-", ms=3)
        ax.set_xlabel(names[0])
        ax.set_ylabel(f"{score} score")
    else:
        x, y = ds[names[0]].values, ds[names[1]].values
        v2 = value.reshape(len(x), len(y), -1)[..., 0]
        im = ax.pcolormesh(x, y, v2.T, shading="nearest", cmap="viridis", vmin=0, vmax=1)
        fig.colorbar(im, ax=ax, label=f"{score} score")
        best = np.unravel_index(np.nanargmax(v2), v2.shape)
        ax.plot(x[best[0]], y[best[1]], "r*", ms=12, label=f"best {v2[best]:.3f} ({x[best[0]]:.3g}, {y[best[1]]:.3g})")
        ax.legend(loc="upper right", fontsize=8)
        ax.set_xlabel(names[0])
        ax.set_ylabel(names[1])
    crit = ", ".join(ds.attrs["criteria"]) if score == "robustness" else "one undisturbed run"
    ax.set_title(f"{ds.attrs['controller']}: leaderboard {score} score ({ds.attrs['profile']} profile)\n{crit}",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path
