"""Gain tuning: CMA-ES over all of a law's gains, each generation evaluated as one batch.

`tune(controller, objective=..., ...)` searches the law's gains (`Law.gains`) inside their
declared ranges, or ranges the caller narrows (`ranges={"kp": (5, 60)}`), in a unit box
mapped to each gain linearly or log-scaled (where the Gain says `log` or the range spans a
decade or more).  A gain given a value (`fixed={"kd": 6}`) is not tuned.  A gain whose
declared range is unbounded is searched a decade either side of its default.

Objectives (`OBJECTIVES`): 'capture_rate', the share of a plant set captured (default plant
set: the robustness ranking's, m2 +-10 %, lc2 +-10 %, I2 +-20 %, 3 values each, 27 plants;
ties broken by the mean time to capture, which can never outweigh one plant); 'time', the mean
time to capture over the plant set, a plant not captured counting as the run's duration
(minimised); 'performance' and 'robustness', the leaderboard scores of `spong_mj.studies.scores.scoring`
(run by its own settings: the profile's duration, start, torque limit unless `torque_limit` is
given, zoh feedback and disturbances; `criteria` picks the robustness criteria).

Constraints: `torque_limit` [N m] is a hard limit of the physics (the supervisor clips the
torque in every mode); `max_time` [s] is a hard limit per rollout (a capture after it does not
count); `min_capture_rate` is a hard limit enforced by ranking: a candidate capturing a smaller
share of the plant set ranks below every candidate that meets it (loss PENALTY + shortfall), so
the winner meets it whenever any evaluated candidate did (`TuneResult.feasible`).

The optimizer: `cmaes` 0.13 (CyberAgent's CMA-ES, NumPy only, a few hundred lines, ask/tell);
evosax 0.3 runs CMA-ES inside JAX but pulls flax and optax for an optimizer whose own cost is
negligible here: every generation's cost is its rollouts, one `BatchRunner` batch of
population x plants cells.  Restarts are IPOP: when a run stops (cmaes' own criteria, or
`patience` generations without improvement) the next starts from a random mean with twice
the population, until the evaluation budget is spent.  Every random draw comes from
`seed` (a generation reseeds the sampler from (seed, restart, generation)), and the optimizer
continues each generation from its serialized state, so a run resumed from its checkpoint
(`out`, written atomically after every generation) is the same computation as an
uninterrupted one.  A checkpoint of a different configuration is refused unless `force`.
The search space and TuneConfig are in `spong_mj.studies.tuning.config`, the report (verification, JSON,
figures) in `spong_mj.studies.tuning.report`.  The command line is `python -m spong_mj.tune` (spong_mj.cli.tune;
spong_mj/tune.py is its entry point).
"""

from __future__ import annotations

import math
import pickle
import time
from pathlib import Path
from typing import Callable

import numpy as np

from spong_mj.control.laws import Law
from spong_mj.control.metrics import NONFINITE_TORQUE, SuccessRule
from spong_mj.control.supervisor import ControllerConfig
from spong_mj.core.errors import InputError
from spong_mj.studies.robustness import plant_set_values
from spong_mj.studies.tuning.config import PENALTY, TuneConfig, tune_config
from spong_mj.studies.tuning.result import TuneResult, plain, precision

_RUNNERS: dict = {}  # the last few batch runners built, so repeated runs in a process compile once
_KEEP_RUNNERS = 4


def batch_runner(model, controller: ControllerConfig, names: tuple[str, ...], plants: tuple[str, ...], *,
                 duration: float, dt: float, x0, engine: str, dtype: str, rule: SuccessRule):
    """A BatchRunner over (gains `names`, plant parameters `plants`) cells, the controller keeping the model's
    parameters; the same arguments with a model of the same physics again give the same runner, whose
    compiled programs are reused (tune, its restarts at each population size, a resumed run, random_search)."""
    import jax

    from spong_mj.engines.batch import BatchRunner, CellSpec

    key = (model.physics_sha256, model.params, model.torque_range, controller, names, plants, duration, dt,
           tuple(x0), engine, dtype, rule, jax.config.jax_enable_x64)
    if key not in _RUNNERS:
        while len(_RUNNERS) >= _KEEP_RUNNERS:
            _RUNNERS.pop(next(iter(_RUNNERS)))
        _RUNNERS[key] = BatchRunner(model, controller, CellSpec(gains=names, plant=plants), duration=duration, dt=dt,
                                    x0=x0, engine=engine, dtype=dtype, rule=rule, controller_params=model.params)
    return _RUNNERS[key]


class Evaluator:
    """The objective of a population (P, d) of gain settings: one batch of P x n_plants rollouts (and,
    for the scores, the batch of P score cards of `spong_mj.studies.scores.scoring.Scorer`)."""

    def __init__(self, config: TuneConfig, model):
        self.config, self.model = config, model
        self.plants = plant_set_values(model, config.vary, dict(config.plant_set))
        self.n_plants = len(next(iter(self.plants.values()))) if self.plants else 1
        self.runner = self.scorer = None
        if config.objective in ("performance", "robustness"):
            from spong_mj.control.supervisor import Capture
            from spong_mj.studies.scores.scoring import Scorer, supervisor_keywords

            # the supervisor: the run's capture and release where given, else the profile's (scoring.card_supervisor)
            self.scorer = Scorer(config.controller_config().replace(capture=Capture()), config.names(),
                                 profile=config.profile, criteria=config.criteria, engine=config.engine, model=model,
                                 seed=config.seed, dtype=config.dtype, **supervisor_keywords(config),
                                 torque_limit=config.torque_limit if math.isfinite(config.torque_limit) else None)
        if config.needs_capture():
            self.runner = batch_runner(model, config.controller_config(), config.names(), tuple(self.plants),
                                       duration=config.duration, dt=config.dt, x0=config.x0, engine=config.engine,
                                       dtype=config.dtype, rule=config.rule)

    def __call__(self, gains: np.ndarray) -> dict[str, np.ndarray]:
        """gains (P, d) in the order of config.names() -> value, loss (what the optimizer ranks, minimised),
        violation (shortfall of min_capture_rate, 0 when met), capture_rate, mean_time [s], peak_torque
        (median over the captured plants) [N m], each (P,) (NaN where the plant set did not run), and
        captured (P, n_plants) where it ran."""
        c, P, n = self.config, len(gains), self.n_plants
        out = {k: np.full(P, np.nan) for k in ("capture_rate", "mean_time", "peak_torque")}
        out["nonfinite"] = np.zeros(P, int)  # runs stopped on a NaN or infinite torque of the law
        if self.runner is not None:
            inputs = {name: np.repeat(gains[:, i], n) for i, name in enumerate(c.names())}
            inputs.update({k: np.tile(v, P) for k, v in self.plants.items()})
            v = {k: a.reshape(P, n) for k, a in self.runner(inputs).items()}
            cap = v["captured"].astype(bool) & (v["t_capture"] <= c.max_time)
            t = np.where(cap, v["t_capture"], c.duration)
            out["nonfinite"] += (v["status"] == NONFINITE_TORQUE).sum(1)
            out.update(captured=cap, capture_rate=cap.mean(1), mean_time=t.mean(1),
                       peak_torque=np.array([np.median(p[k]) if k.any() else np.nan
                                             for p, k in zip(v["peak_torque"], cap)]))
        if c.objective == "capture_rate":
            out["value"] = out["capture_rate"]
            loss = -out["capture_rate"] + out["mean_time"] / c.duration / n  # ties: faster first
        elif c.objective == "time":
            out["value"] = loss = out["mean_time"]
        else:
            scores = self.scorer({k: gains[:, i] for i, k in enumerate(c.names())})
            out["value"] = np.asarray(scores[c.objective], float)
            out["nonfinite"] += scores["nonfinite_torque_runs"]
            loss = -out["value"]
        out["violation"] = np.maximum(c.min_capture_rate - np.nan_to_num(out["capture_rate"], nan=1.0), 0.0) \
            if c.min_capture_rate > 0 else np.zeros(P)
        out["loss"] = np.where(out["violation"] > 0, PENALTY + out["violation"], loss)
        return out


MAX_EVALUATIONS = 10**7  # gain settings per tune run


def _seed(config: TuneConfig, *keys: int) -> int:
    return int(np.random.SeedSequence([config.seed, *keys]).generate_state(1)[0])


def _optimizer(config: TuneConfig, restart: int):
    """The CMA-ES of a restart in the unit box: restart 0 from the law's defaults (where inside the box),
    later ones from a random mean with twice the previous population (IPOP)."""
    from cmaes import CMA

    d = len(config.space)
    if restart == 0:
        defaults = {g.name: g.default for g in config.law.gains}
        mean = np.array([float(dim.unit(defaults[dim.name])) if dim.lo <= defaults[dim.name] <= dim.hi else 0.5
                         for dim in config.space])
    else:
        mean = np.random.default_rng(_seed(config, restart)).uniform(0.0, 1.0, d)
    return CMA(mean=mean, sigma=config.sigma0, bounds=np.tile([0.0, 1.0], (d, 1)), seed=_seed(config, restart, 0),
               population_size=config.population * 2**restart)


def _record(config: TuneConfig, state: dict, units: np.ndarray, ev: dict, restart: int, gen: int) -> dict:
    gains = np.stack([dim.value(units[:, i]) for i, dim in enumerate(config.space)], 1)
    i = int(np.argmin(ev["loss"]))
    state["nonfinite"] = state.get("nonfinite", 0) + int((ev["nonfinite"] > 0).sum())  # settings, not runs
    best = state.get("best")
    if best is None or ev["loss"][i] < best["loss"]:
        state["best"] = best = {"gains": dict(zip(config.names(), gains[i].tolist())), "loss": float(ev["loss"][i]),
                                **{k: float(ev[k][i]) for k in ("value", "violation", "capture_rate", "mean_time",
                                                               "peak_torque")},
                                "captured": ev["captured"][i].tolist() if "captured" in ev else None}
    return plain({"restart": restart, "restart_generation": gen, "population": len(units),
                   "evaluations": state["evaluations"], "gains": gains.tolist(), "value": ev["value"].tolist(),
                   "loss": ev["loss"].tolist(), "best": float(ev["value"][i]),
                   "median": float(np.nanmedian(ev["value"])), "best_so_far": best["value"]})


def _manifest(config: TuneConfig, model) -> dict:
    import jax

    # a device's batch size can change float32 results in the last bits: resume on the same layout
    return {"fingerprint": config.fingerprint(), "physics_sha256": model.physics_sha256,
            "devices": len(jax.local_devices())}


def _load_checkpoint(path: Path, manifest: dict, force: bool) -> dict | None:
    if not path.exists():
        return None
    try:
        with open(path, "rb") as f:
            state = pickle.load(f)
        same = state.get("manifest") == manifest
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError, ValueError, TypeError):
        state, same = None, False
    if same:
        return state
    if force:
        return None
    raise InputError(f"out {path.parent} holds a tuning run of a different configuration (or model, or number of"
                     " devices), or an unreadable checkpoint; give force=True to start over there, or another out",
                     options=("out", "force"))


def _save_checkpoint(path: Path, state: dict) -> None:
    from spong_mj.core.files import atomic_path

    with atomic_path(path) as tmp:
        tmp.write_bytes(pickle.dumps(state))


def _model(model):
    from spong_mj.model.mjcf import AcrobotModel, load_model

    return model if isinstance(model, AcrobotModel) else load_model(model)


def _generation(config: TuneConfig, state: dict, opt, evaluator: Evaluator) -> dict:
    """One generation: ask (sampler reseeded from (seed, restart, generation)), evaluate as one batch, tell;
    a restart when cmaes stops or `patience` generations bring no improvement.  Updates `state` (the
    next optimizer serialized in it) and returns the generation's record."""
    opt.reseed_rng(_seed(config, state["restart"], opt.generation + 1))
    units = np.array([opt.ask() for _ in range(opt.population_size)])
    ev = evaluator(np.stack([dim.value(units[:, i]) for i, dim in enumerate(config.space)], 1))
    opt.tell(list(zip(units, ev["loss"].tolist())))
    state["evaluations"] += len(units)
    record = _record(config, state, units, ev, state["restart"], opt.generation)
    state["history"].append(record)
    if min(record["loss"]) < state["restart_best"] - 1e-12:
        state["restart_best"], state["stall"] = min(record["loss"]), 0
    else:
        state["stall"] += 1
    if opt.should_stop() or state["stall"] >= config.patience:
        state["restart"] += 1
        opt = _optimizer(config, state["restart"])
        state.update(stall=0, restart_best=math.inf)
    state["optimizer"] = pickle.dumps(opt)
    return record


def tune(controller: "str | Law | TuneConfig" = "pfl1", *, model=None, max_evaluations: int = 2000,
         max_generations: int | None = None, max_restarts: int = 8, out: str | Path | None = None,
         force: bool = False, verify: bool = True, map_path: str | Path | None = None,
         progress: Callable[[dict], None] | None = None, log: Callable[[str], None] | None = None,
         **options) -> TuneResult:
    """Tune a law's gains by CMA-ES with IPOP restarts (see the module doc); returns a `TuneResult`.

    controller: a law (name, 'module:NAME', `Law`) with the options of `tune_config` as keywords
    (objective, ranges, fixed, vary, plant_set, torque_limit, max_time, min_capture_rate, duration,
    engine, dtype, population, seed, ...), or a TuneConfig.  model: an AcrobotModel or an MJCF path
    (default: the packaged model).  The run stops before a generation that would exceed
    max_evaluations (gain settings evaluated; each runs the whole plant set), after max_generations
    generations in all (None: no limit) or when restart max_restarts has ended; none of these is part
    of the configuration, so a larger budget continues a finished run.  out: a folder for the
    checkpoint (after every generation), history.json, result.json, convergence.png and, with two
    tuned gains, population.png (over the gain map `map_path`, if given).  verify: re-run the winner
    on MuJoCo C and MJX over the plant set.  progress(record): after every generation; log(text): what
    the verification is doing, before each of its steps.
    """
    config = controller if isinstance(controller, TuneConfig) else tune_config(controller, **options)
    if isinstance(controller, TuneConfig) and options:
        raise InputError(f"tune: give a TuneConfig or options, not both ({', '.join(options)})")
    checks = {"max_evaluations": (max_evaluations, config.population), "max_restarts": (max_restarts, 0)}
    if max_generations is not None:
        checks["max_generations"] = (max_generations, 1)
    for name, (v, low) in checks.items():
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < low:
            why = " (one generation of the first population)" if name == "max_evaluations" else ""
            raise InputError(f"{name} must be a whole number >= {low}{why}, got {v!r}", options=(name,))
    if max_evaluations > MAX_EVALUATIONS:
        raise InputError(f"max_evaluations {max_evaluations:,} is more than {MAX_EVALUATIONS:,} (the history keeps every"
                         " candidate; a larger search is many runs of its own)", options=("max_evaluations",))
    max_evaluations, max_restarts = int(max_evaluations), int(max_restarts)
    max_generations = None if max_generations is None else int(max_generations)
    model = _model(model)
    from spong_mj.studies.tuning.report import open_gain_map, verify_winner, write_outputs

    gain_map = open_gain_map(map_path, config) if map_path is not None else None
    folder = Path(out) if out is not None else None
    if folder is not None and folder.exists() and not folder.is_dir():
        raise InputError(f"out {folder} exists and is not a folder", options=("out",))
    if folder is not None and folder.suffix.lower() in (".json", ".png", ".npz", ".pkl") and not folder.exists():
        raise InputError(f"out {folder} looks like a file name: out is the folder that tune writes result.json,"
                         " history.json and its plots into", options=("out",))
    manifest = _manifest(config, model)
    state = _load_checkpoint(folder / "checkpoint.pkl", manifest, force) if folder is not None else None
    if state and log:
        log(f"resuming in {folder}: {len(state['history'])} generation(s), {state['evaluations']} gain settings"
            " evaluated, kept")
    state = state or {"manifest": manifest, "history": [], "restart": 0, "optimizer": pickle.dumps(_optimizer(config, 0)),
                      "evaluations": 0, "stall": 0, "restart_best": math.inf, "wall_s": 0.0}
    if log and not state["history"]:
        log(f"tuning {config.law.name} over {', '.join(config.names())} ({config.objective}; CMA-ES, population"
            f" {config.population}, up to {max_evaluations:,} evaluations of {config.duration:g} s runs on"
            f" {config.engine}): the first generation compiles its batch first (seconds to a minute) ...")
    evaluator, stop = None, "budget"  # wall_s: time in generations (compile included), over all sessions
    with precision(config.dtype):
        while True:
            opt = pickle.loads(state["optimizer"])  # each generation continues from the serialized state
            if max_generations is not None and len(state["history"]) >= max_generations:
                stop = "generations"
                break
            if state["restart"] > max_restarts:
                stop = "restarts"
                break
            if state["evaluations"] + opt.population_size > max_evaluations:
                break
            t_gen = time.perf_counter()
            evaluator = evaluator or Evaluator(config, model)
            record = _generation(config, state, opt, evaluator)
            state["wall_s"] += time.perf_counter() - t_gen
            if folder is not None:
                _save_checkpoint(folder / "checkpoint.pkl", state)
            if progress:
                progress({**record, "wall_s": state["wall_s"]})
        best = state["best"]  # max_evaluations >= the first population: a generation ran
        winner = _winner(config, best)
        verification = None
        if verify:
            cached = state.get("verification")
            verification = cached if cached and cached["gains"] == winner else verify_winner(config, model, winner,
                                                                                           best["captured"], log)
            state["verification"] = verification
            if folder is not None:
                _save_checkpoint(folder / "checkpoint.pkl", state)
    result = TuneResult(method="cma-es", config=config, gains=winner, value=best["value"],
                        feasible=best["violation"] == 0, capture_rate=best["capture_rate"], mean_time=best["mean_time"],
                        peak_torque=best["peak_torque"], evaluations=state["evaluations"],
                        generations=len(state["history"]), runs=state["history"][-1]["restart"] + 1, stop=stop,
                        wall_s=state["wall_s"],
                        history=state["history"], verification=verification,
                        nonfinite_torque_evaluations=state.get("nonfinite", 0))
    return write_outputs(result, folder, gain_map) if folder is not None else result


def _winner(config: TuneConfig, best: dict) -> dict[str, float]:
    """The best candidate's tuned gains with the fixed ones (numbers only), in the law's order."""
    values = {**{k: float(v) for k, v in config.fixed if k in config.law.number_names()}, **best["gains"]}
    return {k: values[k] for k in config.law.number_names() if k in values}


def random_search(controller: "str | Law | TuneConfig" = "pfl1", *, evaluations: int, model=None,
                  **options) -> TuneResult:
    """The baseline: `evaluations` gain settings drawn uniformly in the same (scaled) search box, seeded,
    in batches of the configuration's population, with the same objective and constraints as `tune`."""
    config = controller if isinstance(controller, TuneConfig) else tune_config(controller, **options)
    if isinstance(evaluations, bool) or not isinstance(evaluations, int) or evaluations < 1:
        raise InputError(f"evaluations must be a whole number >= 1, got {evaluations!r}")
    model = _model(model)
    rng = np.random.default_rng(_seed(config, 2**31))  # a stream of its own, apart from tune's restarts
    t0 = time.perf_counter()
    state = {"evaluations": 0, "history": []}
    with precision(config.dtype):
        evaluator = Evaluator(config, model)
        for k in range(0, evaluations, config.population):
            units = rng.uniform(0.0, 1.0, (min(config.population, evaluations - k), len(config.space)))
            ev = evaluator(np.stack([dim.value(units[:, i]) for i, dim in enumerate(config.space)], 1))
            state["evaluations"] += len(units)
            state["history"].append(_record(config, state, units, ev, 0, len(state["history"]) + 1))
    best = state["best"]
    return TuneResult(method="random", config=config, gains=_winner(config, best),
                      value=best["value"], feasible=best["violation"] == 0, capture_rate=best["capture_rate"],
                      mean_time=best["mean_time"], peak_torque=best["peak_torque"], evaluations=state["evaluations"],
                      generations=len(state["history"]), runs=1, stop="budget", wall_s=time.perf_counter() - t0,
                      history=state["history"], nonfinite_torque_evaluations=state["nonfinite"])


