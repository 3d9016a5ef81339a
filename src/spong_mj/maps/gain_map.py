"""Gain maps: where the swing-up is captured and balanced, over a grid of gains (and plants, seeds).

`gain_map(controller, kp=[...], kd=[...], ...)` runs batches of closed-loop
rollouts on MJX (or the analytic JAX engine), one jit(vmap(...)) over the cells
of the grid, chunked (memory stays bounded at any grid size: each chunk's cells
are generated from the axes), sharded over all local devices, and returns an
`xarray.Dataset`: coordinates = the axes, data variables = the verdict arrays,
attrs = the metadata.  With a checkpoint folder, finished chunks are kept on
disk and an interrupted map resumes.  `spong_mj.maps.config.SweepConfig` holds and
checks everything that defines a map.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import time
from pathlib import Path
from typing import Callable

import numpy as np

from spong_mj.control.laws import Law
from spong_mj.control.metrics import STATUS_NAMES
from spong_mj.control.supervisor import Capture
from spong_mj.core.caches import use_compile_cache
from spong_mj.core.errors import InputError
from spong_mj.engines.batch import BatchRunner, CellSpec, cell_values
from spong_mj.engines.devices import use_cpu_devices
from spong_mj.maps import distributed
from spong_mj.maps.config import SweepConfig, sweep_config
from spong_mj.maps.files import MAP_ARRAYS, map_dtypes

BYTES_PER_CELL = 30  # the verdict arrays of one cell (bool, 4 floats, 2 ints), float32/int32
ZARR_ABOVE_CELLS = 4096 * 4096  # the command's default output for a larger map is a zarr store
BYTES_PER_AXIS_VALUE = 200  # one value of an axis: a Python float, its copies in the JSON meta, a coordinate
_log = logging.getLogger("spong_mj")


def default_chunk(n_cells: int, platform: str, n_devices: int, kernel: str = "xla") -> int:
    """Cells per batch: 256 per CPU; per GPU 65,536 (XLA), 4M for the fused kernel, which
    needs a few hundred thousand cells to fill a GPU and holds only a few numbers per cell."""
    per_device = 256 if platform not in ("gpu", "cuda", "rocm", "tpu") else (1 << 22 if kernel == "pallas" else 65536)
    return max(1, min(n_cells, per_device * n_devices))


def default_suffix(n_cells: int) -> str:
    """The default file of a map of n_cells: .npz, or .zarr above ZARR_ABOVE_CELLS."""
    return ".zarr" if n_cells > ZARR_ABOVE_CELLS else ".npz"


def map_size(config: SweepConfig) -> tuple[int, int]:
    """(cells, axis values) of a map, counted without building its plant and seed axes."""
    lengths = [len(v) for v in config.gain_axes().values()] + [n for _, _, n in config.vary] + [config.noise_samples]
    return math.prod(lengths), sum(lengths)


def check_axis_length(name: str, n: int) -> None:
    """Refuse up front an axis of n values that cannot fit in memory."""
    from spong_mj.core.files import check_memory

    check_memory(f"--{name} with {n:,} values", n, BYTES_PER_AXIS_VALUE, lambda m: f"use at most {m:,} values")


def check_size(n_cells: int, n_values: int = 0, folder: str | Path | None = None, copies: int = 1, *,
               assembled: bool = True) -> None:
    """Refuse up front a map whose result cannot fit in memory (the verdict arrays, where `assembled`, and
    the axes) or, with a folder, on its disk (`copies` of the verdict arrays: chunks, the file).  A map written
    into a zarr store is never assembled: only its axes and one chunk are in memory."""
    from spong_mj.core.files import check_disk, check_memory

    check_memory(f"the map's axes ({n_values:,} values)", n_values, BYTES_PER_AXIS_VALUE,
                 lambda m: f"use at most {m:,} axis values")
    if assembled:
        check_memory(f"a map of {n_cells:,} cells", n_cells, BYTES_PER_CELL,
                     lambda m: f"use at most {m:,} cells, or write it into a zarr store (an out ending in .zarr)")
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


def existing_map(out: Path, config: SweepConfig, *, force: bool = False):
    """The map in `out` if the same configuration (and physics) made it; None if there is none or
    `force` is given; refused if `out` holds anything else."""
    from spong_mj.maps.config import config_from_meta
    from spong_mj.maps.files import open_map
    from spong_mj.maps.zarr_store import is_zarr, unfinished
    from spong_mj.model.mjcf import load_model

    if force or not out.exists():
        return None
    if is_zarr(out) and unfinished(out):
        return None  # resumed where it stopped (its manifest says whether it is this map)
    try:
        ds = open_map(out)
        same = config_from_meta(ds.attrs).fingerprint() == config.fingerprint()
    except (InputError, KeyError):  # not a map, or one whose law cannot be loaded here
        ds, same = None, False
    if same:
        plant = load_model(config.model, {**dict(config.set), **dict(config.plant_set)})
        same = ds.attrs.get("physics_sha256") == plant.physics_sha256
    if not same:
        what = "the map of another configuration or model" if ds is not None else "no readable gain map"
        raise InputError(f"out {out} exists and holds {what}: choose another out, or give force=True to overwrite it",
                         options=("out", "out", "force"))
    return ds


def gain_map(controller: "str | Law | SweepConfig" = "pfl1", *, checkpoint: str | Path | None = None,
             out: str | Path | None = None, force: bool = False, progress: Callable[[int, int, float | None], None] | None = None,
             log: Callable[[str], None] | None = None, compile_cache: bool = True, **options):
    """The gain map of a law as an xarray.Dataset, computed in memory.

    controller: a law (name, 'module:NAME' or `Law`) with the map's options as keywords (see
    `sweep_config`: kp=numpy.linspace(4, 48, 23), kd=[...], duration=20.0, engine='mjx', ...), or
    a SweepConfig.  checkpoint: a folder for finished chunks (an interrupted map resumes from it;
    removed when the map is complete).  out: also write the map there (.npz or .nc), or compute it into a zarr
    store ('m.zarr': each chunk written where it is computed, nothing assembled in memory, an interrupted map
    resumed from the chunks present; the Dataset returned is read lazily from it); an `out` that holds
    the map of this configuration already is returned as it is (no cells run), one that holds anything
    else is refused unless force=True.
    progress(cells_done, n_cells, steps_per_s): called after every chunk.  log: one-line messages
    (default: the 'spong_mj' logger).  The Dataset: coordinates = the axes (gains in the law's
    order, varied plant parameters as factors of their nominal values, seed), data variables =
    captured, t_capture [s], final_error [rad], peak_torque [N m], peak_energy [J], n_captures,
    status (0 completed, 1 diverged), robust_fraction (plants or seeds vary); attrs = the metadata.
    JAX's x64 mode (float64) and matrix-product precision are set only while the map runs.
    A map that cannot fit in memory, or on the disk of `out` / `checkpoint`, is refused up front.
    On a CPU the map runs on 2 x cores JAX devices, as from the command line, where JAX's backends
    have not started yet (`spong_mj.engines.devices.use_cpu_devices`).  compile_cache: JAX's persistent
    compilation cache on, as the commands have it (`spong_mj.core.caches.use_compile_cache`; a process-wide
    setting; False leaves JAX's setting as it is, off unless something turned it on): a repeated map
    loads its compiled programs.
    Under jax.distributed (`spong_mj.maps.distributed.initialize`) every process computes its share of
    the chunks into the (shared) checkpoint folder and process 0 assembles: it returns the map,
    the other processes None.
    """
    use_cpu_devices()
    use_compile_cache(compile_cache)
    config = controller if isinstance(controller, SweepConfig) else sweep_config(controller, **options)
    if isinstance(controller, SweepConfig) and options:
        raise InputError(f"gain_map: give a SweepConfig or options, not both ({', '.join(options)})")
    from spong_mj.maps.zarr_store import is_zarr

    zarr_out = out is not None and is_zarr(out)
    if out is not None:
        from spong_mj.core.files import check_writable

        out = check_writable(out, (".npz", ".nc", ".zarr"))
        ds = existing_map(out, config, force=force)
        if ds is not None:
            (log or _log.info)(f"{out} holds the map of this configuration already: reused, no cells run")
            return ds
    if zarr_out and checkpoint is not None:
        raise InputError("a zarr out is its own checkpoint: give out='MAP.zarr' or checkpoint, not both",
                         options=("out", "checkpoint"))
    targets = [Path(p) for p in (out, checkpoint) if p is not None]
    check_size(*map_size(config), folder=targets[0].parent if targets else None, copies=len(targets),
               assembled=not zarr_out)
    if zarr_out and force and out.exists() and distributed.process()[0] == 0:
        from spong_mj.maps.zarr_store import remove_store

        remove_store(out)
    import jax

    x64 = jax.enable_x64(True) if config.dtype == "float64" else contextlib.nullcontext()
    # MJX in float32 on GPUs: keep matrix products out of TF32 (MJX vs MuJoCo C pitfall)
    with x64, jax.default_matmul_precision("highest"):
        lead = distributed.process()[0] == 0  # only process 0 logs, reports progress and writes
        ds, store = _run(config, checkpoint, progress if lead else None,
                         (log or _log.info) if lead else (lambda _: None), zarr_out=out if zarr_out else None)
    if ds is None:
        return None
    if out is not None and not zarr_out:
        from spong_mj.maps.files import save_map

        save_map(ds, out)
    store.remove()  # only once the result is safe
    return ds


def _run(config: SweepConfig, checkpoint, progress, log, zarr_out: Path | None = None):
    from spong_mj.maps.files import map_dataset, provenance
    from spong_mj.model.mjcf import load_model, model_name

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
        engine=config.engine, dtype=config.dtype, rule=config.rule(), disturbances=config.disturbances(),
        unroll=config.unroll, kernel=config.kernel,
        controller_params=model.params if (config.plant_set or config.vary) else None,
    )
    nominal_values = {name: getattr(plant_model.params, name) for name in plant_names}
    devices = runner.devices
    chunk = config.chunk or default_chunk(n_cells, devices[0].platform, len(devices), runner.kernel)
    shape = tuple(len(v) for v in axes.values())
    if zarr_out is not None:  # the store's chunks are blocks of the map: a chunk's cells are one block's
        from spong_mj.maps.zarr_store import zarr_chunks

        blocks = zarr_chunks(shape, min(chunk, n_cells))
        chunk = math.prod(blocks)
    batch = runner.pad(min(chunk, n_cells))  # the compiled batch (padded to the devices)
    chunk = chunk if zarr_out is not None else batch
    n_chunks = -(-n_cells // chunk)
    # the devices per process fix each device's batch, whose size can change float32 results in the last
    # bits (XLA vectorizes by it): a store resumes only with the same layout
    manifest = {"fingerprint": config.fingerprint(), "physics_sha256": plant_model.physics_sha256, "n_cells": n_cells,
                "chunk": chunk, "devices_per_process": len(devices)}
    index, n_processes = distributed.process()
    distributed.agree(config.fingerprint())
    if n_processes > 1 and checkpoint is None and zarr_out is None:
        raise InputError("a map over several processes needs a checkpoint folder on a shared file system"
                         " (the command line uses OUT.partial)")
    if zarr_out is not None:
        from spong_mj.maps.zarr_store import ZarrStore

        if index > 0:
            distributed.barrier("spong_mj: store created")
        store = ZarrStore(zarr_out, manifest, axes, map_dtypes(config.dtype), blocks, log,
                          create=index == 0)
        if index == 0:
            distributed.barrier("spong_mj: store created")
        distributed.barrier("spong_mj: store opened")
    elif checkpoint is not None:
        from spong_mj.maps.checkpoint import ChunkStore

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
    missing = len(resumed) < n_chunks
    if missing:
        runner.prepare(batch)  # the engine's data where the batch will be traced, before its compile is counted
    t_setup = time.perf_counter() - t_start  # model, JAX devices, engine data
    t_compile = time.perf_counter()
    with _cache_events() as cache:
        compiled = runner.compile(batch) if missing else None
    t_compile = time.perf_counter() - t_compile
    if compiled is not None:
        log(f"compiled a batch of {batch} cells in {t_compile:.1f} s on {len(devices)} {devices[0].platform} device(s)")
    steps = runner.steps_per_cell
    t_run = 0.0
    done_cells = sum(min(chunk, n_cells - i * chunk) for i in resumed)
    if progress:
        progress(done_cells, n_cells, None)
    try:
        for i in range(n_chunks):
            if i not in mine:
                continue
            lo, hi = i * chunk, min(n_cells, (i + 1) * chunk)
            values = cell_values(axes, lo, hi, batch, seed=cells.seed, scale=nominal_values)
            t0 = time.perf_counter()
            result = runner(values, compiled)
            t_run += time.perf_counter() - t0
            store.save(i, {k: v[: hi - lo] for k, v in result.items()}, lo, hi)
            done_cells += hi - lo
            if progress:
                progress(done_cells, n_cells, (hi - lo) * steps / max(time.perf_counter() - t0, 1e-9))
    finally:
        if zarr_out is not None:
            store.flush()  # this process's chunks on disk (also when interrupted) before the others are told so
    distributed.barrier("spong_mj: chunks done")
    if index > 0:
        return None, _NoStore()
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
        "status_codes": {str(k): v for k, v in STATUS_NAMES.items()},
        "n_cells": n_cells, "steps_per_cell": steps, "chunk": chunk, "n_chunks": n_chunks,
        "plant_axes_are_factors": bool(plant_names),
        "timing": {"setup_s": t_setup, "compile_s": t_compile if compiled is not None else 0.0, "run_s": t_run,
                   "cells_run": ran, "resumed_chunks": len(resumed), "processes": n_processes,
                   "compile_cache": cache, "program": runner.program if compiled is not None else None,
                   "steps_per_s": ran * steps / t_run if t_run > 0 else None},
        **provenance(),
    }
    if zarr_out is not None:
        meta["timing"]["wall_s"] = time.perf_counter() - t_start  # up to writing the metadata
        store.finish(meta, len(gain_names) if (plant_names or cells.seed) else None)
        from spong_mj.maps.files import open_map

        return open_map(zarr_out), _NoStore()
    flat = store.assemble(n_chunks)
    arrays = {k: flat[k].reshape(shape) for k in MAP_ARRAYS}
    if plant_names or cells.seed:
        n_gain = len(gain_names)
        arrays["robust_fraction"] = arrays["captured"].reshape(arrays["captured"].shape[:n_gain] + (-1,)).mean(-1)
    meta["timing"]["wall_s"] = time.perf_counter() - t_start  # up to writing the file
    return map_dataset({k: np.asarray(v) for k, v in axes.items()}, arrays, meta), store
