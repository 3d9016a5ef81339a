"""The map explorer's speed: from the command to an interactive page (the heatmap's cells in a headless Chromium),
a click's answer (a 20 s rollout re-simulated on MuJoCo C and shown), and a big map's first view and zoom; beside
the baseline of drawing the same map's PNG (`plot_map`) in the same run.

    .venv/bin/python bench/explorer.py [--big 4096] [--clicks 5]

Prints one line per figure; needs Debian's chromium and chromium-driver (as the browser tests).
"""

from __future__ import annotations

import argparse
import re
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


def page_time(driver, path: Path, *extra: str) -> tuple[float, float, subprocess.Popen, str]:
    """(s from the command's start to its URL line, s to the heatmap's cells in the browser, process, url)."""
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "spong_mj.explore", str(path), *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True, cwd=ROOT)
    url = re.search(r"at (\S+) \(", proc.stdout.readline()).group(1)
    listening = time.perf_counter() - start
    driver.set_script_timeout(120)
    driver.get(url)
    driver.execute_async_script(HEATMAP_SHOWN)
    return listening, time.perf_counter() - start, proc, url


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--big", type=int, default=4096, help="side of the synthetic big map (default 4096; 0: none)")
    parser.add_argument("--clicks", type=int, default=5, help="cells clicked (default 5)")
    args = parser.parse_args()
    from spong_mj.maps.files import map_dataset, open_map, save_map
    from spong_mj.viz.plots import plot_map

    driver = chromium()
    folder = Path(tempfile.mkdtemp(prefix="spong_mj-bench-explorer-"))
    try:
        large = ROOT / "sweeps" / "large_pfl1_h100.npz"  # 256 x 256
        ds = open_map(large)
        t = time.perf_counter()
        plot_map(ds, folder / "large.png")
        print(f"baseline: plot_map of the 256 x 256 map (in process, map open): {time.perf_counter() - t:.2f} s")
        listening, ready, proc, url = page_time(driver, large, "--no-video")
        print(f"256 x 256 map: command to listening {listening:.2f} s, to the heatmap's cells in the browser"
              f" {ready:.2f} s")
        kp, kd = ds["kp"].values, ds["kd"].values
        rng = np.random.default_rng(0)
        assert len(image(driver)[1]) == ds["t_capture"].size  # every cell came
        driver.execute_script(WATCH_CLICKS)
        answers = []
        for _ in range(args.clicks):
            i, j = rng.integers(0, len(kp) // 2), rng.integers(0, len(kd) // 2)  # the lower left: no legend there
            driver.execute_script("window._clicked = null; window._answered = null;")
            click_cell(driver, float(kd[j]), float(kp[i]))  # cells 1.5 px wide: the one under the pixel
            wait_for(driver, "return window._answered !== null && window._model('runs').text.includes('(float64)');", 60)
            clicked, answered = driver.execute_script("return [window._clicked, window._answered];")
            answers.append((answered - clicked) / 1000)
        later = answers[1:] or answers
        print(f"click to the run shown (20 s rollout on MuJoCo C; the page's clock from the mouse's press to the runs'"
              f" text): the first, right after the page appeared (the server's warm-up still running),"
              f" {answers[0]:.2f} s; the next {len(later)}: median {np.median(later):.2f} s, max {max(later):.2f} s")
        proc.terminate()
        proc.wait(30)

        n = args.big
        if not n:
            return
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
        listening, ready, proc, url = page_time(driver, folder / "big.npz", "--no-video")
        cells = len(image(driver)[1])  # read after the timing
        print(f"{n} x {n} map: command to listening {listening:.2f} s, to the coarsened heatmap in the browser"
              f" {ready:.2f} s ({cells} cells sent)")
        t = time.perf_counter()
        driver.execute_script("""const f = Bokeh.documents[0].get_model_by_name('heatmap-figure');
f.x_range.setv({start: 5.0, end: 5.5}); f.y_range.setv({start: 20.0, end: 21.0});
f.trigger_event(new (Bokeh.require('core/bokeh_events').RangesUpdate)(5.0, 5.5, 20.0, 21.0));""")
        wait_for(driver, "return window._model('heatmap-image').data_source.data.image[0].shape[0] < 200;", 60)
        print(f"{n} x {n} map: zoom to the finer cells shown {time.perf_counter() - t:.2f} s")
        proc.terminate()
        proc.wait(30)
    finally:
        driver.quit()


if __name__ == "__main__":
    main()
