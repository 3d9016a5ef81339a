"""Off-screen videos of closed-loop runs: MuJoCo's Renderer, a tip trace and a text overlay, as frames or files.

    from spong_mj.viz import video
    video.use_offscreen_gl()  # first: MuJoCo sets up its OpenGL platform when it is first imported
    from spong_mj.engines.trajectory import simulate
    ...
    frames = video.render(traj)  # (n, 480, 640, 3) uint8
    video.render([traj, other], out="renders/compare.mp4")  # side by side

Frame k shows the state at t = start + k / fps (the nearest physics sample), with a fading
trace of the tip and the time, mode, torque and energy burnt into the pixels.  MuJoCo, PIL (and
JAX) are imported where they are used, so that importing this module changes nothing (and costs the
explorer's start nothing) and `use_offscreen_gl()` can still come first.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import functools
import os
import re
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Iterator, Sequence

import numpy as np

from spong_mj.core.errors import InputError
from spong_mj.core.files import atomic_path, check_writable
from spong_mj.core.options import Option, declare

if TYPE_CHECKING:
    import mujoco
    from PIL import ImageFont

    from spong_mj.engines.trajectory import Trajectory
    from spong_mj.model.mjcf import AcrobotModel

GL_LIBRARIES = {"egl": ("libEGL.so.1",), "osmesa": ("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so")}
GL_HELP = ("off-screen rendering needs libEGL (Debian packages libegl1 and libgl1-mesa-dri; MUJOCO_GL=egl)"
           " or libOSMesa (Debian package libosmesa6; MUJOCO_GL=osmesa)")
OUTPUT_SUFFIXES = (".mp4", ".gif", ".png")
DEFAULT_FPS = 30.0  # frames per second of a video
TRACE_SECONDS = 1.0  # how far back the tip trace reaches
TRACE_SEGMENTS = 60
TRACE_RADIUS = 0.025  # [m]
TRACE_DEPTH = 0.15  # [m] behind the links (+y, away from the cameras)
TRACE_RGBA = np.array([0.42, 0.30, 0.95, 0.85], dtype=np.float32)  # violet: not the magenta of the tip
MODE_TEXT = {False: ("swing-up", (255, 196, 110)), True: ("balance (LQR)", (140, 235, 150))}
DIVERGED_TEXT = ("diverged", (255, 110, 110))


def use_offscreen_gl(environ=os.environ, load: Callable[[str], object] = ctypes.CDLL) -> str | None:
    """Choose MUJOCO_GL for off-screen rendering: the user's value, else egl, else osmesa (the first
    whose library loads; written into environ), else None.  Off Linux, the user's value or None
    (MuJoCo's choice).

    Call it before mujoco is first imported: MuJoCo sets up its OpenGL platform then, once per process.
    """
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


# --- what a video shows --------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Run:
    """A run to draw: samples at uniform times t [s] (at least two), states x (n, 4) in paper
    coordinates, elbow torque tau [N m], supervisor mode, total energy [J]; a label, the upright
    energy and the plant's parameters (AcrobotParams.as_dict(); None: the model's own)."""

    t: np.ndarray
    x: np.ndarray
    tau: np.ndarray
    mode: np.ndarray
    energy: np.ndarray
    label: str
    e_top: float | None
    params: dict | None = None

    @property
    def step(self) -> float:
        return float(self.t[1] - self.t[0])

    @classmethod
    def of(cls, traj: Trajectory) -> Run:
        return cls(traj.t, traj.x, traj.tau, traj.mode, traj.energy, headline(traj.meta["description"]),
                   traj.meta["e_top"], traj.meta["params"])

    def index(self, times: np.ndarray) -> np.ndarray:
        """The nearest sample to each time."""
        return np.clip(np.rint((times - self.t[0]) / self.step), 0, len(self.t) - 1).astype(int)


def headline(description: str) -> str:
    """The controller and its gains from a run's description: 'Sigma1 (non-collocated PFL): kp = 40, kd = 8;
    LQR on capture ...' -> 'Sigma1: kp = 40, kd = 8'."""
    return re.sub(r" \([^)]*\)", "", description.split(";")[0])


def frame_times(runs: Sequence[Run], start: float, duration: float | None, fps: float, still: bool) -> np.ndarray:
    """t = start + k / fps for the frames shown (one for a still; duration None: to the end), within the runs."""
    end, step = min(r.t[-1] for r in runs), min(r.step for r in runs)
    if still:
        if start > end + 0.5 * step:
            raise InputError(f"start {start:g} s is past the end of the run ({end:g} s)", options=("start",))
        return np.array([start])
    if start >= end:
        raise InputError(f"start {start:g} s is not before the end of the run ({end:g} s)", options=("start",))
    duration = duration or end - start
    if start + duration > end + 0.5 * step:
        raise InputError(f"start + duration = {start + duration:g} s goes past the end of the run ({end:g} s)",
                         options=("start", "duration"))
    if fps * step > 1 + 1e-9:
        raise InputError(f"fps {fps:g} exceeds the run's sample rate ({1 / step:g} Hz)", options=("fps",))
    return start + np.arange(max(1, round(duration * fps))) / fps


def check_view(model: AcrobotModel, width: int, height: int, camera: str) -> None:
    """Refuse a camera the model lacks or a size beyond its off-screen buffer."""
    import mujoco

    cameras = [mujoco.mj_id2name(model.mj, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.mj.ncam)]
    if camera not in cameras:
        raise InputError(f"camera {camera!r} unknown; the model's cameras: {', '.join(cameras)}", options=("camera",))
    buffer = model.mj.vis.global_
    if width > buffer.offwidth or height > buffer.offheight:
        raise InputError(f"width x height {width} x {height} exceeds MuJoCo's off-screen buffer of"
                         f" {buffer.offwidth} x {buffer.offheight} (the model's <visual><global offwidth offheight>)",
                         options=("width", "height"))


def check_outputs(paths: Sequence[str | Path], width: int, height: int) -> list[Path]:
    """The output paths (.mp4, .gif, .png), refused before any work if they cannot be written."""
    paths = [check_writable(p, OUTPUT_SUFFIXES) for p in paths]
    if any(p.suffix == ".mp4" for p in paths) and (width % 2 or height % 2):
        raise InputError(f"MP4 (H.264) needs an even width and height, got {width} x {height}",
                         options=("width", "height"))
    return paths


# --- drawing ----------------------------------------------------------------------------------------


class Painter:
    """Draws a run's frames: MuJoCo's off-screen Renderer, the tip trace, the text overlay."""

    def __init__(self, model: AcrobotModel, width: int, height: int, camera: str):
        import mujoco

        from spong_mj.model.mjcf import TIP_SITE

        self.model, self.camera = model, camera
        try:
            self.renderer = mujoco.Renderer(model.mj, height, width)
        except Exception as exc:  # the GL platforms raise various types (RuntimeError, GLError, AttributeError)
            detail = " ".join(str(exc).split()) or type(exc).__name__
            raise InputError(f"cannot open an off-screen OpenGL context with"
                             f" MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r} ({detail}); {GL_HELP}") from None
        self.data = mujoco.MjData(model.mj)
        self.tip = mujoco.mj_name2id(model.mj, mujoco.mjtObj.mjOBJ_SITE, TIP_SITE)
        self.font = font_of_size(max(8, round(height / 30)))

    def close(self) -> None:
        self.renderer.close()

    def tip_positions(self, run: Run) -> np.ndarray:
        """World position (n, 3) of the tip site at every sample of the run."""
        import mujoco

        from spong_mj.model.coords import paper_to_mujoco

        qpos, _ = paper_to_mujoco(run.x)
        tips = np.empty((len(qpos), 3))
        for i, q in enumerate(qpos):
            self.data.qpos[:] = q
            mujoco.mj_kinematics(self.model.mj, self.data)
            tips[i] = self.data.site_xpos[self.tip]
        return tips

    def frame(self, run: Run, tips: np.ndarray, i: int) -> np.ndarray:
        """The (height, width, 3) uint8 image of sample i."""
        from spong_mj.engines.mjx_terms import set_state

        set_state(self.model.mj, self.data, run.x[i])
        self.renderer.update_scene(self.data, self.camera)
        reach = round(TRACE_SECONDS / run.step)
        trail = np.unique(np.clip(i - np.rint(np.linspace(reach, 0, TRACE_SEGMENTS + 1)).astype(int), 0, None))
        add_trace(self.renderer.scene, tips[trail] + [0.0, TRACE_DEPTH, 0.0])
        image = self.renderer.render()
        return self.overlay(image, run, i)

    def overlay(self, image: np.ndarray, run: Run, i: int) -> np.ndarray:
        """Time, mode, torque and energy in a box at the top left; the run's label at the bottom left."""
        from PIL import Image, ImageDraw

        from spong_mj.control.supervisor import BALANCE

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

    def side_by_side(self, runs: Sequence[Run], times: np.ndarray,
                     progress: Callable[[int, int], None] | None = None) -> Iterator[np.ndarray]:
        """The frames at `times`, one panel per run left to right, a dark line between panels."""
        panels = [(r, self.tip_positions(r), r.index(times)) for r in runs]
        width = self.renderer.width
        for k in range(len(times)):
            frame = np.concatenate([self.frame(r, tips, int(idx[k])) for r, tips, idx in panels], axis=1)
            for j in range(1, len(panels)):
                frame[:, j * width - 1:j * width + 1] = 30
            yield frame
            if progress:
                progress(k + 1, len(times))


@functools.lru_cache
def font_of_size(size: int) -> ImageFont.FreeTypeFont:
    from PIL import ImageFont

    return ImageFont.load_default(size=size)


def add_trace(scene: mujoco.MjvScene, points: np.ndarray) -> None:
    """A polyline of cylinders through points (oldest first), fading in towards the newest."""
    import mujoco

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
    import imageio_ffmpeg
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
    from PIL import Image

    with atomic_path(path) as tmp:
        Image.fromarray(first[0]).save(tmp, format="PNG")


def write(paths: Sequence[Path], frames: Iterator[np.ndarray], shape: tuple[int, int], fps: float) -> None:
    """Every frame into every file (a PNG keeps the first)."""
    with contextlib.ExitStack() as stack:
        sinks = [stack.enter_context(png_writer(p) if p.suffix == ".png" else video_writer(p, shape, fps))
                 for p in paths]
        for frame in frames:
            for add_image in sinks:
                add_image(frame)


# --- the public function ---------------------------------------------------------------------------


@declare(
    start=Option("time of the first frame", unit="s", minimum=0),
    width=Option("pixels, per panel", kind="whole", minimum=1),
    height=Option("pixels", kind="whole", minimum=1),
    fps=Option("frames per second of video", minimum=0, strict=True, default_text=f"{DEFAULT_FPS:g}"),
    camera=Option("a camera of the model: side, or close (the upper half)", kind="text"),
)
def render(runs: Trajectory | Run | Sequence[Trajectory | Run], *, out: str | Path | Sequence[str | Path] | None = None,
           width: int = 640, height: int = 480, fps: float = DEFAULT_FPS, camera: str = "side", start: float = 0.0,
           duration: float | None = None, model: AcrobotModel | None = None,
           progress: Callable[[int, int], None] | None = None) -> np.ndarray | Path | list[Path]:
    """Draw one run, or several side by side (width x height each), at t = start + k / fps for
    `duration` s (None: to the end of the shortest run).

    runs: `Trajectory` or `Run` objects.  out None: returns the frames, an (n, height,
    len(runs) * width, 3) uint8 array.  out a path (.mp4, .gif, or .png: the one frame at start)
    or a list of them: writes each (atomically) and returns the path(s).  model: the model drawn
    (default: the shipped one with the first run's parameters).  progress(done, total) is called
    after each frame.  Raises InputError where the input is refused or no off-screen OpenGL
    context can be opened (see `use_offscreen_gl`).
    """
    runs = list(runs) if isinstance(runs, (list, tuple)) else [runs]
    from spong_mj.engines.trajectory import Trajectory

    for r in runs:
        if not isinstance(r, (Run, Trajectory)):
            raise InputError(f"render draws Trajectory (from simulate) or Run objects, got {r!r:.60}")
    runs = [r if isinstance(r, Run) else Run.of(r) for r in runs]
    if not runs:
        raise InputError("render needs at least one run")
    if not (width > 0 and height > 0 and fps > 0):
        raise InputError(f"width, height and fps must be > 0, got {width}, {height}, {fps}")
    one_path = isinstance(out, (str, os.PathLike))
    paths = None if out is None else check_outputs([out] if one_path else out, width, height)
    if model is None:
        from spong_mj.model.mjcf import load_model

        model = load_model(None, runs[0].params)
    check_view(model, width, height, camera)
    times = frame_times(runs, start, duration, fps, still=bool(paths) and all(p.suffix == ".png" for p in paths))
    painter = Painter(model, width, height, camera)
    try:
        frames = painter.side_by_side(runs, times, progress)
        if paths is None:
            video = np.empty((len(times), height, width * len(runs), 3), np.uint8)
            for k, frame in enumerate(frames):
                video[k] = frame
            return video
        write(paths, frames, (height, width * len(runs)), fps)
    finally:
        painter.close()
    return paths[0] if one_path else paths
