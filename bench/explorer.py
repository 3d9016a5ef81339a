"""The map explorer's speed: from the command to an interactive page (the heatmap's cells in a headless Chromium),
a click's answer (a 20 s rollout re-simulated on MuJoCo C and shown), and a big map's first view and zoom; beside
the baseline of drawing the same map's PNG (`plot_map`) in the same run.

    .venv/bin/python bench/explorer.py [--rounds 6] [--big 4096] [--clicks 5] [--against OTHER/src]

The 256 x 256 page is started `--rounds` times in one browser (the first is the browser's first page, reported
apart), `--clicks` cells clicked in each; the big map's page twice; `--against` runs another checkout's explorer
(its `src` first on PYTHONPATH, e.g. a git worktree of the commit before) alternately with this one's, each figure
printed for both.  Needs Debian's chromium and
chromium-driver (as the browser tests).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).parents[1]
sys.path.insert(0, str(ROOT / "tests" / "explorer"))
from browser import chromium, click_cell, image, wait_for  # noqa: E402

# resolves once the heatmap holds its cells, checked every animation frame in the page (so the time excludes
# WebDriver's polling and the transfer of the cells, which `image` reads afterwards)
HEATMAP_SHOWN = """const done = arguments[arguments.length - 1];
const check = () => {
  const doc = window.Bokeh && Bokeh.documents[0], m = doc && doc.get_model_by_name('heatmap-image');
  if (m && m.data_source.data.image.length) done(true); else requestAnimationFrame(check);
};
check();"""
# the page's time of the mouse's click and of the runs' text changing (the run shown), in ms
WATCH_CLICKS = """window._clicked = null; window._answered = null;
document.addEventListener('pointerdown', () => { window._clicked = performance.now(); }, true);
const runs = Bokeh.documents[0].get_model_by_name('runs');
runs.connect(runs.properties.text.change, () => { window._answered = performance.now(); });"""


def page_time(driver, path: Path, src: str | None) -> tuple[float, float, subprocess.Popen]:
    """(s from the command's start to its URL line, s to the heatmap's cells in the browser, the process); src: the
    checkout's `src` to run (None: this one's)."""
    env = dict(os.environ, PYTHONPATH=src) if src else None
    with tempfile.TemporaryFile("w+") as errors:  # a file, not a pipe: the server's log cannot fill it and stall it
        start = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-m", "spong_mj.explore", str(path), "--no-video"],
                                stdout=subprocess.PIPE, stderr=errors, text=True, cwd=ROOT, env=env)
        try:
            found = re.search(r"at (\S+) \(", proc.stdout.readline())
            listening = time.perf_counter() - start
            if not found:
                stop(proc)
                errors.seek(0)
                raise SystemExit(f"the explorer did not start (exit {proc.returncode}): {errors.read()[-2000:]}")
            driver.set_script_timeout(120)
            driver.get(found.group(1))
            driver.execute_async_script(HEATMAP_SHOWN)
        except BaseException:
            stop(proc)
            raise
    return listening, time.perf_counter() - start, proc


def stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def spread(values: list[float]) -> str:
    return f"median {statistics.median(values):.2f} s ({min(values):.2f}-{max(values):.2f} s, {len(values)} rounds)"


def clicks(driver, ds, n: int) -> list[float]:
    """Click n cells of the shown 256 x 256 map, one after the other: each one's time to its run shown."""
    kp, kd = ds["kp"].values, ds["kd"].values
    rng = np.random.default_rng(0)
    assert len(image(driver)[1]) == ds["t_capture"].size  # every cell came
    driver.execute_script(WATCH_CLICKS)
    answers = []
    for _ in range(n):
        i, j = rng.integers(0, len(kp) // 2), rng.integers(0, len(kd) // 2)  # the lower left: no legend there
        driver.execute_script("window._clicked = null; window._answered = null;")
        click_cell(driver, float(kd[j]), float(kp[i]))  # cells 1.5 px wide: the one under the pixel
        wait_for(driver, "return window._answered !== null && window._model('runs').text.includes('(float64)');", 60)
        clicked, answered = driver.execute_script("return [window._clicked, window._answered];")
        answers.append((answered - clicked) / 1000)
    return answers


def big_map(driver, path: Path, src: str | None) -> str:
    """The big map's page: its time to the coarsened heatmap, then a zoom's to its finer cells."""
    listening, ready, proc = page_time(driver, path, src)
    try:
        cells = len(image(driver)[1])  # read after the timing
        t = time.perf_counter()
        driver.execute_script("""const f = Bokeh.documents[0].get_model_by_name('heatmap-figure');
f.x_range.setv({start: 5.0, end: 5.5}); f.y_range.setv({start: 20.0, end: 21.0});
f.trigger_event(new (Bokeh.require('core/bokeh_events').RangesUpdate)(5.0, 5.5, 20.0, 21.0));""")
        wait_for(driver, "return window._model('heatmap-image').data_source.data.image[0].shape[0] < 200;", 60)
        zoom = time.perf_counter() - t
    finally:
        stop(proc)
    return (f"command to listening {listening:.2f} s, to the coarsened heatmap in the browser {ready:.2f} s ({cells}"
            f" cells sent); a zoom to the finer cells shown {zoom:.2f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=6, help="starts of the 256 x 256 page (default 6)")
    parser.add_argument("--big", type=int, default=4096, help="side of the synthetic big map (default 4096; 0: none)")
    parser.add_argument("--clicks", type=int, default=5, help="cells clicked (default 5)")
    parser.add_argument("--against", metavar="SRC", help="another checkout's src folder, run alternately")
    args = parser.parse_args()
    from spong_mj.maps.files import map_dataset, open_map, save_map
    from spong_mj.viz.plots import plot_map

    versions = {"this checkout": None} | ({f"against {args.against}": args.against} if args.against else {})
    driver = chromium()
    folder = Path(tempfile.mkdtemp(prefix="spong_mj-bench-explorer-"))
    try:
        large = ROOT / "sweeps" / "large_pfl1_h100.npz"  # 256 x 256
        ds = open_map(large)
        t = time.perf_counter()
        plot_map(ds, folder / "large.png")
        print(f"baseline: plot_map of the 256 x 256 map (in process, map open): {time.perf_counter() - t:.2f} s")
        times = {name: [] for name in versions}
        answers = {name: [] for name in versions}
        for k in range(max(1, args.rounds)):
            for name, src in (versions.items() if k % 2 == 0 else reversed(versions.items())):
                listening, ready, proc = page_time(driver, large, src)
                try:
                    if k == 0 and name == next(iter(versions)):
                        print(f"256 x 256 map, {name}, the browser's first page: command to listening"
                              f" {listening:.2f} s, to the heatmap's cells in the browser {ready:.2f} s")
                    else:
                        times[name].append((listening, ready))
                    if args.clicks:
                        answers[name].append(clicks(driver, ds, args.clicks))
                finally:
                    stop(proc)
        for name, pairs in times.items():
            if pairs:
                print(f"256 x 256 map, {name}: command to listening {spread([p[0] for p in pairs])}; to the heatmap's"
                      f" cells in the browser {spread([p[1] for p in pairs])}")
            if answers[name]:
                later = [a for run in answers[name] for a in run[1:]]
                print(f"clicks, {name} (20 s rollouts on MuJoCo C, the page's clock from the mouse's press to the"
                      f" runs' text): the first of each page, right after it appeared (the server's warm-up may still"
                      f" run), {spread([run[0] for run in answers[name]])}"
                      + (f"; the others: median {statistics.median(later):.2f} s, max {max(later):.2f} s ({len(later)})"
                         if later else ""))
        if not args.big:
            return
        n = args.big
        rng = np.random.default_rng(0)
        captured = rng.random((n, n)) < 0.5
        arrays = {"captured": captured, "t_capture": np.where(captured, 5.0, np.nan).astype(np.float32),
                  "final_error": rng.random((n, n)).astype(np.float32),
                  "peak_torque": rng.random((n, n)).astype(np.float32),
                  "peak_energy": rng.random((n, n)).astype(np.float32),
                  "n_captures": captured.astype(np.int32), "status": np.zeros((n, n), np.int32)}
        big = map_dataset({"kp": np.linspace(4, 48, n), "kd": np.linspace(1, 15, n)}, arrays, dict(ds.attrs))
        save_map(big, folder / "big.npz")
        t = time.perf_counter()
        plot_map(big, folder / "big.png")
        print(f"baseline: plot_map of the {n} x {n} map (in process, map open): {time.perf_counter() - t:.2f} s")
        for k in range(2):
            for name, src in (versions.items() if k % 2 == 0 else reversed(versions.items())):
                print(f"{n} x {n} map, {name}: {big_map(driver, folder / 'big.npz', src)}")
    finally:
        driver.quit()
        shutil.rmtree(folder, ignore_errors=True)  # the big map's file: hundreds of MB


if __name__ == "__main__":
    main()
