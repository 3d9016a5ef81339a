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
from spong_mj.control.supervisor import CAPTURE_OPTION, RELEASE_OPTION, TORQUE_LIMIT_OPTION, Capture
from spong_mj.core.deprecation import deprecated_alias
from spong_mj.core.errors import InputError
from spong_mj.core.options import Option, declare
from spong_mj.core.records import Record
from spong_mj.engines.simulation import check_law_for
from spong_mj.studies._keywords import DTYPE, ENGINE
from spong_mj.studies.scores.plan import (  # noqa: F401 (re-exported: the plan's names as scoring's)
    CRITERIA,
    CRITERION_RUNS,
    DISTURB_INPUTS,
    MODEL_PARAMETERS,
    N_LEVELS,
    PERFORMANCE,
    PLANT_INPUTS,
    PROFILES,
    REPETITIONS,
    Plan,
    aggregate,
    cell_run,
    check_criteria,
    model_cell,
    model_levels,
    plan,
)


def default_compile_threads(platform: str, n_groups: int) -> int:
    """Threads that compile a Scorer's groups by default: one per group on a GPU (the first run of the
    Sigma1 128 x 128 robustness map on one H100: 28.1-28.6 s -> 18.7-19.3 s, the same map), one on a
    CPU (no faster there: its cores both compile and step)."""
    return n_groups if platform == "gpu" else 1


def card_supervisor(profile: str, own: Capture, capture: "str | Capture | None" = None,
                    release: float | None = None, *, switch: bool = True) -> Capture:
    """The supervisor a card runs (a config with no switch to the LQR: its own capture, unused).  Its capture: `capture` (RHO, 'lyapunov:RHO', 'box:ANGLE,RATE' or a Capture),
    else the config's own where it is not the default Capture(), else the profile's level
    (`leaderboard.SUPERVISORS`: 15 on the leaderboard profile, 30 on spong's).  Its release: `release`, else
    the given capture's or config's where finite, else the profile's rule: at the capture level on the
    leaderboard profile (the LQR whenever x~'Sx~ < level, as DFKI's PFL + LQR controllers switch), never on
    spong's (latched)."""
    import math

    if not switch:
        return own
    level, latched = leaderboard.SUPERVISORS[profile]
    if capture is not None:
        chosen = Capture.parse(capture) if isinstance(capture, str) else capture
        if not isinstance(chosen, Capture):
            raise InputError(f"capture must be RHO, 'lyapunov:RHO', 'box:ANGLE,RATE' or a Capture, got {capture!r}",
                             options=("capture",))
    else:
        chosen = own if own != Capture() else Capture(level=level)
    if release is None and math.isinf(chosen.release) and not latched and chosen.kind == "lyapunov":
        release = chosen.level
    return chosen if release is None else dataclasses.replace(chosen, release=release)


def supervisor_keywords(options) -> dict[str, Any]:
    """Scorer's capture= and release= from a map's or a tuning run's options (a dataclass with `capture` text and
    `release`): None where they are at their declared defaults, so that the profile's supervisor runs."""
    import math

    from spong_mj.core.options import declared

    default = next(d for name, _, d in declared(type(options)) if name == "capture")
    return {"capture": None if options.capture == default else options.capture,
            "release": None if math.isinf(options.release) else options.release}


def supervisor_record(capture: Capture) -> dict[str, Any]:
    """A card's record of its supervisor: the capture's kind, level (or box), release (None: never) and text."""
    import math

    region = {"level": capture.level} if capture.kind == "lyapunov" else {"angle": capture.angle, "rate": capture.rate}
    return {"kind": capture.kind, **region, "release": None if math.isinf(capture.release) else capture.release,
            "describe": capture.describe()}


def check_swing_up(law) -> None:
    """Refuse a law that only balances: the leaderboard starts hanging down and scores a swing-up."""
    if law.balance_only:
        raise InputError(f"{law.name} only balances near upright (no swing-up from the leaderboard's hanging"
                         " start): score a swing-up law (pfl1, pfl2, energy or MODULE:NAME)", options=("controller",))


@declare(profile=Option("settings profile of the scores: 'spong', the leaderboard's constants scaled to Spong's plant;"
                        " 'leaderboard': as published", kind="choice", choices=tuple(sorted(leaderboard.PROFILES))),
         criteria=Option("the robustness score's criteria, comma-separated", kind="names", choices=CRITERIA,
                         noun="criterion", optional=True, metavar="A,B", default_text="all: " + ",".join(CRITERIA)),
         engine=ENGINE, dtype=DTYPE,
         seed=Option("seed of the noise and perturbation draws", kind="whole", minimum=0, maximum=2**32 - 1),
         torque_limit=dataclasses.replace(TORQUE_LIMIT_OPTION, optional=True,
                                          default_text="the profile's, 6 N m scaled: 62.6 N m on Spong's arm"),
         capture=dataclasses.replace(CAPTURE_OPTION, optional=True, default_text="the profile's: leaderboard 15,"
                                     " spong 30"),
         release=dataclasses.replace(RELEASE_OPTION, optional=True, default_text="the profile's: leaderboard the"
                                     " capture level (the LQR whenever x~'Sx~ < it), spong never"))
class Scorer:
    """The leaderboard scores of settings of one law: `scorer(gains)` with gains[name] (P,) for the
    gains in `names` (the config's other gains fixed) -> `aggregate`'s dict.  Each group of cells
    with the same disturbances (`Plan.groups`: the delay's history, say, only where the delay is
    the criterion) is one compiled batch; settings go `per_call` at a time through every group.
    compile_threads: how many groups `compiling` compiles at once (1: each as it runs; None:
    `default_compile_threads`).  capture, release: the supervisor (`card_supervisor`: the profile's by default)."""

    def __init__(self, config, names: Sequence[str] = (), *, profile: str = "spong",
                 criteria: Sequence[str] | None = None, engine: str = "analytic", model=None, seed: int = 0,
                 dtype: str = "float32", torque_limit: float | None = None, chunk_cells: int | None = None,
                 kernel: str = "auto", compile_threads: int | None = None, capture: "str | Capture | None" = None,
                 release: float | None = None):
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
        supervisor = card_supervisor(profile, base.capture, capture, release, switch=base.switch)
        self.config = base.replace(feedback="zoh", torque_limit=self.torque_limit, capture=supervisor)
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
