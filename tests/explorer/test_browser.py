"""The explorer in a real browser (headless Chromium): `python -m spong_mj.explore` on the committed default map,
its heatmap holding the map's cells, a click on a captured cell running it on MuJoCo C (the page shows the map's
time to capture and MuJoCo C's, equal to a run of the same cell here) and playing its video, the variable
switched, the view's URL reopened; the static file opened with no server."""

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from browser import choose, chromium, click_cell, image, wait_for

from spong_mj.explorer.views import as_map, plane
from spong_mj.maps.analysis import simulate_cell
from spong_mj.maps.config import config_from_meta
from spong_mj.maps.files import open_map

pytestmark = pytest.mark.slow
ROOT = Path(__file__).parents[2]
MAP = ROOT / "sweeps" / "reference" / "default_pfl1.npz"


@pytest.fixture(scope="module")
def served():
    """The command serving the default map on a free port: (url, process)."""
    env = {**os.environ, "SPONG_MJ_HOST_DEVICES": "off"}
    proc = subprocess.Popen([sys.executable, "-m", "spong_mj.explore", str(MAP)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)
    line = proc.stdout.readline()
    match = re.search(r"at (http://127\.0\.0\.1:\d+/) \(Ctrl-C to stop\)", line)
    assert match, (line, proc.stderr.read() if proc.poll() is not None else "")
    yield match.group(1), proc
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0 and err.strip().splitlines()[-1] == "spong_mj.explore: stopped", err


@pytest.fixture(scope="module")
def browser():
    driver = chromium()
    yield driver
    driver.quit()


def same_cells(shown, values: np.ndarray) -> None:
    shape, cells = shown
    assert tuple(shape) == values.shape
    got = np.array([np.nan if v is None else v for v in cells], float).reshape(values.shape)
    np.testing.assert_allclose(got, values.astype(np.float32), rtol=0, atol=0, equal_nan=True)


def test_the_page_shows_the_maps_cells_and_a_click_runs_a_captured_cell(served, browser):
    url, _ = served
    m = as_map(MAP)
    browser.get(url)
    same_cells(image(browser), plane(m, "t_capture", {})[2])
    # the documented gains' cell (kp 40, kd 8): captured in the map
    ikp, ikd = int(np.flatnonzero(m.coords("kp") == 40.0)[0]), int(np.flatnonzero(m.coords("kd") == 8.0)[0])
    ds = open_map(MAP)
    assert bool(ds["captured"].values[ikp, ikd])
    click_cell(browser, 8.0, 40.0)
    text = wait_for(browser, "const t = window._model('runs').text; return t.includes('MuJoCo C (float64)') ? t : null;", 120)
    mapped = float(re.search(r"map \(mjx engine, float32\): captured at t = ([\d.]+) s", text).group(1))
    assert mapped == pytest.approx(float(ds["t_capture"].values[ikp, ikd]), abs=5e-4)  # printed to 1 ms
    run = simulate_cell(config_from_meta(ds.attrs), {"kp": 40.0, "kd": 8.0})
    shown = float(re.search(r"MuJoCo C \(float64\): captured at t = ([\d.]+) s", text).group(1))
    assert shown == pytest.approx(float(run.verdict.t_capture), abs=5e-4)
    # the time plots hold that run's samples
    t, q1 = wait_for(browser, """const lines = window._model('trace-angles').renderers;
const d = lines[0].data_source.data; return d.t.length ? [Array.from(d.t), Array.from(d.q1)] : null;""")
    stride = round(t[1] / 1e-3)
    np.testing.assert_allclose(q1, run.q1[::stride][:len(q1)], rtol=1e-12)
    # its video plays: decoded frames > 0
    frames = wait_for(browser, """const v = window._find('video'); if (!v) return null;
v.play(); const q = v.getVideoPlaybackQuality(); return q.totalVideoFrames > 0 ? q.totalVideoFrames : null;""", 300)
    assert frames > 0
    if os.environ.get("SPONG_MJ_SCREENSHOT"):  # the docs' picture: SPONG_MJ_SCREENSHOT=docs/explorer.png
        browser.save_screenshot(os.environ["SPONG_MJ_SCREENSHOT"])


def test_the_variable_switches_and_the_views_url_reopens_it(served, browser):
    url, _ = served
    m = as_map(MAP)
    browser.get(url)
    image(browser)
    choose(browser, "variable-select", "peak |τ| [N m]")
    wait_for(browser, "return window.location.search.includes('var=peak_torque');")
    same_cells(image(browser), plane(m, "peak_torque", {})[2])
    click_cell(browser, 8.0, 40.0)
    wait_for(browser, "return window.location.search.includes('cell=');", 120)
    shared = browser.current_url
    assert "cell=18%2C14" in shared or "cell=18,14" in shared  # kp 40 is index 18, kd 8 index 14
    browser.get("about:blank")
    browser.get(shared)  # a link opens the same view: the variable, the cell's run
    assert wait_for(browser, "return window._model('variable-select').value;") == "peak_torque"
    same_cells(image(browser), plane(m, "peak_torque", {})[2])
    text = wait_for(browser, "const t = window._model('runs').text; return t.includes('MuJoCo C (float64)') ? t : null;", 120)
    assert "kp = 40, kd = 8" in text


def test_the_static_file_opens_with_no_server_and_shows_the_same_heatmap(tmp_path, browser):
    from spong_mj.explorer.static import explore_static

    path = explore_static(MAP, tmp_path / "default.html", cells=3)
    page = path.read_text()
    assert not re.search(r"<script[^>]+src=", page)  # everything inline: no CDN, no server
    browser.get(path.as_uri())
    same_cells(image(browser), plane(as_map(MAP), "t_capture", {})[2])
    lines = wait_for(browser, "return window._model('trace-angles').renderers.length;")
    assert lines == 3 * 2  # three runs, q1 and q2 each


def test_the_served_page_loads_only_its_own_scripts(served):
    import urllib.request

    url, _ = served
    page = urllib.request.urlopen(url, timeout=30).read().decode()
    sources = re.findall(r"<script[^>]+src=\"([^\"]+)\"", page)
    assert sources and all(s.startswith(("/static/", url)) for s in sources), sources
