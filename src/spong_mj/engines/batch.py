"""Batches of closed-loop rollouts: one jit(vmap(rollout)) over cells, sharded over all local devices.

A cell is one rollout; what varies from cell to cell (`mapped`) is any of the
controller's numbers (kp, kd, alpha, k1, k2, k3, rho = the capture level), the
initial state x0, the simulated plant's parameters (the controller keeps its
nominal model) and the noise seed.  Everything else (the MJX model, K, S, the
other gains) is closed over and broadcast.  Varied plant parameters are written
into the MJX model inside the vmapped function, so vmap gives exactly those
model fields a batch axis (the in_axes of the model pytree) and leaves the rest
of the model unbatched; in the fused kernel (`spong_mj.engines.fused`) they are the per-cell
components of those fields, inputs of MJX's flat program (`spong_mj.engines.mjx_model.with_component`).
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path
from typing import Mapping, Sequence

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from spong_mj.control.disturbances import NO_DISTURBANCE, VALUE_DEFAULTS, Disturbances, DisturbanceSpec
from spong_mj.control.law_checks import check_law, law_errors
from spong_mj.control.leaderboard import Costs, CostSpec
from spong_mj.control.metrics import SuccessRule, Verdict
from spong_mj.control.supervisor import ControllerConfig, compile_controller, with_values
from spong_mj.core.errors import InputError
from spong_mj.core.namespace import Vec
from spong_mj.core.steps import steps_for
from spong_mj.engines._compile.programs import model_digest, program_cache
from spong_mj.engines.fused import BLOCK, fused_cells, python_numbers
from spong_mj.engines.mjx_model import with_component
from spong_mj.engines.rollout import (
    Plant,
    cast_floats,
    check_dtype,
    make_plant,
    rollout,
)
from spong_mj.engines.simulation import KERNELS
from spong_mj.model.mjcf import AcrobotModel
from spong_mj.model.params import PLANT_AXES, AcrobotParams, lumped_constants


def plant_with_params(plant: Plant, model: AcrobotModel, values: Mapping[str, object], dtype) -> Plant:
    """The plant with some physical parameters replaced (floats, traced scalars or blocks), as dtype.

    MJX fields: body_mass, body_ipos (lc along -z), body_inertia (about the hinge
    axis y), body_pos of link2 (l1) and opt.gravity; the lumped constants follow.
    """
    p = {**model.params.as_dict(), **values}
    lumped = lumped_constants(p["m1"], p["m2"], p["l1"], p["lc1"], p["lc2"], p["I1"], p["I2"], p["g"])
    lumped = jax.tree_util.tree_map(lambda v: jnp.asarray(v, dtype), lumped)
    if plant.mx is None:
        return plant._replace(lumped=lumped)
    mx = plant.mx
    b1, b2 = (mujoco.mj_name2id(model.mj, mujoco.mjtObj.mjOBJ_BODY, b) for b in ("link1", "link2"))
    put = lambda field, index, v: with_component(field, index, v, dtype)  # noqa: E731
    mass, ipos, inertia, pos = mx.body_mass, mx.body_ipos, mx.body_inertia, mx.body_pos
    for body, m, lc, inert in ((b1, "m1", "lc1", "I1"), (b2, "m2", "lc2", "I2")):
        if m in values:
            mass = put(mass, body, values[m])
        if lc in values:
            ipos = put(ipos, (body, 2), -values[lc])
        if inert in values:
            inertia = put(inertia, (body, 1), values[inert])
    if "l1" in values:
        pos = put(pos, (b2, 2), -values["l1"])
    mx = mx.replace(body_mass=mass, body_ipos=ipos, body_inertia=inertia, body_pos=pos)
    if "g" in values:
        mx = mx.tree_replace({"opt.gravity": put(mx.opt.gravity, 2, -values["g"])})
    return plant._replace(mx=mx, lumped=lumped)


@dataclasses.dataclass(frozen=True)
class CellSpec:
    """What a batch maps: names of gain axes, plant parameters, and whether x0 / a seed vary."""

    gains: tuple[str, ...] = ()
    plant: tuple[str, ...] = ()
    x0: bool = False
    seed: bool = False
    disturb: tuple[str, ...] = ()  # disturbance values (spong_mj.control.disturbances.VALUE_DEFAULTS)

    def names(self) -> tuple[str, ...]:
        return (self.gains + self.plant + (("x0",) if self.x0 else ()) + (("seed",) if self.seed else ())
                + self.disturb)


def input_dtype(name: str, dtype):
    """The dtype a cell input travels in: the seed uint32, a delay in steps int32, the rest `dtype`."""
    return jnp.uint32 if name == "seed" else jnp.int32 if name == "delay" else dtype


class BatchRunner:
    """Runs batches of cells: `runner(inputs)` with inputs[name] of shape (B,) ((B, 4) for x0).

    The batch is padded to a multiple of the device count and sharded across all
    local JAX devices along its only axis.  programs: where compiled batches keep their
    exported programs (`spong_mj.engines._compile.programs`): True (default) for a folder in JAX's persistent
    compilation cache when that cache is on, a folder, or None (trace every time).
    """

    def __init__(
        self, model: AcrobotModel, config: ControllerConfig, cells: CellSpec, *, duration: float, dt: float = 1e-3,
        x0=None, engine: str = "mjx", dtype="float32", rule: SuccessRule = SuccessRule(),
        unroll: int = 1, controller_params: AcrobotParams | None = None,
        kernel: str = "auto", disturbances: Disturbances | None = None, disturbance: DisturbanceSpec = NO_DISTURBANCE,
        costs: CostSpec | None = None, programs: str | Path | None | bool = True,
    ):
        mappable = config.law.number_names() + ("rho",)
        for name in cells.gains:
            if name not in mappable:
                raise InputError(f"cannot map {name!r}; gain axes: {', '.join(mappable)}")
        if not config.law.supports("jax"):
            raise InputError(f"law {config.law.name!r} does not run under JAX (its paths: {', '.join(config.law.paths)})")
        for name in cells.plant:
            if name not in PLANT_AXES:
                raise InputError(f"cannot vary plant parameter {name!r}; allowed: {', '.join(PLANT_AXES)}")
        if x0 is None and not cells.x0:
            raise InputError("BatchRunner: give x0 = (q1, q2, dq1, dq2) in paper coordinates, or map it"
                             " (CellSpec(x0=True))")
        for name in cells.disturb:
            if name not in VALUE_DEFAULTS:
                raise InputError(f"cannot map disturbance {name!r}; allowed: {', '.join(VALUE_DEFAULTS)}")
        base = (disturbances or Disturbances()).values(dt)
        disturbance = disturbance.union((disturbances or Disturbances()).spec(dt))
        disturbance.check_feedback(config.feedback)
        self.dtype = check_dtype(dtype)
        self.cells = cells
        self.devices = jax.local_devices()  # this process's devices (all of them without jax.distributed)
        self.kernel = choose_kernel(kernel, engine, cells, disturbance, self.devices[0].platform,
                                    fused=config.law.supports("fused"))
        check_law(config.law, paths=("jax", "fused") if self.kernel == "pallas" else ("jax",),
                  options=dict(config.options))
        self.costs = costs
        self.n_steps = steps_for(duration, dt)
        self.dt = dt
        nominal_params = controller_params or model.params
        law, gains, nominal = compile_controller(config, nominal_params, model.torque_range)
        self.law, self.rule = law, rule
        base_gains = cast_floats(gains, self.dtype)
        nominal = cast_floats(nominal, self.dtype)
        own_model = bool(cells.plant) or controller_params is not None
        n_steps = self.n_steps
        dtype = self.dtype
        pallas = self.kernel == "pallas"
        if pallas:  # constants of the kernel as Python numbers
            base_gains, nominal, base = python_numbers((base_gains, nominal, base))
        else:
            base = cast_floats(base, self.dtype)

        @functools.cache
        def plants():
            """The engine, the simulated plant and the controller's own (None: the same), built when the batch
            is first traced, as constants (computed here, not in the program): a batch whose program is loaded
            (`spong_mj.engines._compile.programs`) builds no MJX model and imports no MJX (about 0.5 s on the 2-core CPU)."""
            with jax.ensure_compile_time_eval():
                eng, plant = make_plant(engine, model, model.params, dtype)
                controller_plant = make_plant(engine, model, nominal_params, dtype)[1] if own_model else None
            if pallas:  # MJX's model and data stay arrays: folded into MJX's flat program (`mjx_flat_terms`)
                plant, controller_plant = (p if p is None else p._replace(lumped=python_numbers(p.lumped))
                                           for p in (plant, controller_plant))
            return eng, plant, controller_plant
        x0_fixed = None if x0 is None else tuple(float(v) for v in np.asarray(x0, float))
        # what the program depends on besides the code and the inputs' shapes (`spong_mj.engines._compile.programs`)
        self._program = dict(model=(model_digest(model.mj), model.params, model.torque_range), config=config,
                             cells=cells, duration=duration, dt=dt, x0=x0_fixed, engine=engine,
                             dtype=str(np.dtype(self.dtype)), rule=rule, unroll=unroll,
                             controller_params=controller_params, kernel=self.kernel,
                             disturbances=disturbances, disturbance=disturbance, costs=costs)
        self.programs = program_cache(programs)
        self.program = None  # how the last compile got its program: 'loaded', 'exported', 'traced'
        self._compiled: dict[int, object] = {}

        def cell(values: dict) -> Verdict:
            eng, plant, controller_plant = plants()
            g = with_values(base_gains, {k: values[k] for k in cells.gains})
            p = plant_with_params(plant, model, {k: values[k] for k in cells.plant}, dtype) if cells.plant else plant
            # one cell under vmap (scalars), a block of cells in the fused kernel
            shape = next((jnp.shape(v) for k, v in values.items() if k != "x0"), ())
            start = values["x0"] if cells.x0 else Vec(jnp.full(shape, v, dtype) for v in x0_fixed)
            dv = base._replace(**{k: values[k] for k in cells.disturb},
                               **({"seed": values["seed"]} if cells.seed else {}))
            out = rollout(eng, law, rule, n_steps, dt, False, p, g, nominal, start,
                          controller_plant=controller_plant, unroll=unroll, disturbance=disturbance, dvalues=dv,
                          costs=costs)
            return out[0] if costs is None else Verdict(*out[0]) + tuple(out[2])

        self.cell = cell  # values -> Verdict: one cell under vmap, a block of cells in the fused kernel
        self._plants = plants
        mesh = jax.sharding.Mesh(np.asarray(self.devices), ("cells",))
        self._sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("cells"))
        if self.kernel == "pallas":
            interpret = self.devices[0].platform != "gpu"
            cells_fn = jax.shard_map(lambda values: fused_cells(cell, values, interpret=interpret), mesh=mesh,
                                     in_specs=jax.sharding.PartitionSpec("cells"),
                                     out_specs=jax.sharding.PartitionSpec("cells"), check_vma=False)
        else:
            cells_fn = jax.vmap(cell)
        self._fn = jax.jit(lambda values: tuple(cells_fn(values)))  # a plain tuple: what jax.export serializes

    @property
    def steps_per_cell(self) -> int:
        return self.n_steps

    def pad(self, size: int) -> int:
        """The padded batch size actually run for `size` cells (whole blocks of the fused kernel on each device)."""
        n = len(self.devices) * (BLOCK if self.kernel == "pallas" else 1)
        return -(-size // n) * n

    def device_inputs(self, inputs: Mapping[str, np.ndarray]) -> dict:
        """The inputs padded and sharded over the devices, as the compiled function takes them."""
        names = self.cells.names()
        missing = [n for n in names if n not in inputs]
        if missing:
            raise ValueError(f"batch inputs missing {missing}")
        size = len(inputs[names[0]])
        padded = self.pad(size)
        out = {}
        for name in names:
            a = np.asarray(inputs[name])
            if padded > size:
                a = np.concatenate([a, np.repeat(a[-1:], padded - size, axis=0)])
            out[name] = jax.device_put(jnp.asarray(a, input_dtype(name, self.dtype)), self._sharding)
        return out

    def _shapes(self, size: int) -> dict:
        padded = self.pad(size)
        return {n: jax.ShapeDtypeStruct((padded, 4) if n == "x0" else (padded,), input_dtype(n, self.dtype),
                                        sharding=self._sharding)
                for n in self.cells.names()}

    def prepare(self, size: int) -> None:
        """Build what tracing the batch for `size` cells needs (the engine's plants, the MJX model) unless its
        program is saved in `programs` (`compile` loads it then), so that a compile after this does nothing
        else (JAX's cache events while it runs are the program's)."""
        if self.programs is None or not self.programs.saved(self._shapes(size), self._program):
            self._plants()

    def compile(self, size: int):
        """Compile for batches of `size` cells (returns the compiled executable): the program is loaded
        from `programs` (a folder of exported programs) when it was saved there, else traced (and saved);
        `self.program` says which."""
        padded = self.pad(size)
        if padded not in self._compiled:
            shapes = self._shapes(size)
            with law_errors(self.law.law):  # an exception the law raises while it is traced: its own message
                if self.programs is None:
                    compiled, self.program = self._fn.lower(shapes).compile(), "traced"
                else:
                    compiled, self.program = self.programs.compile(self._fn, shapes, self._program)
            self._compiled[padded] = compiled
        return self._compiled[padded]

    def __call__(self, inputs: Mapping[str, np.ndarray], compiled=None) -> dict[str, np.ndarray]:
        names = self.cells.names()
        size = len(np.asarray(inputs[names[0]])) if names else 1
        fn = compiled or self.compile(size)
        out = fn(self.device_inputs(inputs))
        names = Verdict._fields + (Costs._fields if self.costs is not None else ())
        return {k: np.asarray(v)[:size] for k, v in zip(names, out)}


def choose_kernel(kernel: str, engine: str, cells: CellSpec, disturbance: DisturbanceSpec, platform: str,
                  fused: bool = True) -> str:
    """'xla' (jit(vmap(rollout))) or 'pallas' (`spong_mj.engines.fused`: maps of gains and plant parameters on
    either engine, with the disturbances but jax.random's measurement noise, a law whose paths include
    'fused').  auto picks pallas on a GPU when the batch is one the kernel runs."""
    if kernel not in KERNELS:
        raise InputError(f"kernel {kernel!r} unknown; allowed: {', '.join(KERNELS)}")
    unsupported = [why for why, bad in (("a mapped x0", cells.x0),
                                        ("--obs-noise", disturbance.sensor_noise and disturbance.jax_noise),
                                        ("a law without a fused path", not fused))
                   if bad]
    if kernel == "pallas" and unsupported:
        raise InputError(f"the pallas kernel runs maps of gains and plant parameters (with spong_mj.control.disturbances"
                         f" disturbances); not with {', '.join(unsupported)}")
    if kernel == "auto":
        return "pallas" if platform == "gpu" and not unsupported else "xla"
    return kernel


def cell_values(axes: Mapping[str, Sequence[float]], lo: int, hi: int, size: int | None = None, *,
                seed: bool = False, scale: Mapping[str, float] | None = None) -> dict[str, np.ndarray]:
    """Cells lo..hi-1 of the cartesian product of named axes (C order), generated from the axes alone
    (the grid is never built whole): {name: (size,)}, padded to `size` with the last cell.

    scale: factors per axis (plant axes are factors of nominal values); seed: add 'seed', the
    cell's flat index (uint32), the noise seed of the cell."""
    index = np.arange(lo, hi)
    if size is not None and size > len(index):
        index = np.concatenate([index, np.full(size - len(index), hi - 1)])
    shape = tuple(len(v) for v in axes.values())
    picks = np.unravel_index(index, shape)
    scale = scale or {}
    out = {name: np.asarray(values, float)[pick] * scale.get(name, 1.0)
           for (name, values), pick in zip(axes.items(), picks)}
    if seed:
        out["seed"] = index.astype(np.uint32)
    return out
