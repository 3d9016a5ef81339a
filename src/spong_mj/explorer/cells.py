"""A clicked cell, run again: MuJoCo C re-simulates it with the map's own configuration (from its metadata) and
renders its video off-screen, each on a worker thread of its own, with bounded queues and caches."""

from __future__ import annotations

import base64
import collections
import concurrent.futures
import dataclasses
import tempfile
import threading
from pathlib import Path
from typing import Mapping

import numpy as np

from spong_mj.core.errors import InputError
from spong_mj.explorer.views import Map, cell_record, cell_values, check_index

MAX_PLOT_SAMPLES = 2000  # samples of a run sent to the page (every k-th of the run's: 10 ms apart in a 20 s run)
VIDEO_SIZE = (320, 240)  # a preview: `python -m spong_mj.render --from-sweep MAP --cell ...` draws the full one
VIDEO_FPS = 15.0
MAX_PENDING_RUNS = 4  # simulations queued or running, over every page of the server
MAX_PENDING_VIDEOS = 2
CACHED_RUNS = 64
CACHED_VIDEOS = 16


@dataclasses.dataclass(frozen=True)
class CellRun:
    """A re-simulated cell: its map and indices, axis values, the map's values there, the run's samples (every
    `stride`-th; t [s], q1, q2 [rad], tau [N m], energy [J], mode) and both verdicts in words."""

    map: str
    index: tuple[int, ...]
    cell: dict[str, float]
    values: dict[str, float]
    samples: dict[str, np.ndarray]
    map_verdict: str
    run_verdict: str
    t_capture: float
    trajectory: object = dataclasses.field(repr=False, compare=False)


def refusal(m: Map) -> str | None:
    """Why cells of a map cannot be re-simulated on MuJoCo C (None: they can)."""
    if m.score_map:
        return ("a score map's cells are the leaderboard's runs: `python -m spong_mj.score` with the cell's gains"
                " scores one")
    config = m.attrs.get("config", {})
    if config.get("obs_noise"):
        return "this map's observation noise is drawn by jax.random, which MuJoCo C does not draw"
    return None


class CellRunner:
    """Runs of the served maps' cells on MuJoCo C, one at a time, at most MAX_PENDING_RUNS queued; their videos
    on a second thread.  Results are cached by (map, cell)."""

    def __init__(self, maps: list[Map], *, video: bool = True):
        self.maps = {m.name: m for m in maps}
        self.video_enabled = video
        self._runs = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="spong_mj-run")
        self._videos = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="spong_mj-video")
        self._lock = threading.Lock()
        self._pending = {"run": 0, "video": 0}
        self._cache: collections.OrderedDict = collections.OrderedDict()
        self._video_cache: collections.OrderedDict = collections.OrderedDict()
        self._configs: dict[str, object] = {}
        self._primed = False

    def prime(self) -> None:
        """Once: on the run thread, build each map's configuration and run the first cell of the first map that
        runs (its modules imported, MuJoCo C's loop set up, the run cached), so that the first click does not
        wait for them.  The server calls it once a page is shown (Bokeh's DocumentReady), so that it does not
        compete with building and sending the first page (about 0.6 s on the 2-core CPU: MuJoCo, the law's programs,
        the C loop's library; no JAX)."""
        if not self._primed:
            self._primed = True
            self._runs.submit(self._prime, True)

    def _prime(self, warm: bool = False) -> None:
        from spong_mj.maps.config import config_from_meta

        for name, m in self.maps.items():
            if refusal(m) is None and name not in self._configs:
                self._configs[name] = config_from_meta(m.attrs)
        if warm and self._configs:
            name = next(iter(self._configs))
            self.run(name, {a: 0 for a in self.maps[name].axes})

    def close(self) -> None:
        self._runs.shutdown(wait=False, cancel_futures=True)
        self._videos.shutdown(wait=False, cancel_futures=True)

    def _submit(self, kind: str, pool, fn, *args) -> concurrent.futures.Future:
        with self._lock:
            if self._pending[kind] >= (MAX_PENDING_RUNS if kind == "run" else MAX_PENDING_VIDEOS):
                raise InputError(f"busy: {self._pending[kind]} {kind}s in flight; click again in a moment")
            self._pending[kind] += 1

        def job():
            try:
                return fn(*args)
            finally:
                with self._lock:
                    self._pending[kind] -= 1

        return pool.submit(job)

    def submit_run(self, name: str, index: Mapping[str, int]) -> concurrent.futures.Future:
        """A future of the CellRun of a cell (indices per axis); InputError where the map's cells cannot run,
        the cell is outside the map or too many runs are in flight."""
        m = self.maps.get(name)
        if m is None:
            raise InputError(f"explore: no map named {name!r} is served")
        why = refusal(m)
        if why:
            raise InputError(why)
        index = check_index(m, index)
        return self._submit("run", self._runs, self.run, name, index)

    def run(self, name: str, index: Mapping[str, int]) -> CellRun:
        """Re-simulate a cell now (on the calling thread), or return the cached run."""
        m = self.maps[name]
        key = (name, tuple(index[a] for a in m.axes))
        with self._lock:
            if key in self._cache:
                self._cache.move_to_end(key)
                return self._cache[key]
        from spong_mj.maps.analysis import simulate_cell, verdict_text  # MuJoCo: not before the first run

        if name not in self._configs:
            self._prime()
        cell = cell_values(m, index)
        traj = simulate_cell(self._configs[name], cell)
        stride = max(1, -(-len(traj.t) // MAX_PLOT_SAMPLES))
        samples = {"t": traj.t, "q1": traj.q1, "q2": traj.q2, "tau": traj.tau, "energy": traj.energy,
                   "mode": traj.mode.astype(float)}
        samples = {k: np.asarray(v, float)[::stride] for k, v in samples.items()}
        values = cell_record(m, index)
        meta = m.attrs
        mapped = verdict_text(values.get("captured", 0), values.get("t_capture", np.nan), values.get("status", 0),
                              values.get("final_error", np.nan))
        v = traj.verdict
        result = CellRun(name, key[1], cell, values, samples, f"map ({meta['engine']} engine, {meta['dtype']}): {mapped}",
                         f"MuJoCo C (float64): {verdict_text(v.captured, v.t_capture, v.status, v.final_error)}",
                         float(v.t_capture), traj)
        with self._lock:
            self._cache[key] = result
            while len(self._cache) > CACHED_RUNS:
                self._cache.popitem(last=False)
        return result

    def submit_video(self, run: CellRun) -> concurrent.futures.Future:
        """A future of the run's MP4 as a data: URL (off-screen, VIDEO_SIZE at VIDEO_FPS); InputError when videos
        are off or too many are in flight."""
        if not self.video_enabled:
            raise InputError("videos are off (video=False)")
        return self._submit("video", self._videos, self.video, run)

    def video(self, run: CellRun) -> str:
        key = (run.map, run.index)
        with self._lock:
            if key in self._video_cache:
                return self._video_cache[key]
        from spong_mj.viz.video import render

        with tempfile.TemporaryDirectory(prefix="spong_mj-explore-") as folder:
            path = render(run.trajectory, out=Path(folder) / "cell.mp4", width=VIDEO_SIZE[0], height=VIDEO_SIZE[1],
                          fps=VIDEO_FPS)
            url = "data:video/mp4;base64," + base64.b64encode(path.read_bytes()).decode()
        with self._lock:
            self._video_cache[key] = url
            while len(self._video_cache) > CACHED_VIDEOS:
                self._video_cache.popitem(last=False)
        return url
