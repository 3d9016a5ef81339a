"""`python -m spong_mj.basin`: the basin of attraction of the LQR balance controller, sampled.

Batch rollouts of the LQR alone (eq. 28) from initial states around upright:
(a) 2-D slices (e.g. q1 x q2 at zero rates, q1 x dq1) as heatmaps; (b) the basin's
volume inside a sampling box, with a 95 % confidence interval, from states drawn
uniformly in the box; (c) the largest sublevel set {x~'Sx~ < rho*} that holds no
failed sample, from states drawn in random directions at log-uniform levels of
x~'Sx~ (the box alone would leave most of a sublevel set unprobed), compared with
the capture level the supervisor uses; optionally (d) how the capture rate of a
Sigma1 gain map changes with that level (--rho-sweep).  A state is 'captured' by
the same rule as the sweeps (spong_mj.metrics.SuccessRule).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from spong_mj.cli import Parser, nonnegative_float, positive_float, positive_int, run
from spong_mj.controllers import Capture, ControllerConfig, compile_controller
from spong_mj.metrics import SuccessRule
from spong_mj.errors import InputError

STATE_NAMES = ("q1", "q2", "dq1", "dq2")  # deviations from upright: q1 - pi/2, q2, dq1, dq2
UPRIGHT = np.array([math.pi / 2, 0.0, 0.0, 0.0])
DEFAULT_BOX = {"q1": 0.3, "q2": 0.6, "dq1": 1.5, "dq2": 3.0}
DEFAULT_SLICES = ("q1,q2", "q1,dq1", "q2,dq2")


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def ellipsoid_volume(S: np.ndarray, rho: float) -> float:
    """Volume of {e : e'Se < rho} in R^4: (pi^2 / 2) rho^2 / sqrt(det S)."""
    return (math.pi**2 / 2) * rho**2 / math.sqrt(np.linalg.det(S))


def largest_clean_level(levels: np.ndarray, captured: np.ndarray) -> float:
    """rho* = the smallest x~'Sx~ among failed samples: every sample below it was captured."""
    failed = levels[~captured]
    return float(failed.min()) if failed.size else float(levels.max())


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


@dataclasses.dataclass(frozen=True)
class BasinResult:
    slices: dict  # "a,b" -> {"a": values, "b": values, "captured": (na, nb) bool}
    samples: np.ndarray  # (n, 4) deviations from upright, uniform in the box
    captured: np.ndarray  # (n,)
    level_samples: np.ndarray  # (m, 4) deviations in random directions at log-uniform levels
    level_captured: np.ndarray  # (m,)
    levels: np.ndarray  # (m,) their x~'Sx~
    box: dict
    rho_star: float
    S: np.ndarray
    meta: dict

    @property
    def box_volume(self) -> float:
        return float(np.prod([2 * self.box[n] for n in STATE_NAMES]))

    def volume_estimate(self) -> tuple[float, float, float]:
        """(volume, low, high) of the basin inside the box, 95 % Wilson interval."""
        k, n = int(self.captured.sum()), len(self.captured)
        lo, hi = wilson_interval(k, n)
        v = self.box_volume
        return v * k / n, v * lo, v * hi


def states_at_levels(S: np.ndarray, levels: np.ndarray, rng) -> np.ndarray:
    """Deviations e in uniformly random directions with e'Se = levels."""
    u = rng.normal(size=(len(levels), 4))
    L = np.linalg.cholesky(S)  # S = L L', so e = L'^-1 u has e'Se = |u|^2
    e = np.linalg.solve(L.T, (u / np.linalg.norm(u, axis=1, keepdims=True)).T).T
    return e * np.sqrt(levels)[:, None]


def compute_basin(model, *, box: dict, slices: Sequence[tuple[str, str]], grid: int, samples: int,
                  level_samples: int, level_range: tuple[float, float], seed: int, duration: float,
                  torque_limit: float, engine: str, dtype: str, rule: SuccessRule, chunk: int = 4096) -> BasinResult:
    from spong_mj.batch import BatchRunner, CellSpec

    config = ControllerConfig.for_law("lqr", torque_limit=torque_limit)
    runner = BatchRunner(model, config, CellSpec(x0=True), duration=duration, engine=engine, dtype=dtype, rule=rule)
    _, _, nominal = compile_controller(config, model.params, model.torque_range)
    S = np.asarray(nominal.S)

    def run_states(deviations: np.ndarray) -> np.ndarray:
        out = []
        for lo in range(0, len(deviations), chunk):
            part = deviations[lo:lo + chunk]
            out.append(runner({"x0": UPRIGHT + part})["captured"])
        return np.concatenate(out).astype(bool)

    slice_results = {}
    for a, b in slices:
        va = np.linspace(-box[a], box[a], grid)
        vb = np.linspace(-box[b], box[b], grid)
        A, B = np.meshgrid(va, vb, indexing="ij")
        dev = np.zeros((A.size, 4))
        dev[:, STATE_NAMES.index(a)] = A.ravel()
        dev[:, STATE_NAMES.index(b)] = B.ravel()
        slice_results[f"{a},{b}"] = {a: va, b: vb, "captured": run_states(dev).reshape(A.shape)}
    rng = np.random.default_rng(seed)
    half = np.array([box[n] for n in STATE_NAMES])
    dev = rng.uniform(-1.0, 1.0, (samples, 4)) * half
    captured = run_states(dev)
    lo, hi = level_range
    levels = np.exp(rng.uniform(math.log(lo), math.log(hi), level_samples))
    level_dev = states_at_levels(S, levels, rng)
    level_captured = run_states(level_dev)
    rho_star = largest_clean_level(levels, level_captured)
    meta = {
        "controller": config.as_dict(), "duration": duration, "dt": 1e-3, "engine": engine, "dtype": dtype,
        "success_rule": dataclasses.asdict(rule), "box": box, "grid": grid, "samples": samples,
        "level_samples": level_samples, "level_range": list(level_range), "seed": seed,
        "params": model.params.as_dict(), "model_sha256": model.sha256, "K": np.asarray(nominal.K).tolist(),
    }
    return BasinResult(slice_results, dev, captured, level_dev, level_captured, levels, box, rho_star, S, meta)


def check_sublevel(model, result: BasinResult, n: int, *, duration: float, engine: str, dtype: str,
                   rule: SuccessRule, seed: int = 1) -> float:
    """Fraction captured of n fresh states drawn uniformly inside {x~'Sx~ < rho*} (an independent check)."""
    from spong_mj.batch import BatchRunner, CellSpec

    rng = np.random.default_rng(seed)
    # uniform in the ellipsoid: |u| = r with r^4 uniform in the 4-ball, so e'Se = rho* r^2
    levels = result.rho_star * rng.uniform(size=n) ** 0.5
    dev = states_at_levels(result.S, levels, rng)
    config = ControllerConfig.for_law("lqr", torque_limit=result.meta["controller"]["torque_limit"])
    runner = BatchRunner(model, config, CellSpec(x0=True), duration=duration, engine=engine, dtype=dtype, rule=rule)
    return float(runner({"x0": UPRIGHT + dev})["captured"].mean())


def plot_slices(result: BasinResult, capture_level: float, path: Path) -> Path:
    from matplotlib.patches import Patch

    from spong_mj.plots import plt, save

    n = len(result.slices)
    fig, axs = plt.subplots(1, n, figsize=(4.6 * n, 4.3), squeeze=False)
    for ax, (key, sl) in zip(axs[0], result.slices.items()):
        a, b = key.split(",")
        va, vb, cap = sl[a], sl[b], sl["captured"]
        ax.pcolormesh(vb, va, cap.astype(float), cmap="Greens", vmin=-0.2, vmax=1.2, shading="nearest")
        # sublevel sets on this slice (the other two components zero), on a fine grid
        ia, ib = STATE_NAMES.index(a), STATE_NAMES.index(b)
        fa, fb = np.linspace(va[0], va[-1], 400), np.linspace(vb[0], vb[-1], 400)
        A, B = np.meshgrid(fa, fb, indexing="ij")
        V = result.S[ia, ia] * A**2 + 2 * result.S[ia, ib] * A * B + result.S[ib, ib] * B**2
        ax.contour(fb, fa, V, levels=[result.rho_star], colors="#c0392b", linewidths=1.6)
        ax.contour(fb, fa, V, levels=[capture_level], colors="#1f5fb4", linewidths=1.3, linestyles="--")
        ax.set_xlabel(_label(b))
        ax.set_ylabel(_label(a))
        ax.set_title(f"slice {a} x {b} (other components 0)", fontsize=9)
    handles = [Patch(color=plt.get_cmap("Greens")(0.85), label="captured"),
               Patch(color=plt.get_cmap("Greens")(0.15), label="not captured"),
               plt.Line2D([], [], color="#c0392b", label=f"largest clean sublevel set, rho* = {result.rho_star:.3g}"),
               plt.Line2D([], [], color="#1f5fb4", ls="--", label=f"supervisor's capture level {capture_level:g}")]
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=8, frameon=False)
    v, lo, hi = result.volume_estimate()
    tl = result.meta["controller"]["torque_limit"]
    fig.suptitle(f"Basin of the LQR (Q = I, R = 1){'' if math.isinf(tl) else f', |tau| <= {tl:g} N m'}: "
                 f"volume {v:.3g} [{lo:.3g}, {hi:.3g}] (95 %) of a box of {result.box_volume:.3g}; "
                 f"ellipsoid rho* volume {ellipsoid_volume(result.S, result.rho_star):.3g}", fontsize=9)
    fig.subplots_adjust(bottom=0.22, wspace=0.3)
    return save(fig, path)


def _label(name: str) -> str:
    return {"q1": r"$q_1 - \pi/2$ [rad]", "q2": r"$q_2$ [rad]", "dq1": r"$\dot q_1$ [rad/s]",
            "dq2": r"$\dot q_2$ [rad/s]"}[name]


def rho_sweep(rhos: Sequence[float], engine: str, dtype: str, kp: str, kd: str, duration: float, out: Path,
              log=print):
    """Capture rate of a Sigma1 (kp x kd) map for each capture level rho (one batch over kp x kd x rho)."""
    from spong_mj.sweep import config_from_mapping, run_map

    config = config_from_mapping({"controller": "pfl1", "kp": kp, "kd": kd, "rho": list(rhos), "duration": duration,
                                  "engine": engine, "dtype": dtype}, "--rho-sweep")
    coords, arrays, meta = run_map(config, out, progress=False, log=log)
    rate = arrays["captured"].reshape(-1, len(coords["rho"])).mean(0)
    return coords["rho"], rate, out


def plot_rho_sweep(rhos, rate, rho_star: float, capture_level: float, path: Path) -> Path:
    from spong_mj.plots import plt, save

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.semilogx(rhos, 100 * rate, "o-", color="#1f5fb4")
    ax.axvline(rho_star, color="#c0392b", label=f"rho* = {rho_star:.3g} (largest clean sublevel set)")
    ax.axvline(capture_level, color="0.4", ls="--", label=f"default capture level {capture_level:g}")
    ax.set_xlabel(r"capture level $\rho$ (switch to LQR when $\tilde x^T S \tilde x < \rho$)")
    ax.set_ylabel("Sigma1 cells captured [%]")
    ax.legend(fontsize=8)
    ax.set_title("How the capture region decides the Sigma1 map's success", fontsize=10)
    return save(fig, path)


def main(argv: Sequence[str] | None = None) -> int:
    from spong_mj.cli import add_model_args, load_model_from_args
    from spong_mj.results import check_writable, save_npz

    parser = Parser(prog="python -m spong_mj.basin", description=__doc__.split("\n\n")[0].split(": ", 1)[1])
    parser.add_argument("--box", default=",".join(f"{k}={v:g}" for k, v in DEFAULT_BOX.items()),
                        help="half-widths of the sampling box around upright (default %(default)s)")
    parser.add_argument("--slice", dest="slices", action="append", default=None, metavar="A,B",
                        help=f"a 2-D slice (repeatable; default {' '.join(DEFAULT_SLICES)})")
    parser.add_argument("--grid", type=positive_int, default=31, help="points per slice axis (default 31)")
    parser.add_argument("--samples", type=positive_int, default=2000,
                        help="states uniform in the box, for the volume (default 2000)")
    parser.add_argument("--level-samples", type=positive_int, default=2000,
                        help="states in random directions at log-uniform x~'Sx~ levels, for rho* (default 2000)")
    parser.add_argument("--levels", default="1:3000", metavar="LO:HI", help="range of those levels (default 1:3000)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=positive_float, default=6.0, help="seconds per rollout (default 6)")
    parser.add_argument("--window", type=nonnegative_float, default=2.0)
    parser.add_argument("--tol", type=positive_float, default=0.05)
    parser.add_argument("--hold-tol", type=positive_float, default=math.pi / 2)
    parser.add_argument("--torque-limit", type=positive_float, default=math.inf, help="|tau| limit [N m]")
    parser.add_argument("--capture", type=positive_float, default=Capture().level,
                        help="the supervisor's capture level to compare with (default %(default)s)")
    parser.add_argument("--check", type=int, default=500, help="fresh states inside rho* to re-check (default 500)")
    parser.add_argument("--rho-sweep", metavar="LEVELS",
                        help="also map Sigma1's capture rate over these capture levels (LO:HI:N or a list A,B,C)")
    parser.add_argument("--rho-sweep-grid", default="8:48:11,2:14:13", metavar="KP,KD",
                        help="kp and kd axes of that map (default 8:48:11,2:14:13)")
    parser.add_argument("--engine", choices=("mjx", "analytic"), default="mjx")
    parser.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    parser.add_argument("--out", default="sweeps/basin.npz", help="result file (default sweeps/basin.npz); PNGs beside it")
    add_model_args(parser)
    args = parser.parse_args(argv)
    box = parse_box(args.box)
    try:
        level_range = tuple(float(v) for v in args.levels.split(":"))
    except ValueError:
        raise InputError(f"--levels {args.levels!r}: expected LO:HI") from None
    if len(level_range) != 2 or not (0 < level_range[0] < level_range[1] < math.inf):
        raise InputError(f"--levels {args.levels!r}: expected 0 < LO < HI")
    slices = [parse_slice(s) for s in (args.slices or DEFAULT_SLICES)]
    out = check_writable(args.out, (".npz",))
    rule = SuccessRule(window=args.window, tol=args.tol, hold_tol=args.hold_tol)
    if args.check < 0:
        raise InputError(f"--check must be >= 0, got {args.check}")
    rhos = None
    if args.rho_sweep:
        from spong_mj.sweep import parse_axis

        rhos = parse_axis(args.rho_sweep, "rho-sweep")
        if min(rhos) <= 0:
            raise InputError("--rho-sweep levels must be > 0")
        kp_axis, _, kd_axis = args.rho_sweep_grid.partition(",")
        parse_axis(kp_axis, "kp"), parse_axis(kd_axis, "kd")
    import jax

    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    model = load_model_from_args(args)
    result = compute_basin(model, box=box, slices=slices, grid=args.grid, samples=args.samples,
                           level_samples=args.level_samples, level_range=level_range, seed=args.seed,
                           duration=args.duration, torque_limit=args.torque_limit, engine=args.engine,
                           dtype=args.dtype, rule=rule)
    v, lo, hi = result.volume_estimate()
    k, n = int(result.captured.sum()), len(result.captured)
    print(f"basin volume inside the box: {v:.4g} (95 % CI {lo:.4g} .. {hi:.4g}); {k} of {n} samples captured;"
          f" box volume {result.box_volume:.4g}")
    print(f"largest sublevel set with no failed sample among {len(result.levels)} at levels"
          f" {level_range[0]:g}..{level_range[1]:g}: rho* = {result.rho_star:.4g}"
          f" (ellipsoid volume {ellipsoid_volume(result.S, result.rho_star):.4g});"
          f" the supervisor captures at x~'Sx~ < {args.capture:g}"
          f" ({'inside' if args.capture <= result.rho_star else 'OUTSIDE'} rho*)")
    extra = {}
    if args.check:
        frac = check_sublevel(model, result, args.check, duration=args.duration, engine=args.engine, dtype=args.dtype,
                              rule=rule)
        extra["sublevel_check"] = {"n": args.check, "captured_fraction": frac}
        print(f"check: {100 * frac:.1f} % of {args.check} fresh states inside rho* are captured")
    png = plot_slices(result, args.capture, out.with_name(out.stem + "_slices.png"))
    written = [png]
    if rhos is not None:
        map_path = out.with_name(out.stem + "_rho_sweep.npz")
        r, rate, map_path = rho_sweep(rhos, args.engine, args.dtype, kp_axis, kd_axis, duration=20.0, out=map_path)
        extra["rho_sweep"] = {"rho": r.tolist(), "capture_rate": rate.tolist(), "map": str(map_path)}
        for level, share in zip(r, rate):
            print(f"  capture level {level:10.4g}: {100 * share:5.1f} % of Sigma1 cells captured")
        written.append(plot_rho_sweep(r, rate, result.rho_star, args.capture, out.with_name(out.stem + "_rho_sweep.png")))
    arrays = {"samples": result.samples, "captured": result.captured, "level_samples": result.level_samples,
              "level_captured": result.level_captured, "levels": result.levels, "S": result.S}
    for key, sl in result.slices.items():
        a, b = key.split(",")
        arrays[f"slice_{a}_{b}"] = sl["captured"]
        arrays[f"slice_{a}_{b}_{a}"] = sl[a]
        arrays[f"slice_{a}_{b}_{b}"] = sl[b]
    from spong_mj.results import provenance

    meta = {**result.meta, "rho_star": result.rho_star, "volume": [v, lo, hi], "box_volume": result.box_volume,
            "capture_level": args.capture, **extra, **provenance()}
    save_npz(out, arrays, meta)
    print("wrote " + ", ".join(str(p) for p in [out, *written]))
    return 0


if __name__ == "__main__":
    raise SystemExit(run("spong_mj.basin", main))
