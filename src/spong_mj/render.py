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
import contextlib
import ctypes
import dataclasses
import functools
import math
import os
import re
import sys
from pathlib import Path
from typing import Callable, Iterator, Sequence

GL_LIBRARIES = {"egl": ("libEGL.so.1",), "osmesa": ("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so")}


def select_gl_backend(environ=os.environ, load: Callable[[str], object] = ctypes.CDLL) -> str | None:
    """MUJOCO_GL for off-screen rendering: the user's value, else egl, else osmesa (the first whose
    library loads; written into environ), else None.  Off Linux, the user's value or None (MuJoCo's choice)."""
    if environ.get("MUJOCO_GL") or not sys.platform.startswith("linux"):
        return environ.get("MUJOCO_GL")
    for backend, libraries in GL_LIBRARIES.items():
        for library in libraries:
            try:
                load(library)
            except OSError:
                continue
            environ["MUJOCO_GL"] = backend
            return backend
    return None


GL_HELP = ("off-screen rendering needs libEGL (Debian packages libegl1 and libgl1-mesa-dri; MUJOCO_GL=egl)"
           " or libOSMesa (Debian package libosmesa6; MUJOCO_GL=osmesa)")

# MuJoCo sets up its OpenGL platform when it is first imported: choose before that.
GL_BACKEND = select_gl_backend()
GL_ERROR = None if GL_BACKEND or not sys.platform.startswith("linux") else f"{GL_HELP}; neither library could be loaded"
try:
    import mujoco
except Exception as exc:  # a bad MUJOCO_GL (RuntimeError) or its library missing (PyOpenGL: AttributeError)
    GL_ERROR = f"MuJoCo cannot use MUJOCO_GL={GL_BACKEND!r} ({type(exc).__name__}: {exc}); {GL_HELP}"
    os.environ["MUJOCO_GL"] = "disable"  # the physics still imports; main() refuses to render
    import mujoco

import imageio_ffmpeg  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image, ImageDraw, ImageFont  # noqa: E402
from tqdm import tqdm  # noqa: E402

from spong_mj.batch import GAIN_AXES  # noqa: E402
from spong_mj.cli import (Parser, add_controller_args, add_model_args, add_run_args, controller_from_args,  # noqa: E402
                          load_model_from_args, nonnegative_float, positive_float, positive_int, run)
from spong_mj.controllers import BALANCE, ControllerConfig  # noqa: E402
from spong_mj.coords import paper_to_mujoco, parse_state  # noqa: E402
from spong_mj.metrics import DIVERGED, SuccessRule  # noqa: E402
from spong_mj.model import TIP_SITE, AcrobotModel, load_model, set_state  # noqa: E402
from spong_mj.errors import InputError  # noqa: E402
from spong_mj.results import atomic_path, check_writable, load_map, load_trajectory  # noqa: E402
from spong_mj.rollout import Trajectory, simulate  # noqa: E402
from spong_mj.simulate import summary  # noqa: E402
from spong_mj.sweep import config_from_meta, simulate_cell  # noqa: E402

DEFAULT_DURATION = 10.0  # [s] of simulated run shown, from the controller options
OUTPUT_SUFFIXES = (".mp4", ".gif", ".png")
TRACE_SECONDS = 1.0  # how far back the tip trace reaches
TRACE_SEGMENTS = 60
TRACE_RADIUS = 0.025  # [m]
TRACE_DEPTH = 0.15  # [m] behind the links (+y, away from the cameras)
TRACE_RGBA = np.array([0.42, 0.30, 0.95, 0.85], dtype=np.float32)  # violet: not the magenta of the tip
MODE_TEXT = {False: ("swing-up", (255, 196, 110)), True: ("balance (LQR)", (140, 235, 150))}
DIVERGED_TEXT = ("diverged", (255, 110, 110))


# --- what a video shows --------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Run:
    """A run to draw: samples at uniform times t [s] (at least two), states x (n, 4) in paper
    coordinates, elbow torque tau [N m], supervisor mode, total energy [J]; a label and the upright energy."""

    t: np.ndarray
    x: np.ndarray
    tau: np.ndarray
    mode: np.ndarray
    energy: np.ndarray
    label: str
    e_top: float | None

    @property
    def step(self) -> float:
        return float(self.t[1] - self.t[0])

    @classmethod
    def of(cls, traj: Trajectory) -> "Run":
        return cls(traj.t, traj.x, traj.tau, traj.mode, traj.energy, headline(traj.meta["description"]),
                   traj.meta["e_top"])

    def index(self, times: np.ndarray) -> np.ndarray:
        """The nearest sample to each time."""
        return np.clip(np.rint((times - self.t[0]) / self.step), 0, len(self.t) - 1).astype(int)


def headline(description: str) -> str:
    """The controller and its gains from a run's description: 'Sigma1 (non-collocated PFL): kp = 40, kd = 8;
    LQR on capture ...' -> 'Sigma1: kp = 40, kd = 8'."""
    return re.sub(r" \([^)]*\)", "", description.split(";")[0])


def controller_runs(args, model: AcrobotModel, compare: dict | None, still: bool) -> list[Run]:
    """Simulate the controller options (and the --compare gains) on MuJoCo C up to the last frame."""
    config = controller_from_args(args)
    configs = [config] + ([config.replace(**compare)] if compare else [])
    x0 = parse_state(args.x0)
    shown = 0.0 if still else args.duration or DEFAULT_DURATION
    duration = max(1, math.ceil((args.start + shown) / args.dt - 1e-9)) * args.dt
    runs = []
    for c in configs:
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


def law_gains(config: ControllerConfig, text: str) -> dict[str, float]:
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


def verdict_text(captured, t_capture, status, final_error) -> str:
    if int(status) == DIVERGED:
        return "diverged"
    if bool(captured):
        return f"captured at t = {float(t_capture):.3f} s"
    return f"not captured (final angle error {float(final_error):.3g} rad)"


class MapReplay:
    """A gain map written by `python -m spong_mj.sweep`, its configuration and the models to re-simulate it on."""

    def __init__(self, path: str):
        self.path = path
        self.coords, self.arrays, self.meta = load_map(path)
        self.config = config_from_meta(self.meta)
        self.gain_names = [k for k in self.coords if k in GAIN_AXES]
        others = [k for k in self.coords if k not in GAIN_AXES]
        if others:
            raise InputError(f"--from-sweep replays gain cells; {path} also has axes {', '.join(others)}"
                             " (plant variations or noise seeds)")
        if self.config.obs_noise or self.config.delay:
            raise InputError("--from-sweep re-simulates on MuJoCo C, which has no observation noise or delay here")
        c = self.config
        self.nominal = load_model(c.model, dict(c.set))
        self.plant = load_model(c.model, {**dict(c.set), **dict(c.plant_set)}) if c.plant_set else self.nominal

    def cell(self, text: str, flag: str) -> tuple[tuple[int, ...], dict[str, float]]:
        """Index and gains of the grid cell nearest to 'V1,V2,...' (one value per gain axis)."""
        return snap_to_grid(self.coords, gain_values(text, self.gain_names, flag), flag)

    def run(self, index: tuple[int, ...], cell: dict[str, float], flag: str, text: str) -> Run:
        """Re-simulate a cell on MuJoCo C, printing its verdict from the map beside the new one."""
        print(f"{flag} {text}: grid cell {', '.join(f'{k} = {v:g}' for k, v in cell.items())} of {self.path}")
        traj = simulate_cell(self.config, cell, self.nominal)
        mapped = (self.arrays[k][index] for k in ("captured", "t_capture", "status", "final_error"))
        print(f"  map ({self.meta['engine']} engine, {self.meta['dtype']}): {verdict_text(*mapped)}")
        v = traj.verdict
        print(f"  re-simulated (MuJoCo C, float64): {verdict_text(v.captured, v.t_capture, v.status, v.final_error)}")
        return Run.of(traj)


def trajectory_run(args) -> tuple[AcrobotModel, Run]:
    """A trajectory file from `simulate --out`, drawn with the model (--model, default the shipped one)
    carrying the run's own parameters."""
    arrays, meta = load_trajectory(args.trajectory)
    model = load_model(args.model, meta.get("params"))
    if len(arrays["t"]) < 2:
        raise InputError(f"{args.trajectory} holds fewer than two samples")
    x = np.stack([arrays[k] for k in ("q1", "q2", "dq1", "dq2")], axis=1)
    label = headline(meta.get("description", Path(args.trajectory).name))
    return model, Run(arrays["t"], x, arrays["tau"], arrays["mode"], arrays["energy"], label, meta.get("e_top"))


# --- drawing ----------------------------------------------------------------------------------------


def open_renderer(model: AcrobotModel, width: int, height: int) -> mujoco.Renderer:
    try:
        return mujoco.Renderer(model.mj, height, width)
    except Exception as exc:  # the GL platforms raise various types (RuntimeError, GLError, AttributeError)
        detail = " ".join(str(exc).split()) or type(exc).__name__
        raise InputError(f"cannot open an off-screen OpenGL context with MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}"
                         f" ({detail}); {GL_HELP}") from None


class Painter:
    """Draws a run's frames: MuJoCo's off-screen Renderer, the tip trace, the text overlay."""

    def __init__(self, model: AcrobotModel, width: int, height: int, camera: str):
        self.model, self.camera = model, camera
        self.renderer = open_renderer(model, width, height)
        self.data = mujoco.MjData(model.mj)
        self.tip = mujoco.mj_name2id(model.mj, mujoco.mjtObj.mjOBJ_SITE, TIP_SITE)
        self.font = font_of_size(max(8, round(height / 30)))

    def close(self) -> None:
        self.renderer.close()

    def tip_positions(self, run: Run) -> np.ndarray:
        """World position (n, 3) of the tip site at every sample of the run."""
        qpos, _ = paper_to_mujoco(run.x)
        tips = np.empty((len(qpos), 3))
        for i, q in enumerate(qpos):
            self.data.qpos[:] = q
            mujoco.mj_kinematics(self.model.mj, self.data)
            tips[i] = self.data.site_xpos[self.tip]
        return tips

    def frame(self, run: Run, tips: np.ndarray, i: int) -> np.ndarray:
        """The (height, width, 3) uint8 image of sample i."""
        set_state(self.model.mj, self.data, run.x[i])
        self.renderer.update_scene(self.data, self.camera)
        reach = round(TRACE_SECONDS / run.step)
        trail = np.unique(np.clip(i - np.rint(np.linspace(reach, 0, TRACE_SEGMENTS + 1)).astype(int), 0, None))
        add_trace(self.renderer.scene, tips[trail] + [0.0, TRACE_DEPTH, 0.0])
        image = self.renderer.render()
        return self.overlay(image, run, i)

    def overlay(self, image: np.ndarray, run: Run, i: int) -> np.ndarray:
        """Time, mode, torque and energy in a box at the top left; the run's label at the bottom left."""
        img = Image.fromarray(image)
        draw = ImageDraw.Draw(img, "RGBA")
        size = self.font.size
        pad, gap = max(2, size // 3), round(size * 1.25)
        mode, mode_color = MODE_TEXT[int(run.mode[i]) == BALANCE] if np.all(np.isfinite(run.x[i])) else DIVERGED_TEXT
        white = (255, 255, 255)
        lines = [(f"t = {run.t[i]:6.2f} s", white), (mode, mode_color),
                 (f"tau = {run.tau[i]:+7.1f} N m", white), (f"E = {run.energy[i]:+7.2f} J", white)]
        width = max(draw.textlength(text, font=self.font) for text, _ in lines)
        draw.rectangle([0, 0, width + 2 * pad, len(lines) * gap + 2 * pad], fill=(16, 18, 24, 170))
        for k, (text, color) in enumerate(lines):
            draw.text((pad, pad + k * gap), text, font=self.font, fill=color)
        label = run.label + (f"   (upright E = {run.e_top:.2f} J)" if run.e_top is not None else "")
        room = (img.width - 2 * pad) / draw.textlength(label, font=self.font)
        font = self.font if room >= 1 else font_of_size(max(6, int(size * room)))  # shrink to fit a narrow panel
        bottom = img.height - gap - pad
        draw.rectangle([0, bottom - pad, draw.textlength(label, font=font) + 2 * pad, img.height],
                       fill=(16, 18, 24, 150))
        draw.text((pad, bottom), label, font=font, fill=white)
        return np.asarray(img)


@functools.lru_cache
def font_of_size(size: int) -> ImageFont.FreeTypeFont:
    return ImageFont.load_default(size=size)


def add_trace(scene: mujoco.MjvScene, points: np.ndarray) -> None:
    """A polyline of cylinders through points (oldest first), fading in towards the newest."""
    n = len(points) - 1
    for k in range(n):
        a, b = points[k], points[k + 1]
        length = np.linalg.norm(b - a)
        if scene.ngeom >= scene.maxgeom or not np.isfinite(length) or length < 1e-6:
            continue
        rgba = TRACE_RGBA * np.array([1, 1, 1, (k + 1) / n], dtype=np.float32)
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CYLINDER, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba)
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CYLINDER, TRACE_RADIUS, a, b)
        geom.emission = 0.3
        scene.ngeom += 1


# --- writing ---------------------------------------------------------------------------------------


@contextlib.contextmanager
def video_writer(path: Path, shape: tuple[int, int], fps: float) -> Iterator[Callable[[np.ndarray], None]]:
    """add_image(frame) for an MP4 (H.264) or GIF written through mediapy, renamed onto path when complete."""
    import mediapy  # here: it imports matplotlib, which refused input need not wait for

    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
    with atomic_path(path) as tmp:
        codec = "gif" if path.suffix == ".gif" else "h264"
        with mediapy.VideoWriter(tmp, shape, fps=fps, codec=codec) as writer:
            yield writer.add_image


@contextlib.contextmanager
def png_writer(path: Path) -> Iterator[Callable[[np.ndarray], None]]:
    """add_image(frame) that keeps the first frame and writes it as PNG."""
    first: list[np.ndarray] = []

    def add_image(frame: np.ndarray) -> None:
        if not first:
            first.append(frame)

    yield add_image
    with atomic_path(path) as tmp:
        Image.fromarray(first[0]).save(tmp, format="PNG")


def write(outputs: Sequence[Path], frames: Iterator[np.ndarray], shape: tuple[int, int], fps: float) -> None:
    with contextlib.ExitStack() as stack:
        sinks = [stack.enter_context(png_writer(p) if p.suffix == ".png" else video_writer(p, shape, fps))
                 for p in outputs]
        for frame in frames:
            for add_image in sinks:
                add_image(frame)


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
                                                   " axis of the map (KP,KD,ALPHA for pfl2); snapped to the grid")
    p.add_argument("--compare", metavar="KP,KD",
                   help="a second panel with other gains (the law's: KP,KD; KP,KD,ALPHA for pfl2; K1,K2,K3 for"
                        " energy), or with --from-sweep a second cell")
    add_controller_args(p)
    add_run_args(p, duration=DEFAULT_DURATION)
    add_model_args(p)
    p.set_defaults(duration=None)  # replays default to the whole recorded run
    v = p.add_argument_group("video")
    v.add_argument("--start", type=nonnegative_float, default=0.0, help="time of the first frame [s] (default 0)")
    v.add_argument("--width", type=positive_int, default=640, help="pixels, per panel (default 640)")
    v.add_argument("--height", type=positive_int, default=480, help="pixels (default 480)")
    v.add_argument("--fps", type=positive_float, default=30.0, help="frames per second of video (default 30)")
    v.add_argument("--camera", default="side", help="a camera of the model: side (default), or close (the upper half)")
    v.add_argument("--out", metavar="FILE", help="FILE.mp4, FILE.gif, or FILE.png (one frame, at --start);"
                                                 " default renders/<controller or input name>.mp4")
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
    return Path("renders") / f"{name}.mp4"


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
    out = check_writable(args.out or default_out(args), OUTPUT_SUFFIXES)
    outputs = [out] + ([out.with_suffix(".gif")] if args.gif and out.suffix != ".gif" else [])
    if out.suffix == ".mp4" and (args.width % 2 or args.height % 2):
        raise InputError(f"MP4 (H.264) needs an even --width and --height, got {args.width} x {args.height}")
    if GL_ERROR:
        raise InputError(GL_ERROR)
    return outputs


def check_view(model: AcrobotModel, args) -> None:
    cameras = [mujoco.mj_id2name(model.mj, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.mj.ncam)]
    if args.camera not in cameras:
        raise InputError(f"--camera {args.camera!r} unknown; the model's cameras: {', '.join(cameras)}")
    buffer = model.mj.vis.global_
    if args.width > buffer.offwidth or args.height > buffer.offheight:
        raise InputError(f"--width x --height {args.width} x {args.height} exceeds MuJoCo's off-screen buffer of"
                         f" {buffer.offwidth} x {buffer.offheight} (the model's <visual><global offwidth offheight>)")


def frame_times(runs: Sequence[Run], args, still: bool) -> np.ndarray:
    """t = start + k / fps for the frames shown (one for a still), within the runs."""
    end, step = min(r.t[-1] for r in runs), min(r.step for r in runs)
    if still:
        if args.start > end + 0.5 * step:
            raise InputError(f"--start {args.start:g} s is past the end of the run ({end:g} s)")
        return np.array([args.start])
    if args.start >= end:
        raise InputError(f"--start {args.start:g} s is not before the end of the run ({end:g} s)")
    duration = args.duration or end - args.start
    if args.start + duration > end + 0.5 * step:
        raise InputError(f"--start + --duration = {args.start + duration:g} s goes past the end of the run ({end:g} s)")
    if args.fps * step > 1 + 1e-9:
        raise InputError(f"--fps {args.fps:g} exceeds the run's sample rate ({1 / step:g} Hz)")
    return args.start + np.arange(max(1, round(duration * args.fps))) / args.fps


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    outputs = check_args(args)
    still = all(p.suffix == ".png" for p in outputs)
    if args.from_sweep:
        replay = MapReplay(args.from_sweep)
        model = replay.plant
        check_view(model, args)
        asked = [(text, flag) for text, flag in ((args.cell, "--cell"), (args.compare, "--compare")) if text]
        cells = [replay.cell(text, flag) for text, flag in asked]
        runs = [replay.run(*cell, flag, text) for cell, (text, flag) in zip(cells, asked)]
    elif args.trajectory:
        model, run_ = trajectory_run(args)
        check_view(model, args)
        runs = [run_]
    else:
        model = load_model_from_args(args)
        check_view(model, args)
        compare = law_gains(controller_from_args(args), args.compare) if args.compare else None
        runs = controller_runs(args, model, compare, still)
    times = frame_times(runs, args, still)
    painter = Painter(model, args.width, args.height, args.camera)
    try:
        panels = [(r, painter.tip_positions(r), r.index(times)) for r in runs]

        def frames() -> Iterator[np.ndarray]:
            for k in tqdm(range(len(times)), desc="render", unit="frame", file=sys.stderr, disable=args.no_progress):
                frame = np.concatenate([painter.frame(r, tips, int(idx[k])) for r, tips, idx in panels], axis=1)
                for j in range(1, len(panels)):  # a dark line between panels
                    frame[:, j * args.width - 1:j * args.width + 1] = 30
                yield frame

        write(outputs, frames(), (args.height, args.width * len(runs)), args.fps)
    finally:
        painter.close()
    duration = len(times) / args.fps
    for path in outputs:
        what = f"frame at t = {times[0]:g} s" if path.suffix == ".png" else f"{len(times)} frames, {duration:g} s"
        print(f"wrote {path} ({what}, {args.width * len(runs)} x {args.height}, camera {args.camera!r})")
    return 0


if __name__ == "__main__":
    raise SystemExit(run("spong_mj.render", main))
