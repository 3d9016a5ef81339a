"""Gain maps: where the swing-up is captured and balanced, over a grid of gains (and plants, seeds).

`gain_map(controller, kp=[...], kd=[...], ...)` runs batches of closed-loop
rollouts on MJX (or the analytic JAX engine), one jit(vmap(...)) over the cells
of the grid, chunked (memory stays bounded at any grid size: each chunk's cells
are generated from the axes), sharded over all local devices, and returns an
`xarray.Dataset`: coordinates = the axes, data variables = the verdict arrays,
attrs = the metadata.  With a checkpoint folder, finished chunks are kept on
disk and an interrupted map resumes.  `SweepConfig` holds and checks everything
that defines a map.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import logging
import math
import time
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from spong_mj import distributed
from spong_mj.batch import KERNELS, BatchRunner, CellSpec, cell_values
from spong_mj.controllers import FEEDBACK, Capture, ControllerConfig
from spong_mj.errors import InputError
from spong_mj.laws import Law, builtin_numbers, describe_parameters, law_spec, resolve_law
from spong_mj.metrics import COMPLETED, DIVERGED, SuccessRule
from spong_mj.params import PARAM_DOCS, PLANT_AXES
from spong_mj.results import MAP_ARRAYS
from spong_mj.rollout import steps_for

ENGINES = ("mjx", "analytic")
DTYPES = ("float32", "float64")

BYTES_PER_CELL = 30  # the verdict arrays of one cell (bool, 4 floats, 2 ints), float32/int32
BYTES_PER_AXIS_VALUE = 200  # one value of an axis: a Python float, its copies in the JSON meta, a coordinate
DEFAULT_X0 = (-math.pi / 2 + 0.1, 0.0, 0.0, 0.0)  # paper coordinates: 0.1 rad from the hanging rest
_log = logging.getLogger("spong_mj")


@dataclasses.dataclass(frozen=True, kw_only=True)
class SweepConfig:
    """Everything that defines a gain map (build it with `sweep_config(...)`, which takes keywords).

    controller: a built-in law name, an import path 'module:NAME' or a `Law`.  gains: the mapped
    axes as (name, values) pairs (the law's gains, in its order; a gain not given is an axis of one
    value, its default).  rho: an axis of capture levels of a 'lyapunov' capture region.  options:
    the law's static options.  vary: plant parameters as (name, pct, n): n plants with the parameter
    scaled by 1 + linspace(-pct, pct, n) / 100.  set: model parameters (plant and controller);
    plant_set: the simulated plant's only (the controller keeps the nominal model).
    """

    controller: Any = "pfl1"
    gains: tuple[tuple[str, tuple[float, ...]], ...] = ()
    rho: tuple[float, ...] | None = None
    options: tuple[tuple[str, str], ...] = ()
    capture: str = "30"
    release: float = math.inf
    torque_limit: float = math.inf
    feedback: str = "continuous"
    duration: float = 20.0
    dt: float = 1e-3
    x0: tuple[float, float, float, float] = DEFAULT_X0
    window: float = 2.0
    tol: float = 0.05
    hold_tol: float = math.pi / 2
    engine: str = "mjx"
    kernel: str = "auto"
    dtype: str = "float32"
    chunk: int | None = None
    unroll: int = 1
    model: str | None = None
    set: tuple[tuple[str, float], ...] = ()
    plant_set: tuple[tuple[str, float], ...] = ()
    vary: tuple[tuple[str, float, int], ...] = ()
    obs_noise: float = 0.0
    delay: int = 0
    noise_samples: int = 1

    def __post_init__(self) -> None:
        law = resolve_law(self.controller)
        object.__setattr__(self, "_law", law)
        if law.balance_only:
            raise InputError(f"--controller {law_spec(law, self.controller)!r}: allowed {', '.join(SWEEP_LAWS)}"
                             " or MODULE:NAME (a law with gains)")
        _choice("engine", self.engine, ENGINES)
        _choice("dtype", self.dtype, DTYPES)
        _choice("kernel", self.kernel, KERNELS)
        _choice("feedback", self.feedback, FEEDBACK)
        for name, values in self.gains:
            if name not in law.number_names():
                raise InputError(f"--{name} is not a gain of {law.name} ({describe_parameters(law)})")
        for name in ("duration", "dt"):
            _positive(name, getattr(self, name))
        for name in ("release", "torque_limit"):  # inf: none
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v) or not v > 0:
                raise InputError(f"--{name.replace('_', '-')} must be > 0, got {v!r}")
        if not (isinstance(self.obs_noise, (int, float)) and math.isfinite(self.obs_noise) and self.obs_noise >= 0):
            raise InputError(f"--obs-noise must be a finite number >= 0, got {self.obs_noise!r}")
        for name in ("delay", "unroll", "noise_samples", "chunk"):
            v = getattr(self, name)
            if v is None and name == "chunk":
                continue
            if isinstance(v, bool) or not isinstance(v, int) or v < (0 if name == "delay" else 1):
                raise InputError(f"--{name.replace('_', '-')} must be a whole number {'>= 0' if name == 'delay' else '> 0'},"
                                 f" got {v!r}")
        if self.rho is not None and Capture.parse(self.capture).kind != "lyapunov":
            raise InputError("--rho maps the level of a lyapunov capture region; --capture is a box")
        if self.noise_samples > 1 and self.obs_noise == 0:
            raise InputError("--noise-samples > 1 needs --obs-noise > 0")
        names = [v[0] for v in self.vary] + [s[0] for s in self.plant_set]
        if len(set(names)) != len(names):
            raise InputError("a plant parameter is given twice in --vary / --plant-set")
        for name, pct, n in self.vary:
            if name not in PLANT_AXES:
                raise InputError(f"--vary {name}: allowed {', '.join(PLANT_AXES)}")
            if not (math.isfinite(pct) and 0 <= pct < 100) or not isinstance(n, int) or n < 1:
                raise InputError(f"--vary {name}=±{pct:g}:{n}: PCT must lie in [0, 100) and N >= 1")
        for key in ("set", "plant_set"):
            for name, _ in getattr(self, key):
                if name not in PARAM_DOCS:
                    raise InputError(f"unknown parameter {name!r} in --{key.replace('_', '-')};"
                                     f" allowed: {', '.join(PARAM_DOCS)}")
        # check every gain value once, by building the controller at the axes' extremes
        for pick in (min, max):
            self.controller_config({n: pick(v) for n, v in self.gain_axes().items()})
        self.rule()
        n_steps = steps_for(self.duration, self.dt)
        if self.window > self.duration:
            raise InputError(f"--window {self.window:g} s is longer than the run (--duration {self.duration:g} s):"
                             " no cell could be captured")
        if self.delay >= n_steps:
            raise InputError(f"--delay {self.delay} steps ({self.delay * self.dt:g} s) must be shorter than the run"
                             f" (--duration {self.duration:g} s = {n_steps} steps)")

    @property
    def law(self) -> Law:
        return self._law

    def gain_axes(self) -> dict[str, tuple[float, ...]]:
        """The law's gains (each an axis, default: its documented value), mapped settings, and rho if given."""
        given = dict(self.gains)
        axes = {g.name: given.get(g.name, (g.default,)) for g in self.law.gains}
        axes.update({name: given[name] for name in self.law.number_names() if name in given and name not in axes})
        if self.rho is not None:
            axes["rho"] = self.rho
        return axes

    def plant_axes(self) -> dict[str, tuple[float, ...]]:
        return {name: tuple(float(v) for v in 1.0 + np.linspace(-pct, pct, n) / 100.0) for name, pct, n in self.vary}

    def axes(self) -> dict[str, tuple[float, ...]]:
        """All axes of the result, in order: gains, varied plant parameters (as factors), noise seed."""
        axes = {**self.gain_axes(), **self.plant_axes()}
        if self.noise_samples > 1:
            axes["seed"] = tuple(float(i) for i in range(self.noise_samples))
        return axes

    def controller_config(self, gains: Mapping[str, float] | None = None) -> ControllerConfig:
        gains = dict(gains or {})
        level = gains.pop("rho", None)
        capture = dataclasses.replace(Capture.parse(self.capture), release=self.release)
        if level is not None:
            capture = dataclasses.replace(capture, level=level)
        return ControllerConfig(self.law, **gains, **dict(self.options), capture=capture,
                                torque_limit=self.torque_limit, feedback=self.feedback)

    def describe(self) -> str:
        """The controller with its axes in place of the mapped gains."""
        base = self.controller_config().describe()
        head, _, rest = base.partition("; ")
        name = head.split(":")[0]
        axes = " x ".join(f"{k} {v[0]:g}..{v[-1]:g} ({len(v)})" if len(v) > 1 else f"{k} = {v[0]:g}"
                          for k, v in self.axes().items())
        if self.rho is not None:  # the capture level is an axis: the region's fixed level does not apply
            rest = rest.replace(f"x~'Sx~ < {Capture.parse(self.capture).level:g}", "x~'Sx~ < rho")
        return f"{name} over {axes}; {rest}"

    def rule(self) -> SuccessRule:
        return SuccessRule(window=self.window, tol=self.tol, hold_tol=self.hold_tol)

    def as_dict(self) -> dict:
        """JSON-ready: the keyword arguments of `sweep_config` (gains and options flattened)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in ("gains", "options")}
        d["controller"] = law_spec(self.law, self.controller)
        d.update({name: list(values) for name, values in self.gains})
        d.update(dict(self.options))
        return json.loads(json.dumps(d, default=str))

    def fingerprint(self) -> str:
        """Hash of everything that changes the result (not the chunk size or unroll)."""
        d = self.as_dict()
        d.pop("chunk")
        d.pop("unroll")
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()


SWEEP_LAWS = ("pfl1", "pfl2", "energy")
FIELD_NAMES = tuple(f.name for f in dataclasses.fields(SweepConfig) if f.name not in ("gains", "options"))


def _choice(name: str, value, allowed) -> None:
    if value not in allowed:
        raise InputError(f"--{name} {value!r}: allowed {', '.join(allowed)}")


def _positive(name: str, value) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise InputError(f"--{name} must be > 0, got {value!r}")


def axis_values(value, name: str) -> tuple[float, ...]:
    """An axis from a number or a sequence / array of numbers (finite)."""
    if isinstance(value, str):
        raise InputError(f"{name}: give a number or a sequence of numbers, not the string {value!r}"
                         " (LO:HI:N is command-line syntax; use numpy.linspace)")
    values = np.atleast_1d(np.asarray(value, dtype=object))
    if values.ndim != 1 or values.size == 0:
        raise InputError(f"{name}: expected a number or a non-empty 1-D sequence, got {value!r}")
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
            raise InputError(f"{name}: {v!r} is not a finite number")
        out.append(float(v))
    return tuple(out)


def _pairs(value, name: str) -> tuple[tuple[str, float], ...]:
    items = value.items() if isinstance(value, Mapping) else value
    try:
        return tuple((str(k), float(v)) for k, v in items)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a mapping NAME -> number, got {value!r}") from None


def _variations(value) -> tuple[tuple[str, float, int], ...]:
    items = [(k, *v) for k, v in value.items()] if isinstance(value, Mapping) else list(value)
    try:
        return tuple((str(name), float(pct), int(n)) for name, pct, n in items)
    except (TypeError, ValueError):
        raise InputError(f"vary: expected (NAME, PCT, N) triples or NAME -> (PCT, N), got {value!r}") from None


def sweep_config(controller: "str | Law" = "pfl1", **options) -> SweepConfig:
    """A checked SweepConfig from keywords: the long options of `python -m spong_mj.sweep` with '_'
    for '-' (duration, dt, x0, capture, torque_limit, engine, dtype, ...), the law's gains and
    settings as axes (a number or a sequence), its options (reference='sat'), rho (capture levels),
    set / plant_set (NAME -> value), vary (NAME -> (PCT, N)).  None means the default."""
    law = resolve_law(controller)
    options = {k: v for k, v in options.items() if v is not None}
    numbers, opts, kw = {}, {}, {"controller": controller}
    option_names = {o.name for o in law.options}
    for key, v in options.items():
        if key in law.number_names():
            numbers[key] = axis_values(v, key)
        elif key in option_names:
            opts[key] = v
        elif key == "rho":
            kw["rho"] = axis_values(v, "rho")
        elif key == "x0":
            kw["x0"] = axis_values(v, "x0")
            if len(kw["x0"]) != 4:
                raise InputError(f"x0 must be 4 finite numbers (q1, q2, dq1, dq2), got {list(kw['x0'])}")
        elif key in ("set", "plant_set"):
            kw[key] = _pairs(v, key)
        elif key == "vary":
            kw[key] = _variations(v)
        elif key in FIELD_NAMES and key != "controller":
            kw[key] = v
        elif key in builtin_numbers() or key in ("reference",):
            raise InputError(f"--{key} is not a gain of {law.name} ({describe_parameters(law)})")
        else:
            raise InputError(f"unknown option {key!r}; allowed: {', '.join(FIELD_NAMES)} and the law's gains")
    law_order = {name: i for i, name in enumerate(law.number_names())}
    kw["gains"] = tuple(sorted(numbers.items(), key=lambda item: law_order[item[0]]))
    law_options = [o.name for o in law.options]
    kw["options"] = tuple(sorted(opts.items(), key=lambda item: law_options.index(item[0])))
    return SweepConfig(**kw)


def config_from_meta(meta: dict) -> SweepConfig:
    """The SweepConfig that produced a map, from its meta['config'] (SweepConfig.as_dict()).

    Maps written before the law protocol list every built-in law's gains and 'reference'
    (None where unused): what the law does not have is dropped."""
    d = {k: v for k, v in meta["config"].items() if v is not None}
    law = resolve_law(d.get("controller", "pfl1"))
    own = set(law.number_names()) | {o.name for o in law.options}
    legacy = (set(builtin_numbers()) | {"reference"}) - own
    return sweep_config(**{k: v for k, v in d.items() if k not in legacy})


PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    # sized for a 2-core CPU in a few minutes (the main job: Sigma1 around the paper's (16, 8), (20, 8))
    "default": {
        "pfl1": {"kp": np.linspace(4, 48, 23), "kd": np.linspace(1, 15, 29)},  # 667 cells x 20 s
        "pfl2": {"kp": np.linspace(40, 140, 11), "alpha": np.linspace(0.3, 0.8, 11), "duration": 60.0},
        "energy": {"k1": np.linspace(0.5, 8, 16), "k3": np.linspace(5, 50, 19)},  # 304 cells x 20 s
    },
    # sized for a GPU
    "large": {
        "pfl1": {"kp": np.linspace(4, 48, 256), "kd": np.linspace(1, 15, 256)},  # 65,536 cells x 20 s = 1.3e9 steps
        "pfl2": {"kp": np.linspace(20, 200, 64), "kd": np.linspace(1, 16, 16), "alpha": np.linspace(0.2, 1.0, 17),
                 "duration": 60.0},
        "energy": {"k1": np.linspace(0.25, 10, 128), "k3": np.linspace(1, 60, 128)},
    },
}


def default_chunk(n_cells: int, platform: str, n_devices: int, kernel: str = "xla") -> int:
    """Cells per batch: 256 per CPU; per GPU 65,536 (MJX), 4M for the fused kernel, which
    needs a few hundred thousand cells to fill a GPU and holds only a few numbers per cell."""
    per_device = 256 if platform not in ("gpu", "cuda", "rocm", "tpu") else (1 << 22 if kernel == "pallas" else 65536)
    return max(1, min(n_cells, per_device * n_devices))


def map_size(config: SweepConfig) -> tuple[int, int]:
    """(cells, axis values) of a map, counted without building its plant and seed axes."""
    lengths = [len(v) for v in config.gain_axes().values()] + [n for _, _, n in config.vary] + [config.noise_samples]
    return math.prod(lengths), sum(lengths)


def check_axis_length(name: str, n: int) -> None:
    """Refuse up front an axis of n values that cannot fit in memory."""
    from spong_mj.results import check_memory

    check_memory(f"--{name} with {n:,} values", n, BYTES_PER_AXIS_VALUE, lambda m: f"use at most {m:,} values")


def check_size(n_cells: int, n_values: int = 0, folder: str | Path | None = None, copies: int = 1) -> None:
    """Refuse up front a map whose result cannot fit in memory (the verdict arrays, assembled, and
    the axes) or, with a folder, on its disk (`copies` of the verdict arrays: chunks, the file)."""
    from spong_mj.results import check_disk, check_memory

    check_memory(f"the map's axes ({n_values:,} values)", n_values, BYTES_PER_AXIS_VALUE,
                 lambda m: f"use at most {m:,} axis values")
    check_memory(f"a map of {n_cells:,} cells", n_cells, BYTES_PER_CELL, lambda m: f"use at most {m:,} cells")
    if folder is not None:
        check_disk(f"a map of {n_cells:,} cells", copies * n_cells * BYTES_PER_CELL, folder)


@contextlib.contextmanager
def _cache_events():
    """Count JAX's persistent compilation cache hits and misses inside the block: {'hits': n, 'misses': m}."""
    import jax

    counts = {"hits": 0, "misses": 0}
    names = {"/jax/compilation_cache/cache_hits": "hits", "/jax/compilation_cache/cache_misses": "misses"}

    def listener(event: str, **_) -> None:
        if event in names:
            counts[names[event]] += 1

    jax.monitoring.register_event_listener(listener)
    try:
        yield counts
    finally:
        jax.monitoring.unregister_event_listener(listener)


class _NoStore:
    """What a process other than process 0 keeps at the end: nothing (process 0 assembles)."""

    def remove(self) -> None:
        pass


class _MemoryStore:
    """Finished chunks kept in memory (a map without a checkpoint folder)."""

    def __init__(self, arrays: tuple[str, ...]):
        self.arrays, self.parts, self.done = arrays, {}, set()

    def save(self, i: int, result: dict, lo: int, hi: int) -> None:
        self.parts[i] = result
        self.done.add(i)

    def assemble(self, n_chunks: int) -> dict:
        return {k: np.concatenate([self.parts[i][k] for i in range(n_chunks)]) for k in self.arrays}

    def remove(self) -> None:
        self.parts.clear()


def gain_map(controller: "str | Law | SweepConfig" = "pfl1", *, checkpoint: str | Path | None = None,
             out: str | Path | None = None, progress: Callable[[int, int, float | None], None] | None = None,
             log: Callable[[str], None] | None = None, **options):
    """The gain map of a law as an xarray.Dataset, computed in memory.

    controller: a law (name, 'module:NAME' or `Law`) with the map's options as keywords (see
    `sweep_config`: kp=numpy.linspace(4, 48, 23), kd=[...], duration=20.0, engine='mjx', ...), or
    a SweepConfig.  checkpoint: a folder for finished chunks (an interrupted map resumes from it;
    removed when the map is complete).  out: also write the map there (.npz or .nc).
    progress(cells_done, n_cells, steps_per_s): called after every chunk.  log: one-line messages
    (default: the 'spong_mj' logger).  The Dataset: coordinates = the axes (gains in the law's
    order, varied plant parameters as factors of their nominal values, seed), data variables =
    captured, t_capture [s], final_error [rad], peak_torque [N m], peak_energy [J], n_captures,
    status (0 completed, 1 diverged), robust_fraction (plants or seeds vary); attrs = the metadata.
    JAX's x64 mode (float64) and matrix-product precision are set only while the map runs.
    A map that cannot fit in memory, or on the disk of `out` / `checkpoint`, is refused up front.
    Under jax.distributed (`spong_mj.distributed.initialize`) every process computes its share of
    the chunks into the (shared) checkpoint folder and process 0 assembles: it returns the map,
    the other processes None.
    """
    config = controller if isinstance(controller, SweepConfig) else sweep_config(controller, **options)
    if isinstance(controller, SweepConfig) and options:
        raise InputError(f"gain_map: give a SweepConfig or options, not both ({', '.join(options)})")
    if out is not None:
        from spong_mj.results import check_writable

        out = check_writable(out, (".npz", ".nc"))
    targets = [Path(p) for p in (out, checkpoint) if p is not None]
    check_size(*map_size(config), folder=targets[0].parent if targets else None, copies=len(targets))
    import jax

    x64 = jax.enable_x64(True) if config.dtype == "float64" else contextlib.nullcontext()
    # MJX in float32 on GPUs: keep matrix products out of TF32 (MJX vs MuJoCo C pitfall)
    with x64, jax.default_matmul_precision("highest"):
        lead = distributed.process()[0] == 0  # only process 0 logs, reports progress and writes
        ds, store = _run(config, checkpoint, progress if lead else None,
                         (log or _log.info) if lead else (lambda _: None))
    if ds is None:
        return None
    if out is not None:
        from spong_mj.results import save_map

        save_map(out, ds)
    store.remove()  # only once the result is safe
    return ds


def _run(config: SweepConfig, checkpoint, progress, log):
    from spong_mj.model import load_model, model_name
    from spong_mj.results import map_dataset, provenance

    t_start = time.perf_counter()
    model = load_model(config.model, dict(config.set))
    plant_model = load_model(config.model, {**dict(config.set), **dict(config.plant_set)}) if config.plant_set else model
    axes = config.axes()
    n_cells = math.prod(len(v) for v in axes.values())
    gain_names = tuple(config.gain_axes())
    plant_names = tuple(config.plant_axes())
    cells = CellSpec(gains=gain_names, plant=plant_names, seed=config.obs_noise > 0)
    runner = BatchRunner(
        plant_model, config.controller_config(), cells, duration=config.duration, dt=config.dt, x0=config.x0,
        engine=config.engine, dtype=config.dtype, rule=config.rule(), noise_sigma=config.obs_noise,
        delay=config.delay, unroll=config.unroll, kernel=config.kernel,
        controller_params=model.params if (config.plant_set or config.vary) else None,
    )
    nominal_values = {name: getattr(plant_model.params, name) for name in plant_names}
    devices = runner.devices
    chunk = config.chunk or default_chunk(n_cells, devices[0].platform, len(devices), runner.kernel)
    chunk = runner.pad(min(chunk, n_cells))
    n_chunks = -(-n_cells // chunk)
    manifest = {"fingerprint": config.fingerprint(), "physics_sha256": plant_model.physics_sha256, "n_cells": n_cells,
                "chunk": chunk}
    index, n_processes = distributed.process()
    distributed.agree(config.fingerprint())
    if n_processes > 1 and checkpoint is None:
        raise InputError("a map over several processes needs a checkpoint folder on a shared file system"
                         " (the command line uses OUT.partial)")
    if checkpoint is not None:
        from spong_mj.checkpoint import ChunkStore

        if index > 0:
            distributed.barrier("spong_mj: store created")
        store = ChunkStore(checkpoint, manifest, MAP_ARRAYS, log)
        if index == 0:
            distributed.barrier("spong_mj: store created")
        distributed.barrier("spong_mj: store opened")  # every process has listed the finished chunks
    else:
        store = _MemoryStore(MAP_ARRAYS)
    resumed = set(store.done)
    mine = set(distributed.share([i for i in range(n_chunks) if i not in resumed]))
    t_setup = time.perf_counter() - t_start  # model, JAX devices, engine data
    t_compile = time.perf_counter()
    with _cache_events() as cache:
        compiled = runner.compile(chunk) if len(resumed) < n_chunks else None
    t_compile = time.perf_counter() - t_compile
    if compiled is not None:
        log(f"compiled a batch of {chunk} cells in {t_compile:.1f} s on {len(devices)} {devices[0].platform} device(s)")
    steps = runner.steps_per_cell
    t_run = 0.0
    done_cells = sum(min(chunk, n_cells - i * chunk) for i in resumed)
    if progress:
        progress(done_cells, n_cells, None)
    for i in range(n_chunks):
        if i not in mine:
            continue
        lo, hi = i * chunk, min(n_cells, (i + 1) * chunk)
        batch = cell_values(axes, lo, hi, chunk, seed=cells.seed, scale=nominal_values)
        t0 = time.perf_counter()
        result = runner(batch, compiled)
        t_run += time.perf_counter() - t0
        store.save(i, {k: v[: hi - lo] for k, v in result.items()}, lo, hi)
        done_cells += hi - lo
        if progress:
            progress(done_cells, n_cells, (hi - lo) * steps / max(time.perf_counter() - t0, 1e-9))
    distributed.barrier("spong_mj: chunks done")
    if index > 0:
        return None, _NoStore()
    flat = store.assemble(n_chunks)
    shape = tuple(len(v) for v in axes.values())
    arrays = {k: flat[k].reshape(shape) for k in MAP_ARRAYS}
    if plant_names or cells.seed:
        n_gain = len(gain_names)
        arrays["robust_fraction"] = arrays["captured"].reshape(arrays["captured"].shape[:n_gain] + (-1,)).mean(-1)
    ran = sum(min(chunk, n_cells - i * chunk) for i in mine)
    meta = {
        "kind": "spong_mj gain map",
        "config": config.as_dict(),
        "controller": config.controller_config().as_dict(),
        "description": config.describe(),
        "success_rule": dataclasses.asdict(config.rule()),
        "success_rule_text": config.rule().describe(),
        "capture_rule": Capture.parse(config.capture).describe() if config.rho is None
        else Capture.parse(config.capture).describe().replace(
            f"x~'Sx~ < {Capture.parse(config.capture).level:g}", "x~'Sx~ < rho (an axis)"),
        "params": model.params.as_dict(),
        "plant_params": plant_model.params.as_dict(),
        "model": model_name(plant_model.source), "model_sha256": plant_model.sha256,
        "physics_sha256": plant_model.physics_sha256,
        "integrator": "RK4", "feedback": config.feedback, "engine": config.engine, "kernel": runner.kernel,
        "dtype": config.dtype,
        "status_codes": {str(COMPLETED): "completed", str(DIVERGED): "diverged"},
        "n_cells": n_cells, "steps_per_cell": steps, "chunk": chunk, "n_chunks": n_chunks,
        "plant_axes_are_factors": bool(plant_names),
        "timing": {"setup_s": t_setup, "compile_s": t_compile if compiled is not None else 0.0, "run_s": t_run,
                   "cells_run": ran, "resumed_chunks": len(resumed), "processes": n_processes,
                   "compile_cache": cache,
                   "steps_per_s": ran * steps / t_run if t_run > 0 else None},
        **provenance(),
    }
    meta["timing"]["wall_s"] = time.perf_counter() - t_start  # up to writing the file
    return map_dataset({k: np.asarray(v) for k, v in axes.items()}, arrays, meta), store
