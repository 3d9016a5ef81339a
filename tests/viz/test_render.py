"""`python -m spong_mj.render` and `spong_mj.viz.video`: tiny off-screen renders read back frame by frame, and refused input.

The renders run as subprocesses: MuJoCo picks its OpenGL platform when first imported,
and this test process has imported it already (conftest) without MUJOCO_GL.
"""

import os
import subprocess
import sys
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest
from PIL import Image

from spong_mj.control.supervisor import ControllerConfig
from spong_mj.engines.trajectory import simulate

sys.path.insert(0, str(Path(__file__).parents[1]))
from commands import run_command  # noqa: E402

W, H, FPS, DURATION = 160, 120, 30, 2.0
SMALL = ["--width", str(W), "--height", str(H), "--fps", str(FPS), "--no-progress"]


def render(*args, cwd=None) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-m", "spong_mj.render", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd)
    assert proc.returncode == 0, proc.stderr
    return proc


def read_frames(path, width, height) -> np.ndarray:
    """(n, height, width, 3) uint8, decoded by the imageio-ffmpeg binary (mediapy 1.2.7's reader
    passes -vsync, which that FFmpeg no longer accepts)."""
    raw = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-i", str(path), "-f", "rawvideo",
                          "-pix_fmt", "rgb24", "-"], capture_output=True, check=True).stdout
    return np.frombuffer(raw, np.uint8).reshape(-1, height, width, 3)


def tip_column(frame: np.ndarray) -> float:
    """Mean image column of the magenta tip (NaN where it is not seen); the trace is violet (B > R)."""
    r, g, b = (frame[..., c].astype(int) for c in range(3))
    cols = np.nonzero((r > 150) & (g < 110) & (b > 90) & (r > b + 10))[1]
    return cols.mean() if len(cols) else np.nan


@pytest.fixture(scope="module")
def pfl1_video(tmp_path_factory):
    out = tmp_path_factory.mktemp("render") / "pfl1.mp4"
    proc = render("--controller", "pfl1", "--duration", DURATION, *SMALL, "--gif", "--out", out)
    return out, proc


@pytest.fixture(scope="module")
def pfl1_trajectory(tmp_path_factory):
    from spong_mj.cli.simulate import main

    out = tmp_path_factory.mktemp("trajectory") / "pfl1.npz"
    assert main(["--controller", "pfl1", "--duration", str(DURATION), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def tiny_map(tmp_path_factory):
    from spong_mj.cli.sweep import main

    out = tmp_path_factory.mktemp("map") / "tiny.npz"
    assert main(["--engine", "analytic", "--kp", "30:40:2", "--kd", "6:8:2", "--duration", "2", "--window", "0.5",
                 "--no-progress", "--out", str(out)]) == 0
    return out


def test_help(command):
    proc = command("render", "--help")
    assert proc.returncode == 0
    for flag in ("--controller", "--kp", "--from-sweep", "--cell", "--trajectory", "--compare", "--width", "--height",
                 "--fps", "--camera", "--duration", "--start", "--out", "--gif"):
        assert flag in proc.stdout


@pytest.mark.slow
def test_video_has_fps_times_duration_frames_that_move(pfl1_video):
    out, proc = pfl1_video
    assert f"wrote {out} (60 frames, 2 s, {W} x {H}, camera 'side')" in proc.stdout
    frames = read_frames(out, W, H)
    assert abs(len(frames) - FPS * DURATION) <= 1
    assert min(f.std() for f in frames) > 20  # not blank
    # the Acrobot swings up during the first 1.5 s: every frame differs from the one before
    change = np.abs(np.diff(frames[: int(1.5 * FPS)].astype(int), axis=0)).mean(axis=(1, 2, 3))
    assert change.min() > 0.05, change
    gif = out.with_suffix(".gif")
    assert gif.is_file() and abs(len(read_frames(gif, W, H)) - FPS * DURATION) <= 1


@pytest.mark.slow
def test_rendered_tip_follows_the_trajectory(pfl1_video, model):
    """Camera 'side' looks along +y, x to the right: the tip's column follows x = l1 cos q1 + l2 cos(q1 + q2)."""
    frames = read_frames(pfl1_video[0], W, H)
    traj = simulate(model, ControllerConfig.for_law("pfl1"), [-np.pi / 2 + 0.1, 0, 0, 0], DURATION)
    k = np.rint(np.arange(len(frames)) / FPS / 1e-3).astype(int)  # frame k shows t = k / fps
    p = model.params
    x_tip = p.l1 * np.cos(traj.q1[k]) + p.l2 * np.cos(traj.q1[k] + traj.q2[k])
    cols = np.array([tip_column(f) for f in frames])
    seen = ~np.isnan(cols)
    assert seen.sum() > len(frames) / 2
    assert np.corrcoef(cols[seen], x_tip[seen])[0, 1] > 0.99
    pairs = [(a, b) for a, b in zip(range(len(frames) - 1), range(1, len(frames)))
             if seen[a] and seen[b] and abs(x_tip[b] - x_tip[a]) > 0.15]
    assert len(pairs) >= 10
    for a, b in pairs:
        assert np.sign(cols[b] - cols[a]) == np.sign(x_tip[b] - x_tip[a]), (a, b, cols[a], cols[b])


@pytest.mark.slow
def test_trajectory_replay_draws_the_same_frames(pfl1_trajectory, pfl1_video, tmp_path):
    out = tmp_path / "replay.mp4"
    render("--trajectory", pfl1_trajectory, *SMALL, "--out", out)
    replay, direct = read_frames(out, W, H), read_frames(pfl1_video[0], W, H)
    assert replay.shape == direct.shape
    assert np.abs(replay.astype(int) - direct).mean() < 1.0


@pytest.mark.slow
def test_png_is_the_frame_at_start(pfl1_video, tmp_path):
    out = tmp_path / "still.png"
    render("--controller", "pfl1", "--start", 0.5, *[a for a in SMALL if a not in ("--fps", str(FPS))], "--out", out)
    still = np.asarray(Image.open(out).convert("RGB"))
    assert still.shape == (H, W, 3)
    frames = read_frames(pfl1_video[0], W, H)
    error = [np.abs(still.astype(int) - f).mean() for f in frames]
    assert int(np.argmin(error)) == round(0.5 * FPS) and min(error) < 3


@pytest.mark.slow
def test_from_sweep_replays_cells_side_by_side(tiny_map, tmp_path):
    out = tmp_path / "cells.mp4"
    proc = render("--from-sweep", tiny_map, "--cell", "31,6.4", "--compare", "40,8", "--width", W, "--height", H,
                  "--fps", 10, "--no-progress", "--out", out)
    lines = proc.stdout.splitlines()
    assert f"--cell 31,6.4: grid cell kp = 30, kd = 6 of {tiny_map}" in lines
    assert f"--compare 40,8: grid cell kp = 40, kd = 8 of {tiny_map}" in lines
    assert sum(line.startswith("  map (analytic engine, float32): ") for line in lines) == 2
    assert sum(line.startswith("  re-simulated (MuJoCo C, float64): ") for line in lines) == 2
    frames = read_frames(out, 2 * W, H)
    assert abs(len(frames) - 10 * 2.0) <= 1  # the map's runs are 2 s long
    left, right = frames[10, :, :W].astype(int), frames[10, :, W:].astype(int)
    assert np.abs(left - right).mean() > 1  # two different gain sets


def test_gl_backend_choice(monkeypatch):
    from spong_mj.viz import video as module

    def loads(*ok):
        def load(name):
            if name not in ok:
                raise OSError(name)
        return load

    monkeypatch.setattr(module.sys, "platform", "linux")
    env = {"MUJOCO_GL": "osmesa"}
    assert module.use_offscreen_gl(env, loads()) == "osmesa"  # the user's choice stands
    for ok, expected in ((("libEGL.so.1", "libOSMesa.so.8"), "egl"), (("libOSMesa.so.8",), "osmesa"), ((), None)):
        env = {}
        assert module.use_offscreen_gl(env, loads(*ok)) == expected
        assert env.get("MUJOCO_GL") == expected
    for name in ("libEGL", "libOSMesa", "libegl1", "libosmesa6"):
        assert name in module.GL_HELP


@pytest.mark.slow
def test_library_render_returns_the_frames(pfl1_video, tmp_path):
    """video.render(traj) with out=None: fps x duration frames (n, h, w, 3) uint8, the command's frames
    of the same run; two runs side by side."""
    script = f"""
import sys
import numpy as np
from spong_mj.viz import video
video.use_offscreen_gl()
from spong_mj.control.supervisor import ControllerConfig
from spong_mj.model.mjcf import load_model
from spong_mj.engines.trajectory import simulate

traj = simulate(load_model(), ControllerConfig.for_law("pfl1"), [-np.pi / 2 + 0.1, 0, 0, 0], 0.5)
frames = video.render(traj, width={W}, height={H}, fps={FPS})
pair = video.render([traj, traj], width={W}, height={H}, fps={FPS}, start=0.2, duration=0.1)
np.savez(sys.argv[1], frames=frames, pair=pair)
"""
    out = tmp_path / "frames.npz"
    proc = subprocess.run([sys.executable, "-c", script, str(out)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    frames, pair = np.load(out)["frames"], np.load(out)["pair"]
    assert frames.shape == (FPS // 2, H, W, 3) and frames.dtype == np.uint8
    assert min(f.std() for f in frames) > 20
    assert np.abs(frames.astype(int) - read_frames(pfl1_video[0], W, H)[:len(frames)]).mean() < 3  # H.264's loss
    assert pair.shape == (3, H, 2 * W, 3) and pair.dtype == np.uint8
    assert np.array_equal(pair[0, :, :W - 1], frames[6, :, :W - 1])  # t = 0.2 s, left of the dividing line


@pytest.mark.slow
def test_importing_video_changes_no_environment():
    """Not even MUJOCO_GL, where it is unset: use_offscreen_gl() does that, when called."""
    script = """
import os, sys
before = dict(os.environ)
import spong_mj.viz.video
print(dict(os.environ) == before, "mujoco" in sys.modules)
"""
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["True", "False"]  # and MuJoCo not imported yet: use_offscreen_gl() can come first


@pytest.mark.slow
def test_unusable_mujoco_gl_is_refused_in_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "spong_mj.render", "--out", str(tmp_path / "x.mp4")],
                          capture_output=True, text=True, env={**os.environ, "MUJOCO_GL": "bogus"})
    assert proc.returncode == 2
    assert "MuJoCo cannot use MUJOCO_GL='bogus' (RuntimeError: invalid value" in proc.stderr
    assert "libegl1" in proc.stderr and "libosmesa6" in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not any(tmp_path.iterdir())


BAD_INPUT = {
    "camera": (["--camera", "top"], "--camera 'top' unknown; the model's cameras: side, close"),
    "width-zero": (["--width", "0"], "argument --width: '0' must be a whole number > 0"),
    "height-negative": (["--height", "-4"], "argument --height: '-4' must be a whole number > 0"),
    "width-huge": (["--width", "100000"], "exceeds MuJoCo's off-screen buffer of 1280 x 960"),
    "height-above-buffer": (["--height", "962"], "exceeds MuJoCo's off-screen buffer of 1280 x 960"),
    "width-odd": (["--width", "161"], "MP4 (H.264) needs an even --width and --height"),
    "fps-zero": (["--fps", "0"], "argument --fps: '0' must be a finite number > 0"),
    "trajectory-missing": (["--trajectory", "missing.npz"], "file not found: missing.npz"),
    "trajectory-with-gains": (["--trajectory", "{trajectory}", "--kp", "3"], "--kp: not used with --trajectory"),
    "sweep-missing": (["--from-sweep", "missing.npz", "--cell", "30,6"], "file not found: missing.npz"),
    "sweep-without-cell": (["--from-sweep", "{map}"], "--from-sweep needs --cell"),
    "cell-outside": (["--from-sweep", "{map}", "--cell", "50,6"], "kp = 50 is outside the map's kp axis 30..40"),
    "cell-too-few": (["--from-sweep", "{map}", "--cell", "30"], "--cell expects 2 comma-separated values (KP,KD)"),
    "compare-count": (["--compare", "20"], "--compare expects 2 comma-separated values (KP,KD)"),
    "gif-beside-a-frame": (["--gif", "--out", "x.png"], "--gif writes a GIF beside an .mp4 --out; --out x.png is not"),
    "fps-to-a-frame": (["--fps", "10", "--out", "x.png"], "--fps 10: a PNG is one frame (at --start)"),
}


@pytest.fixture(scope="module")
def refused(tiny_map, pfl1_trajectory, tmp_path_factory):
    """Every BAD_INPUT case, each as `python -m spong_mj.render` runs it, in this process (refused before
    any rendering: test_unusable_mujoco_gl_is_refused_in_one_line runs the command's process)."""
    cwd = tmp_path_factory.mktemp("refused")
    files = {"map": str(tiny_map), "trajectory": str(pfl1_trajectory)}
    return cwd, {case: run_command("render", "--duration", "0.1", *(a.format(**files) for a in args), cwd=cwd)
                 for case, (args, _) in BAD_INPUT.items()}


@pytest.mark.parametrize("case", BAD_INPUT)
def test_bad_input_is_refused_in_one_line(refused, case):
    proc, message = refused[1][case], BAD_INPUT[case][1]
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_refused_input_writes_no_file(refused):
    cwd = refused[0]
    assert [p for p in cwd.rglob("*") if p.is_file()] == []
