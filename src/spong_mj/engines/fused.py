"""A batch of rollouts as one fused GPU kernel (Pallas, Triton backend).

Under XLA, the vmapped rollout's step is split into about ten kernels that pass
their intermediates through GPU memory at every step; the step is then bound by
memory bandwidth (on one H100, 4.7e9 RK4 steps/s with continuous feedback; this
kernel 3.2e10, README "Benchmarks").  Here each program of
the kernel takes a block of cells and runs the whole rollout, all n steps, with
the state in registers: the same `spong_mj.engines.rollout.rollout`, the same model,
controller, supervisor and metrics code, on `Vec` states whose components are
the block's arrays (`spong_mj.core.namespace`).  Memory is touched only to read the mapped
values and to write the verdicts.

What it runs: cells that map gains, plant parameters and the disturbances of
`spong_mj.control.disturbances` (scalars per cell; their noise and pulses drawn in the kernel
from the cell's seed and step, `spong_mj.control.noise`), not a map's --obs-noise (drawn by
jax.random, one cell at a time); everything else of a cell is a compile-time constant.  Either engine: MJX's terms run as their flat program
(`spong_mj.engines.mjx_model.mjx_flat_terms`), the model's constants folded in and a mapped
plant parameter's field component an input.  On CPU the kernel runs in Pallas'
interpreter (tests).
"""

from __future__ import annotations

from typing import Callable, Mapping

import jax
import jax.numpy as jnp
import numpy as np

from spong_mj.control.metrics import Verdict

BLOCK = 128  # cells per program (one per thread at 4 warps)
NUM_WARPS = 4


def python_numbers(tree):
    """The pytree with array leaves turned into Python floats / nested lists: a Pallas
    kernel may not capture array constants, while Python numbers become literals."""

    def convert(a):
        return a if isinstance(a, (bool, int, float)) else np.asarray(a).tolist()

    return jax.tree_util.tree_map(convert, tree)


def fused_cells(cell: Callable[[dict], Verdict], inputs: Mapping[str, jax.Array], *, block: int = BLOCK,
                interpret: bool = False) -> Verdict:
    """Run `cell` (values -> Verdict or a tuple of outputs, written for one cell) on blocks of `block` cells.

    inputs: name -> (n,) arrays, n a multiple of block.  cell receives each value as
    a (block,) array and must return a Verdict of (block,) (or broadcastable) arrays.
    """
    names = list(inputs)
    n = int(inputs[names[0]].shape[0])
    if n % block:
        raise ValueError(f"batch of {n} cells is not a multiple of the block size {block}")
    probe = {k: jax.ShapeDtypeStruct((block,), v.dtype) for k, v in inputs.items()}
    shapes = jax.eval_shape(cell, probe)
    # booleans travel as int32 (Triton stores no i1 to memory)
    out_dtypes = [jnp.int32 if s.dtype == jnp.bool_ else s.dtype for s in shapes]

    def kernel(*refs):
        values = {k: r[...] for k, r in zip(names, refs[: len(names)])}
        verdict = cell(values)
        for ref, v in zip(refs[len(names):], verdict):
            ref[...] = jnp.broadcast_to(v, (block,)).astype(ref.dtype)

    from jax.experimental import pallas as pl

    spec = pl.BlockSpec((block,), lambda i: (i,))
    params = None
    if not interpret:
        from jax.experimental.pallas import triton as pltriton

        params = pltriton.CompilerParams(num_warps=NUM_WARPS, num_stages=1)
    outs = pl.pallas_call(
        kernel, out_shape=[jax.ShapeDtypeStruct((n,), d) for d in out_dtypes], grid=(n // block,),
        in_specs=[spec] * len(names), out_specs=[spec] * len(out_dtypes), interpret=interpret,
        compiler_params=params, name="spong_mj_rollouts",
    )(*[inputs[k] for k in names])
    outs = [o.astype(jnp.bool_) if s.dtype == jnp.bool_ else o for o, s in zip(outs, shapes)]
    return type(shapes)(*outs) if hasattr(shapes, "_fields") else tuple(outs)
