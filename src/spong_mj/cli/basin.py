"""`python -m spong_mj.basin`: the basin of attraction of the LQR balance controller, sampled.

Batch rollouts of the LQR alone (eq. 28) from initial states around upright:
(a) 2-D slices (e.g. q1 x q2 at zero rates, q1 x dq1) as heatmaps; (b) the basin's
volume inside a sampling box, with a 95 % confidence interval; (c) the largest
sublevel set {x~'Sx~ < rho*} that holds no failed sample; optionally (d) how the
capture rate of a Sigma1 gain map changes with the capture level (--rho-sweep).
"""

from __future__ import annotations

import math
import sys
from typing import Sequence

from spong_mj.cli import (
    Parser,
    add_batch_args,
    add_model_args,
    add_success_rule_args,
    load_model_from_args,
    run,
    use_compile_cache,
)
from spong_mj.cli.options import add_declared
from spong_mj.cli.parsing import parse_axis
from spong_mj.core.errors import InputError
from spong_mj.studies.basin import STATE_NAMES


def parse_box(text: str) -> dict[str, float]:
    """'q1=0.3,q2=0.6,dq1=1.5,dq2=3' -> half-widths of the sampling box (all four required)."""
    box = {}
    for part in text.split(","):
        name, sep, value = part.partition("=")
        name = name.strip()
        if not sep or name not in STATE_NAMES:
            raise InputError(f"--box {text!r}: expected q1=A,q2=B,dq1=C,dq2=D")
        try:
            box[name] = float(value)
        except ValueError:
            raise InputError(f"--box {text!r}: {value!r} is not a number") from None
        if not (math.isfinite(box[name]) and box[name] > 0):
            raise InputError(f"--box {name} must be a finite half-width > 0, got {value}")
    if set(box) != set(STATE_NAMES):
        raise InputError(f"--box {text!r}: give all of {', '.join(STATE_NAMES)}")
    return box


def parse_slice(text: str) -> tuple[str, str]:
    a, sep, b = text.partition(",")
    a, b = a.strip(), b.strip()
    if not sep or a not in STATE_NAMES or b not in STATE_NAMES or a == b:
        raise InputError(f"--slice {text!r}: expected two different names of {', '.join(STATE_NAMES)}, e.g. q1,q2")
    return a, b


def main(argv: Sequence[str] | None = None) -> int:
    from spong_mj.core.files import check_writable
    from spong_mj.studies.basin import DEFAULT_SLICES, check_sample_counts, ellipsoid_volume
    from spong_mj.studies.basin_study import DEFAULT_LEVELS, basin_of_attraction

    parser = Parser(prog="python -m spong_mj.basin", description=__doc__.split("\n\n")[0].split(": ", 1)[1])
    # the flags as basin_of_attraction declares its keywords (help, type, range, default); the success rule's as
    # SuccessRule declares them
    add_declared(parser, basin_of_attraction, defaults=True, skip=("model", "set", "engine", "dtype", "out"))
    add_success_rule_args(parser)
    parser.add_argument("--out", default="runs/basin.npz",
                        help="result file (default runs/basin.npz; `make basin` writes the committed sweeps/basin.npz);"
                             " PNGs beside it")
    add_model_args(parser)
    add_batch_args(parser)
    args = parser.parse_args(argv)
    use_compile_cache(not args.no_compile_cache)
    box = parse_box(args.box) if args.box is not None else None  # None: the library's DEFAULT_BOX
    level_range = DEFAULT_LEVELS
    if args.levels is not None:
        try:
            level_range = tuple(float(v) for v in args.levels.split(":"))
        except ValueError:
            raise InputError(f"--levels {args.levels!r}: expected LO:HI") from None
        if len(level_range) != 2 or not (0 < level_range[0] < level_range[1] < math.inf):
            raise InputError(f"--levels {args.levels!r}: expected 0 < LO < HI")
    slices = [parse_slice(s) for s in (args.slice or DEFAULT_SLICES)]
    out = check_writable(args.out, (".npz",))
    if out.exists() and not args.force:
        raise InputError(f"--out {out} exists: choose another --out, or give --force to overwrite it")
    check_sample_counts(grid=args.grid, n_slices=len(slices), samples=args.samples, level_samples=args.level_samples,
                        check=args.check)
    rhos = None
    if args.rho_sweep_grid is not None and args.rho_sweep is None:
        raise InputError("--rho-sweep-grid gives the axes of the --rho-sweep map: give --rho-sweep too")
    if args.rho_sweep is not None:
        rhos = parse_axis(args.rho_sweep, "rho-sweep")
        if min(rhos) <= 0:
            raise InputError("--rho-sweep levels must be > 0")
        if args.rho_sweep_grid is not None:
            kp_text, comma, kd_text = args.rho_sweep_grid.partition(",")
            if not comma:
                raise InputError(f"--rho-sweep-grid {args.rho_sweep_grid!r}: expected KP,KD (two axes LO:HI:N)")
            grid = (parse_axis(kp_text, "kp"), parse_axis(kd_text, "kd"))
    model = load_model_from_args(args)
    result = basin_of_attraction(
        model=model, box=box, slice=slices, grid=args.grid, samples=args.samples, level_samples=args.level_samples,
        levels=level_range, seed=args.seed, duration=args.duration, window=args.window, tol=args.tol,
        hold_tol=args.hold_tol, torque_limit=args.torque_limit, capture=args.capture, check=args.check,
        rho_sweep=rhos, rho_sweep_grid=None if args.rho_sweep_grid is None else grid, out=out, force=args.force,
        engine=args.engine, dtype=args.dtype, chunk=args.chunk, log=lambda text: print(text, file=sys.stderr, flush=True))
    v, lo, hi = result.volume_estimate()
    k, n = int(result.captured.sum()), len(result.captured)
    print(f"basin volume inside the box: {v:.4g} (95 % CI {lo:.4g} .. {hi:.4g}); {k} of {n} samples captured;"
          f" box volume {result.box_volume:.4g}")
    print(f"largest sublevel set with no failed sample among {len(result.levels)} at levels"
          f" {level_range[0]:g}..{level_range[1]:g}: rho* = {result.rho_star:.4g}"
          f" (ellipsoid volume {ellipsoid_volume(result.S, result.rho_star):.4g});"
          f" the supervisor captures at x~'Sx~ < {result.capture_level:g}"
          f" ({'inside' if result.capture_level <= result.rho_star else 'OUTSIDE'} rho*)")
    if result.check is not None:
        print(f"check: {100 * result.check['captured_fraction']:.1f} % of {args.check} fresh states inside rho* are"
              " captured")
    if result.rho_sweep is not None:
        for level, share in zip(result.rho_sweep["rho"], result.rho_sweep["capture_rate"]):
            print(f"  capture level {level:10.4g}: {100 * share:5.1f} % of Sigma1 cells captured")
    print("wrote " + ", ".join(str(p) for p in result.files))
    return 0


if __name__ == "__main__":
    raise SystemExit(run("spong_mj.basin", main))
