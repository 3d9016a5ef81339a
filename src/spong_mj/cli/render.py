"""`python -m spong_mj.render`: off-screen videos of closed-loop runs (MP4, GIF or one PNG frame).

A run comes from the controller options (simulated here on MuJoCo C, as
`python -m spong_mj.simulate` does), from one cell of a gain map written by
`python -m spong_mj.sweep` (re-simulated on MuJoCo C), or from a trajectory
file written by `simulate --out`.  Frame k shows the state at t = start + k / fps
(the nearest physics sample), drawn by MuJoCo's off-screen Renderer with a
fading trace of the tip and a text overlay (time, mode, torque, energy) burnt
into the pixels.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from spong_mj.cli import (
    Parser,
    add_controller_args,
    add_model_args,
    add_run_args,
    announce_run,
    check_run_memory,
    controller_from_args,
    load_model_from_args,
    progress_bar,
)
from spong_mj.cli.options import add_declared
from spong_mj.cli.parsing import parse_state
from spong_mj.core.errors import InputError
from spong_mj.viz.video import (
    DEFAULT_FPS,
    GL_HELP,
    Run,
    check_outputs,
    check_view,
    frame_times,
    headline,
    render,
    use_offscreen_gl,
)

# MuJoCo sets up its OpenGL platform when it is first imported: main() chooses it first, so the
# modules that import MuJoCo are imported inside the functions below.

DEFAULT_DURATION = 10.0  # [s] of simulated run shown, from the controller options


def prepare_gl() -> str | None:
    """Choose MUJOCO_GL and import MuJoCo under it; why rendering cannot work, or None.  A MUJOCO_GL
    that MuJoCo refuses is replaced by 'disable', so that the physics still imports and the rest of
    the input is checked first."""
    backend = use_offscreen_gl()
    problem = None if backend or not sys.platform.startswith("linux") else f"{GL_HELP}; neither library could be loaded"
    try:
        import mujoco  # noqa: F401
    except Exception as exc:  # a bad MUJOCO_GL (RuntimeError) or its library missing (PyOpenGL: AttributeError)
        problem = f"MuJoCo cannot use MUJOCO_GL={backend!r} ({type(exc).__name__}: {exc}); {GL_HELP}"
        os.environ["MUJOCO_GL"] = "disable"
        import mujoco  # noqa: F401
    return problem


# --- the runs shown ---------------------------------------------------------------------------------


def controller_runs(args, model, compare: dict | None, still: bool) -> list[Run]:
    """Simulate the controller options (and the --compare gains) on MuJoCo C up to the last frame."""
    from spong_mj.cli.simulate import summary
    from spong_mj.control.metrics import SuccessRule
    from spong_mj.engines.trajectory import simulate

    config = controller_from_args(args)
    configs = [config] + ([config.replace(**compare)] if compare else [])
    x0 = parse_state(args.x0)
    shown = 0.0 if still else args.duration or DEFAULT_DURATION
    duration = max(1, math.ceil((args.start + shown) / args.dt - 1e-9)) * args.dt
    check_run_memory("--start + --duration:", duration, args.dt)
    runs = []
    for c in configs:
        announce_run(model, c, x0, duration, args.dt)
        traj = simulate(model, c, x0, duration, args.dt, rule=SuccessRule())
        print(summary(traj))
        runs.append(Run.of(traj))
    return runs


def gain_values(text: str, names: Sequence[str], flag: str) -> dict[str, float]:
    """'V1,V2,...' -> {name: value}, one value per name."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != len(names):
        raise InputError(f"{flag} expects {len(names)} comma-separated values ({','.join(n.upper() for n in names)}),"
                         f" got {text!r}")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise InputError(f"{flag}: {text!r} is not {len(names)} numbers") from None
    if not all(math.isfinite(v) for v in values):
        raise InputError(f"{flag} must be finite numbers, got {text!r}")
    return dict(zip(names, values))


def law_gains(config, text: str) -> dict[str, float]:
    """--compare's values for the law's gains (kp, kd for pfl1; kp, kd, alpha for pfl2; k1, k2, k3)."""
    if not config.gain_names():
        raise InputError(f"--compare gives a second gain set, but controller {config.law!r} has no gains")
    return gain_values(text, config.gain_names(), "--compare")


def snap_to_grid(coords: dict[str, np.ndarray], wanted: dict[str, float], flag: str) -> tuple[tuple[int, ...], dict]:
    """Index and values of the grid cell nearest to `wanted`; refuses values outside the grid."""
    index, cell = [], {}
    for name, value in wanted.items():
        axis = np.asarray(coords[name], float)
        lo, hi = axis.min(), axis.max()
        if not (lo - 1e-9 * max(1.0, abs(lo)) <= value <= hi + 1e-9 * max(1.0, abs(hi))):
            raise InputError(f"{flag}: {name} = {value:g} is outside the map's {name} axis"
                             f" {lo:g}..{hi:g} ({len(axis)} values)")
        i = int(np.argmin(np.abs(axis - value)))
        index.append(i)
        cell[name] = float(axis[i])
    return tuple(index), cell


class MapReplay:
    """A gain map written by `python -m spong_mj.sweep`, its configuration and the models to re-simulate it on."""

    def __init__(self, path: str):
        from spong_mj.maps.analysis import gain_axis_names
        from spong_mj.maps.config import config_from_meta
        from spong_mj.maps.files import map_parts, open_map
        from spong_mj.model.mjcf import load_model

        self.path = path
        ds = open_map(path)
        if ds.attrs.get("kind") == "score map":
            raise InputError(f"--from-sweep replays the cells of a gain map; {path} is a score map (leaderboard"
                             " scores, their runs fixed by the leaderboard): give the cell's gains with --controller"
                             " and its gain flags instead")
        self.coords, self.arrays, self.meta = map_parts(ds)
        self.config = config_from_meta(self.meta)
        self.gain_names = gain_axis_names(ds)
        others = [k for k in self.coords if k not in self.gain_names]
        if others:
            raise InputError(f"--from-sweep replays gain cells; {path} also has axes {', '.join(others)}"
                             " (plant variations or noise seeds)")
        if self.config.obs_noise:
            raise InputError("--from-sweep re-simulates on MuJoCo C, which does not draw a map's observation noise"
                             " (jax.random)")
        c = self.config
        self.nominal = load_model(c.model, dict(c.set))
        self.plant = load_model(c.model, {**dict(c.set), **dict(c.plant_set)}) if c.plant_set else self.nominal

    def cell(self, text: str, flag: str) -> tuple[tuple[int, ...], dict[str, float]]:
        """Index and gains of the grid cell nearest to 'V1,V2,...': one value per gain axis of more than
        one value (an axis of one value is taken as it is), or one per gain axis."""
        varied = [n for n in self.gain_names if len(self.coords[n]) > 1]
        fixed = {n: float(self.coords[n][0]) for n in self.gain_names if n not in varied}
        n_values = len(text.split(","))
        if not fixed or (n_values == len(varied) and varied):
            wanted = {**gain_values(text, varied, flag), **fixed}  # a wrong count: gain_values says so
        elif n_values == len(self.gain_names):
            wanted = gain_values(text, self.gain_names, flag)  # every axis, its one value included
        else:
            given = ", ".join(f"{k} = {v:g}" for k, v in fixed.items())
            names = ",".join(n.upper() for n in self.gain_names)
            needed = (f"{len(varied)} comma-separated value{'s' if len(varied) > 1 else ''}"
                      f" ({','.join(n.upper() for n in varied)}), one per axis of more than one value" if varied
                      else f"{len(self.gain_names)} comma-separated values ({names})")
            raise InputError(f"{flag} expects {needed} (the map's axes of one value are taken as given: {given}),"
                             f" got {text!r}")
        return snap_to_grid(self.coords, {n: wanted[n] for n in self.gain_names}, flag)

    def run(self, index: tuple[int, ...], cell: dict[str, float], flag: str, text: str) -> Run:
        """Re-simulate a cell on MuJoCo C, printing its verdict from the map beside the new one."""
        from spong_mj.maps.analysis import simulate_cell, verdict_text

        print(f"{flag} {text}: grid cell {', '.join(f'{k} = {v:g}' for k, v in cell.items())} of {self.path}")
        traj = simulate_cell(self.config, cell, self.nominal)
        mapped = (self.arrays[k][index] for k in ("captured", "t_capture", "status", "final_error"))
        print(f"  map ({self.meta['engine']} engine, {self.meta['dtype']}): {verdict_text(*mapped)}")
        v = traj.verdict
        print(f"  re-simulated (MuJoCo C, float64): {verdict_text(v.captured, v.t_capture, v.status, v.final_error)}")
        return Run.of(traj)


def trajectory_run(args):
    """A trajectory file from `simulate --out` and the model to draw it with (--model, default the
    shipped one, carrying the run's own parameters)."""
    from spong_mj.maps.files import load_trajectory
    from spong_mj.model.mjcf import load_model

    arrays, meta = load_trajectory(args.trajectory)
    model = load_model(args.model, meta.get("params"))
    if len(arrays["t"]) < 2:
        raise InputError(f"{args.trajectory} holds fewer than two samples")
    x = np.stack([arrays[k] for k in ("q1", "q2", "dq1", "dq2")], axis=1)
    label = headline(meta.get("description", Path(args.trajectory).name))
    return model, Run(arrays["t"], x, arrays["tau"], arrays["mode"], arrays["energy"], label, meta.get("e_top"),
                      meta.get("params"))


# --- command line --------------------------------------------------------------------------------


def build_parser() -> Parser:
    p = Parser(prog="python -m spong_mj.render", description=__doc__.split("\n\n")[0].split(": ", 1)[1],
               epilog="From the controller options the run is simulated from t = 0 to --start + --duration."
                      " With --from-sweep or --trajectory the run is the map's or the file's: --start and --duration"
                      " pick the part shown (default: all of it), and the controller, simulation and model options"
                      " do not apply (except --model with --trajectory: the model drawn, given the run's parameters).")
    source = p.add_mutually_exclusive_group()
    source.add_argument("--from-sweep", metavar="FILE", help="a gain map from python -m spong_mj.sweep (.npz or .nc)")
    source.add_argument("--trajectory", metavar="FILE.npz", help="a run from python -m spong_mj.simulate --out")
    p.add_argument("--cell", metavar="KP,KD", help="with --from-sweep: the gain cell to replay, one value per gain"
                                                   " axis of the map with more than one value (KP,KD; KP,KD,ALPHA"
                                                   " for pfl2; an axis of one value is taken as it is); snapped to"
                                                   " the grid")
    p.add_argument("--compare", metavar="KP,KD",
                   help="a second panel with other gains (the law's: KP,KD; KP,KD,ALPHA for pfl2; K1,K2,K3 for"
                        " energy), or with --from-sweep a second cell")
    add_controller_args(p)
    add_run_args(p, duration=DEFAULT_DURATION)
    add_model_args(p)
    p.set_defaults(duration=None)  # replays default to the whole recorded run
    v = p.add_argument_group("video")  # as spong_mj.render declares them
    add_declared(v, render, only=("start", "width", "height"), defaults=True)
    add_declared(v, render, only=("fps",))  # None: not given (a PNG refuses it), DEFAULT_FPS
    add_declared(v, render, only=("camera",), defaults=True)
    v.add_argument("--out", metavar="FILE", help="FILE.mp4, FILE.gif, or FILE.png (one frame, at --start);"
                                                 " default runs/<controller or input name>.mp4")
    v.add_argument("--gif", action="store_true", help="also write the video as GIF, beside --out")
    v.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def simulation_options_given(args, keep: Sequence[str]) -> list[str]:
    """The controller, simulation and model options given other values than their defaults."""
    reference = argparse.ArgumentParser()
    add_controller_args(reference)
    add_run_args(reference, duration=DEFAULT_DURATION)
    add_model_args(reference)
    return [a.option_strings[0] for a in reference._actions
            if a.option_strings and a.dest not in keep and a.dest != "help" and getattr(args, a.dest) != a.default]


def default_out(args) -> Path:
    if args.from_sweep:
        cells = "_vs_".join(c.replace(",", "_") for c in (args.cell, args.compare) if c)
        name = f"{Path(args.from_sweep).stem}_{cells}"
    elif args.trajectory:
        name = Path(args.trajectory).stem
    else:
        name = args.controller + ("_compare" if args.compare else "")
    return Path("runs") / f"{name}.mp4"


def check_args(args) -> list[Path]:
    """Refuse what can be refused before any work; the output paths."""
    if args.cell and not args.from_sweep:
        raise InputError("--cell picks a cell of --from-sweep FILE")
    if args.from_sweep and not args.cell:
        raise InputError("--from-sweep needs --cell (one value per gain axis of the map, e.g. --cell 40,8)")
    if args.trajectory and args.compare:
        raise InputError("--compare needs a controller or --from-sweep, not --trajectory")
    if args.from_sweep or args.trajectory:
        given = simulation_options_given(args, keep=("duration", "model") if args.trajectory else ("duration",))
        if given:
            source = "--from-sweep" if args.from_sweep else "--trajectory"
            raise InputError(f"{', '.join(given)}: not used with {source}, whose file fixes the run")
    out = Path(args.out or default_out(args))
    if args.gif and out.suffix.lower() != ".mp4":
        raise InputError(f"--gif writes a GIF beside an .mp4 --out; --out {out} is {'a GIF already' if out.suffix.lower() == '.gif' else 'not a video'}")
    if out.suffix.lower() == ".png" and args.fps is not None:
        raise InputError(f"--fps {args.fps:g}: a PNG is one frame (at --start); --fps is for an .mp4 or .gif --out")
    args.fps = DEFAULT_FPS if args.fps is None else args.fps
    gif = [out.with_suffix(".gif")] if args.gif else []
    return check_outputs([out] + gif, args.width, args.height)


def main(argv: Sequence[str] | None = None) -> int:
    gl_problem = prepare_gl()  # first: before anything imports MuJoCo
    args = build_parser().parse_args(argv)
    outputs = check_args(args)
    if gl_problem:
        raise InputError(gl_problem)
    still = all(p.suffix == ".png" for p in outputs)
    if args.from_sweep:
        replay = MapReplay(args.from_sweep)
        model = replay.plant
        check_view(model, args.width, args.height, args.camera)
        asked = [(text, flag) for text, flag in ((args.cell, "--cell"), (args.compare, "--compare")) if text]
        cells = [replay.cell(text, flag) for text, flag in asked]
        runs = [replay.run(*cell, flag, text) for cell, (text, flag) in zip(cells, asked)]
    elif args.trajectory:
        model, run_ = trajectory_run(args)
        check_view(model, args.width, args.height, args.camera)
        runs = [run_]
    else:
        model = load_model_from_args(args)
        check_view(model, args.width, args.height, args.camera)
        compare = law_gains(controller_from_args(args), args.compare) if args.compare else None
        runs = controller_runs(args, model, compare, still)
    times = frame_times(runs, args.start, args.duration, args.fps, still)
    bar, close = progress_bar("render", not args.no_progress, unit="frame")
    try:
        render(runs, out=outputs, width=args.width, height=args.height, fps=args.fps, camera=args.camera,
               start=args.start, duration=args.duration, model=model, progress=bar)
    finally:
        close()
    duration = len(times) / args.fps
    for path in outputs:
        what = f"frame at t = {times[0]:g} s" if path.suffix == ".png" else f"{len(times)} frames, {duration:g} s"
        print(f"wrote {path} ({what}, {args.width * len(runs)} x {args.height}, camera {args.camera!r})")
    return 0
