"""Leaderboard scores of any controller, for one setting (a score card) or a whole population at once.

The definitions are the RealAIGym acrobot leaderboard's (`spong_mj.control.leaderboard`): the
performance score of one undisturbed run and the robustness score, the mean over six
criteria of the share of levels passed (robustness_v2/benchmark_controller.py):
- model: 10 parameters x 21 levels, each changed alone while the controller keeps the
  nominal model: motor inertia Ir, m1 r1, I1, b1, cf1, m2 r2, m2, I2, b2, cf2 (r: the centre
  of mass; I about the joint, as the leaderboard's plant defines it: I_joint = I + m lc^2 here);
- velocity noise (21 levels, 10 runs each, a level passes when more than half succeed);
- torque noise (21 x 10); torque response k (21); measurement delay (21); 50 random pulse profiles.
A run succeeds when its true final state is within (0.35, 0.35, 1, 1) of upright.
Every run of a card is one cell of one batch (`spong_mj.engines.batch`): 1 + 210 + 210 + 210 + 21 + 21 + 50
= 723 cells, a population of P settings P x 723; noise and pulses are seeded per cell.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from spong_mj.control import leaderboard
from spong_mj.control.disturbances import DisturbanceSpec, Pulses
from spong_mj.control.metrics import NONFINITE_TORQUE
from spong_mj.core.deprecation import deprecated_alias
from spong_mj.core.errors import InputError
from spong_mj.core.records import Record
from spong_mj.engines.simulation import check_law_for

CRITERIA = ("model", "velocity_noise", "torque_noise", "torque_response", "delay", "perturbations")
MODEL_PARAMETERS = ("Ir", "m1r1", "I1", "b1", "cf1", "m2r2", "m2", "I2", "b2", "cf2")
N_LEVELS, REPETITIONS, PROFILES = 21, 10, 50
PLANT_INPUTS = ("lc1", "I1", "m2", "lc2", "I2")
DISTURB_INPUTS = ("b1", "b2", "cf1", "cf2", "Ir", "velocity_noise", "torque_noise", "torque_response", "delay",
                  "pulses")
PERFORMANCE = -1  # the criterion index of the performance run
# runs of each criterion: levels (x repetitions, x parameters for the model)
CRITERION_RUNS = {"model": len(MODEL_PARAMETERS) * N_LEVELS, "velocity_noise": N_LEVELS * REPETITIONS,
                  "torque_noise": N_LEVELS * REPETITIONS, "torque_response": N_LEVELS, "delay": N_LEVELS,
                  "perturbations": PROFILES}


@dataclasses.dataclass(frozen=True)
class Plan:
    """The cells of one score card: per-cell inputs, and which criterion and level each serves."""

    settings: leaderboard.Settings
    inputs: dict[str, np.ndarray]
    criterion: np.ndarray  # index into `criteria`, PERFORMANCE for the performance run
    level: np.ndarray  # level index within the criterion (model: parameter * N_LEVELS + level)
    criteria: tuple[str, ...]
    levels: dict[str, np.ndarray]  # the level values shown (model: (10, 21))
    disturbance: DisturbanceSpec  # every criterion's disturbances (a batch of all cells)
    groups: tuple[tuple[DisturbanceSpec, np.ndarray], ...]  # the cells of each criterion's disturbances

    @property
    def n_cells(self) -> int:
        return len(self.criterion)


def check_criteria(criteria: Sequence[str] | None) -> tuple[str, ...]:
    criteria = tuple(CRITERIA if criteria is None else criteria)  # () : the performance run alone
    bad = [c for c in criteria if c not in CRITERIA]
    if bad or len(set(criteria)) != len(criteria):
        raise InputError(f"criteria {', '.join(bad) or list(criteria)!r}: allowed (each once) {', '.join(CRITERIA)}")
    return criteria


def model_levels(params: Mapping[str, float], st: leaderboard.Settings) -> dict[str, np.ndarray]:
    """The 10 x 21 values of the model criterion, as the leaderboard lists them (scaled for 'spong')."""
    fm, fl, ft, torque = st.factors
    rel = np.linspace(0.75, 1.25, N_LEVELS)
    m1, m2, lc1, lc2 = params["m1"], params["m2"], params["lc1"], params["lc2"]
    i1j, i2j = params["I1"] + m1 * lc1**2, params["I2"] + m2 * lc2**2
    return {"Ir": np.linspace(0.0, 1e-4, N_LEVELS) * fm * fl**2, "m1r1": rel * m1 * lc1, "I1": rel * i1j,
            "b1": np.linspace(-0.1, 0.1, N_LEVELS) * torque * ft, "cf1": np.linspace(-0.2, 0.2, N_LEVELS) * torque,
            "m2r2": rel * m2 * lc2, "m2": rel * m2, "I2": rel * i2j,
            "b2": np.linspace(-0.1, 0.1, N_LEVELS) * torque * ft, "cf2": np.linspace(-0.2, 0.2, N_LEVELS) * torque}


def model_cell(name: str, value: float, params: Mapping[str, float]) -> dict[str, float]:
    """The cell inputs (this package's centre-of-mass inertias) of one model level: the other
    joint-axis inertias and masses kept, as the leaderboard's plant keeps them."""
    m1, m2, lc1, lc2 = params["m1"], params["m2"], params["lc1"], params["lc2"]
    i1j, i2j = params["I1"] + m1 * lc1**2, params["I2"] + m2 * lc2**2
    cell = {"lc1": lc1, "I1": params["I1"], "m2": m2, "lc2": lc2, "I2": params["I2"]}
    if name == "m1r1":
        cell.update(lc1=value / m1, I1=i1j - value**2 / m1)
    elif name == "I1":
        cell.update(I1=value - m1 * lc1**2)
    elif name == "m2r2":
        cell.update(lc2=value / m2, I2=i2j - value**2 / m2)
    elif name == "m2":
        cell.update(m2=value, I2=i2j - value * lc2**2)
    elif name == "I2":
        cell.update(I2=value - m2 * lc2**2)
    else:  # Ir, b, cf: disturbance values
        cell[name] = value
    return cell


def plan(st: leaderboard.Settings, params: Mapping[str, float], criteria: Sequence[str] | None = None,
         seed: int = 0) -> Plan:
    """The cells of a score card: the performance run first, then each criterion's levels x repetitions."""
    criteria = check_criteria(criteria)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**32:
        raise InputError(f"seed must be a whole number in [0, 2^32), got {seed!r}")
    fm, fl, ft, torque = st.factors
    nominal = {"lc1": params["lc1"], "I1": params["I1"], "m2": params["m2"], "lc2": params["lc2"], "I2": params["I2"]}
    rows: list[tuple[int, int, dict]] = [(PERFORMANCE, 0, {})]
    levels: dict[str, np.ndarray] = {}
    for ci, name in enumerate(criteria):
        if name == "model":
            table = model_levels(params, st)
            levels[name] = np.stack([table[p] for p in MODEL_PARAMETERS])
            rows += [(ci, pi * N_LEVELS + li, model_cell(p, float(v), params))
                     for pi, p in enumerate(MODEL_PARAMETERS) for li, v in enumerate(table[p])]
        elif name in ("velocity_noise", "torque_noise"):
            top = 0.5 / ft if name == "velocity_noise" else 1.1 * torque
            levels[name] = np.linspace(0.0, top, N_LEVELS)
            rows += [(ci, li, {name: float(v)}) for li, v in enumerate(levels[name]) for _ in range(REPETITIONS)]
        elif name == "torque_response":
            levels[name] = np.linspace(0.1, 2.0, N_LEVELS)
            rows += [(ci, li, {name: float(v)}) for li, v in enumerate(levels[name])]
        elif name == "delay":
            steps = np.rint(np.linspace(0.0, 0.04, N_LEVELS) * ft / st.dt).astype(int)
            levels[name] = steps * st.dt  # whole steps (exact for the leaderboard's 2 ms; rounded when scaled)
            rows += [(ci, li, {"delay": int(s)}) for li, s in enumerate(steps)]
        else:  # perturbations
            levels[name] = np.arange(PROFILES, dtype=float)
            rows += [(ci, li, {"pulses": 1.0}) for li in range(PROFILES)]
    # each run's seed from its index in the plan of every criterion, so that a subset of the criteria (or
    # another order) draws what the whole card draws for them
    offset = dict(zip(CRITERIA, np.cumsum([1] + [CRITERION_RUNS[c] for c in CRITERIA])))
    first = {ci: next(i for i, r in enumerate(rows) if r[0] == ci) for ci in range(len(criteria))}
    full = np.array([0 if ci == PERFORMANCE else offset[criteria[ci]] + i - first[ci]
                     for i, (ci, _, _) in enumerate(rows)], dtype=np.uint64)
    defaults = {**nominal, **{k: (0 if k == "delay" else 1.0 if k == "torque_response" else 0.0) for k in DISTURB_INPUTS}}
    inputs = {k: np.array([r[2].get(k, v) for r in rows], dtype=int if k == "delay" else float)
              for k, v in defaults.items()}
    inputs["seed"] = ((seed * 1_000_003 + full) % 2**32).astype(np.uint32)
    pulses = Pulses(per_joint=3, gap=1.0 * ft, horizon=st.duration, width=(0.05 * ft, 0.1 * ft),
                    amplitude=(0.5 * torque, 5.0 * torque), joints=(1,))
    own = {"model": DisturbanceSpec(friction=True, motor=True), "velocity_noise": DisturbanceSpec(sensor_noise=True),
           "torque_noise": DisturbanceSpec(actuator=True), "torque_response": DisturbanceSpec(actuator=True),
           "delay": DisturbanceSpec(max_delay=int(inputs["delay"].max())),
           "perturbations": DisturbanceSpec(pulses=pulses)}
    criterion = np.array([r[0] for r in rows])
    specs = [own["model"] if "model" in criteria else DisturbanceSpec()] + [own[c] for c in criteria]
    groups: dict[DisturbanceSpec, list[int]] = {}
    for i, ci in enumerate(criterion):  # the performance run with the model's cells (or alone)
        groups.setdefault(specs[0 if ci == PERFORMANCE else ci + 1], []).append(i)
    union = DisturbanceSpec()
    for spec in groups:
        union = union.union(spec)
    return Plan(settings=st, inputs=inputs, criterion=criterion, level=np.array([r[1] for r in rows]),
                criteria=criteria, levels=levels, disturbance=union,
                groups=tuple((spec, np.asarray(idx)) for spec, idx in groups.items()))


def aggregate(p: Plan, results: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """Scores from the verdicts of a plan's cells; results[name]: (P, n_cells)."""
    costs = {k: results[k][:, 0] for k in leaderboard.COST_NAMES + ("height_success",)}
    out: dict[str, Any] = {"performance": leaderboard.performance_score(costs, p.settings.normalize),
                           "costs": costs, "criteria": {}}
    ok = np.asarray(results["final_success"], bool)
    fractions = []
    for ci, name in enumerate(p.criteria):
        mine = p.criterion == ci
        lv = p.level[mine]
        per_level = np.stack([ok[:, mine][:, lv == i].mean(1) for i in range(lv.max() + 1)], -1)
        frac = (per_level > 0.5).mean(-1)  # noisy criteria: a majority of the repetitions
        out["criteria"][name] = {"fraction": frac, "level_success": per_level}
        fractions.append(frac)
    out["robustness"] = np.mean(fractions, axis=0) if fractions else np.full(len(ok), np.nan)
    out["nonfinite_torque_runs"] = (np.asarray(results["status"]) == NONFINITE_TORQUE).sum(1)
    return out


def default_compile_threads(platform: str, n_groups: int) -> int:
    """Threads that compile a Scorer's groups by default: one per group on a GPU (the first run of the
    Sigma1 128 x 128 robustness map on one H100: 28.1-28.6 s -> 18.7-19.3 s, the same map), one on a
    CPU (no faster there: its cores both compile and step)."""
    return n_groups if platform == "gpu" else 1


def check_swing_up(law) -> None:
    """Refuse a law that only balances: the leaderboard starts hanging down and scores a swing-up."""
    if law.balance_only:
        raise InputError(f"{law.name} only balances near upright (no swing-up from the leaderboard's hanging"
                         " start): score a swing-up law (pfl1, pfl2, energy or MODULE:NAME)", options=("controller",))


class Scorer:
    """The leaderboard scores of settings of one law: `scorer(gains)` with gains[name] (P,) for the
    gains in `names` (the config's other gains fixed) -> `aggregate`'s dict.  Each group of cells
    with the same disturbances (`Plan.groups`: the delay's history, say, only where the delay is
    the criterion) is one compiled batch; settings go `per_call` at a time through every group.
    compile_threads: how many groups `compiling` compiles at once (1: each as it runs; None:
    `default_compile_threads`)."""

    def __init__(self, config, names: Sequence[str] = (), *, profile: str = "spong",
                 criteria: Sequence[str] | None = None, engine: str = "analytic", model=None, seed: int = 0,
                 dtype: str = "float32", torque_limit: float | None = None, chunk_cells: int | None = None,
                 kernel: str = "auto", compile_threads: int | None = None):
        from spong_mj.control.supervisor import ControllerConfig
        from spong_mj.engines.batch import BatchRunner, CellSpec
        from spong_mj.engines.simulation import DEFAULT_X0
        from spong_mj.model.mjcf import AcrobotModel, load_model

        self.model = model if isinstance(model, AcrobotModel) else load_model(model)
        params = self.model.params.as_dict()
        self.settings = leaderboard.settings(profile, params, DEFAULT_X0)
        self.torque_limit = self.settings.torque_limit if torque_limit is None else torque_limit
        base = config if isinstance(config, ControllerConfig) else ControllerConfig(config)
        check_swing_up(base.law)
        check_law_for(base.law, (engine,), options=dict(base.options))
        self.config = base.replace(feedback="zoh", torque_limit=self.torque_limit)
        self.names = tuple(names)
        for k in self.names:
            if k not in self.config.law.number_names():
                raise InputError(f"{k!r} is not a gain of {self.config.law.name};"
                                 f" gains: {', '.join(self.config.law.number_names())}")
        self.engine, self.dtype, self.seed = engine, dtype, seed
        self.plan = plan(self.settings, params, criteria, seed)
        n_steps = round(self.settings.duration / self.settings.dt)
        costs = leaderboard.CostSpec(n_samples=n_steps, dt=self.settings.dt, l1=params["l1"], l2=params["l2"],
                                     height=leaderboard.HEIGHT * (params["l1"] + params["l2"]))
        cells = CellSpec(gains=self.names, plant=PLANT_INPUTS, seed=True, disturb=DISTURB_INPUTS)
        import jax

        with jax.enable_x64(dtype == "float64"):
            self.runners = [(BatchRunner(self.model, self.config, cells, duration=n_steps * self.settings.dt,
                                         dt=self.settings.dt, x0=self.settings.x0, engine=engine, dtype=dtype,
                                         controller_params=self.model.params, disturbance=spec, costs=costs,
                                         kernel=kernel), idx) for spec, idx in self.plan.groups]
        self.steps = n_steps
        if chunk_cells is None:  # as a gain map's batches: 256 cells per CPU, 65,536 per GPU (MJX), 4M (kernel)
            from spong_mj.maps.gain_map import default_chunk

            runner = self.runners[0][0]
            chunk_cells = default_chunk(1 << 40, runner.devices[0].platform, len(runner.devices), runner.kernel)
        self.chunk_cells = chunk_cells
        self.per_call = max(1, chunk_cells // self.plan.n_cells)
        if compile_threads is None:
            compile_threads = default_compile_threads(self.runners[0][0].devices[0].platform, len(self.runners))
        if isinstance(compile_threads, bool) or not isinstance(compile_threads, int) or compile_threads < 1:
            raise InputError(f"compile_threads must be a whole number >= 1, got {compile_threads!r}")
        self.compile_threads = compile_threads

    def check(self, gains: Mapping[str, np.ndarray]) -> int:
        if set(gains) != set(self.names):
            raise InputError(f"give values for exactly the gains {', '.join(self.names) or '(none)'}")
        sizes = {len(v) for v in gains.values()} or {1}
        if len(sizes) != 1:
            raise InputError(f"every gain needs the same number of values, got {sorted(sizes)}")
        n = sizes.pop()
        for pick in (np.argmin, np.argmax):  # the law's ranges, at each gain's extremes
            for k in self.names:
                self.config.replace(**{k: float(gains[k][pick(gains[k])])})
        return n

    def settings_per_batch(self, idx: np.ndarray, n_settings: int) -> int:
        return max(1, min(n_settings, self.chunk_cells // len(idx)))

    def batches(self, idx: np.ndarray, gains: Mapping[str, np.ndarray], n_settings: int):
        """The batches of the group of plan cells idx: (first setting, settings in it, inputs), each at most
        chunk_cells runs (whole settings x idx), the last padded with the last setting."""
        per_call = self.settings_per_batch(idx, n_settings)
        for lo in range(0, n_settings, per_call):
            picks = np.minimum(np.arange(lo, lo + per_call), n_settings - 1)
            batch = {k: np.tile(v[idx], per_call) for k, v in self.plan.inputs.items()}
            batch.update({k: np.repeat(gains[k][picks], len(idx)) for k in self.names})
            yield lo, min(per_call, n_settings - lo), batch

    def __call__(self, gains: Mapping[str, Sequence[float]] | None = None,
                 progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
        import jax

        gains = {k: np.atleast_1d(np.asarray(v, float)) for k, v in (gains or {}).items()}
        n_settings = self.check(gains)
        p = self.plan
        results: dict[str, np.ndarray] = {}
        done = 0
        with jax.enable_x64(self.dtype == "float64"), self.compiling(n_settings) as compiled:
            for (runner, idx), wait in zip(self.runners, compiled):
                wait()
                for lo, n, batch in self.batches(idx, gains, n_settings):
                    for k, v in runner(batch).items():
                        if k not in results:
                            results[k] = np.empty((n_settings, p.n_cells), v.dtype)
                        results[k][lo:lo + n, idx] = v[: n * len(idx)].reshape(n, len(idx))
                    done += n * len(idx)
                    if progress:
                        progress(done // p.n_cells, n_settings)
        return aggregate(p, results)

    @contextlib.contextmanager
    def compiling(self, n_settings: int):
        """With compile_threads > 1, compile every group's batch for n_settings settings in the background
        on that many threads, so that XLA's compiles (outside the GIL) overlap one another, the tracing of
        other groups and the groups already running; yields, per group, a wait() that returns once its
        batch is compiled.  A thread whose JAX settings differ from the caller's (a context of the
        caller's thread) leaves its group to be compiled when it runs, in the caller's thread.  The
        default, 1, compiles each group as it runs: threads measured no faster on the 2-core CPU, and
        have not been measured on a GPU yet (`bench/gpu.sh`'s first-run stage)."""
        if self.compile_threads == 1:
            yield [lambda: None] * len(self.runners)
            return
        from concurrent.futures import ThreadPoolExecutor

        import jax

        from spong_mj.engines.compiled import jax_settings

        caller = jax_settings()

        def compile_group(runner, size):
            with jax.enable_x64(self.dtype == "float64"):
                if jax_settings() == caller:
                    runner.compile(size)

        pool = ThreadPoolExecutor(self.compile_threads)
        try:
            yield [pool.submit(compile_group, runner, self.settings_per_batch(idx, n_settings) * len(idx)).result
                   for runner, idx in self.runners]
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


@dataclasses.dataclass(frozen=True)
class PopulationScores(Record):
    """The scores of a population of P settings (`score_population`): performance, robustness (P,);
    costs {name: (P,)}; criteria {name: {'fraction': (P,), 'level_success': (P, levels)}};
    nonfinite_torque_runs (P,): runs stopped on a NaN or infinite torque of the law; the plan, the
    profile's settings, the torque limit [N m], the ControllerConfig, the mapped gains {name: (P,)}, the
    engine, dtype and seed, and timing {setup_s, wall_s, rollouts, steps_per_s}.  Read as a dict
    (scores['performance']) it still works, with a DeprecationWarning."""

    performance: np.ndarray
    robustness: np.ndarray
    costs: dict[str, np.ndarray]
    criteria: dict[str, dict[str, np.ndarray]]
    nonfinite_torque_runs: np.ndarray
    plan: Plan
    settings: leaderboard.Settings
    torque_limit: float
    config: Any
    gains: dict[str, np.ndarray]
    engine: str
    dtype: str
    seed: int
    timing: dict[str, float]


def score_population(config, gains: Mapping[str, Sequence[float]] | None = None, *, progress=None,
                     **options) -> PopulationScores:
    """The scores of a population: gains[name] (P,) for mapped gains of `config` (a law name or a
    ControllerConfig; its other gains fixed); options: `Scorer`'s (profile 'spong' or 'leaderboard',
    criteria, engine, model, seed, dtype, torque_limit: default the profile's, chunk_cells: cells per
    batch, kernel).  Returns a `PopulationScores`."""
    t0 = time.perf_counter()
    scorer = Scorer(config, tuple(gains or ()), **options)
    t_setup = time.perf_counter() - t0
    scores = scorer(gains, progress)
    wall = time.perf_counter() - t0
    rollouts = len(scores["performance"]) * scorer.plan.n_cells
    return PopulationScores(
        **scores, plan=scorer.plan, settings=scorer.settings, torque_limit=scorer.torque_limit, config=scorer.config,
        gains={k: np.atleast_1d(np.asarray(v, float)) for k, v in (gains or {}).items()},
        engine=scorer.engine, dtype=scorer.dtype, seed=scorer.seed,
        timing={"setup_s": t_setup, "wall_s": wall, "rollouts": rollouts,
                "steps_per_s": rollouts * scorer.steps / max(wall - t_setup, 1e-9)})


evaluate = deprecated_alias(score_population, "spong_mj.studies.scores.scoring.evaluate", "score_population")


def cell_run(p: Plan, i: int, params: Mapping[str, float]):
    """Cell i of a plan as one run's inputs: (plant parameter overrides, `Disturbances`), for
    `spong_mj.simulate(..., plant_set=..., disturbances=...)` (e.g. on MuJoCo C)."""
    from spong_mj.control.disturbances import Disturbances

    v = {k: a[i] for k, a in p.inputs.items()}
    plant = {k: float(v[k]) for k in PLANT_INPUTS if float(v[k]) != float(params[k])}
    pulses = p.disturbance.pulses if v["pulses"] else None
    return plant, Disturbances(damping=(float(v["b1"]), float(v["b2"])), coulomb=(float(v["cf1"]), float(v["cf2"])),
                               motor_inertia=float(v["Ir"]), velocity_noise=float(v["velocity_noise"]),
                               torque_noise=float(v["torque_noise"]), torque_response=float(v["torque_response"]),
                               delay=int(v["delay"]) * p.settings.dt, pulses=pulses, seed=int(v["seed"]))
