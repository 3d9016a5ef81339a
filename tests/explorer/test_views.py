"""The explorer without a browser: what a map's page holds (a plain Bokeh document), big maps coarsened and
refined on zoom, two maps side by side and their difference, the URL's view, the refusals, the bounds on work
in flight, and a server that serves nothing but the page."""

import re
import socket
import threading
import types
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from bokeh.document import Document
from commands import run_fresh_python

from spong_mj.core.errors import InputError
from spong_mj.explorer import cells as cells_module
from spong_mj.explorer.cells import CellRunner
from spong_mj.explorer.links import View, parse_query, view_from_query
from spong_mj.explorer.page import Page
from spong_mj.explorer.static import chosen_cells
from spong_mj.explorer.views import MAX_VIEW_CELLS, as_map, open_maps, plane
from spong_mj.maps.files import map_dataset, open_map

ROOT = Path(__file__).parents[2]
MAP = ROOT / "sweeps" / "reference" / "default_pfl1.npz"
ROBUST = ROOT / "sweeps" / "robust_pfl1.npz"


def page(maps, view=View()):
    maps = open_maps(maps)
    return Page(maps, CellRunner(maps, video=False), view).attach(Document())


def shown(heat) -> np.ndarray:
    return np.asarray(heat.source.data["image"][0], float)


def test_the_page_holds_the_plane_of_the_chosen_variable_under_the_slice():
    p = page([ROBUST])
    m = p.maps[0]
    assert p.variable == "robust_fraction" and [c.name for c in p.controls.children[2:4]] == ["slice-m2", "slice-I2"]
    ds = open_map(ROBUST)
    np.testing.assert_array_equal(shown(p.heats[0]), ds["robust_fraction"].values.astype(np.float32))
    p.set_pick("m2", 2)
    p.set_variable("peak_torque")
    np.testing.assert_array_equal(shown(p.heats[0]), ds["peak_torque"].values[:, :, 2, 0])
    # hover: every variable of the cell, the axes' values
    data = p.heats[0].source.data
    from spong_mj.explorer.views import label

    assert [text for text, _ in p.heats[0].hover.tooltips[2:]] == [label(v) for v in m.variables]
    assert {k for k in data if k.startswith("v_")} == {f"v_{i}" for i in range(len(m.variables))}
    np.testing.assert_array_equal(data["axis_y"][0][:, 0], m.coords("kp").astype(np.float32))
    assert p.state.text == View("0", "peak_torque", (("m2", 2),)).query()


def big_map(n: int):
    rng = np.random.default_rng(0)
    captured = rng.random((n, n)) < 0.5
    t = np.where(captured, rng.random((n, n)).astype(np.float32) * 10, np.nan).astype(np.float32)
    meta = dict(open_map(MAP).attrs)
    return map_dataset({"kp": np.linspace(4, 48, n), "kd": np.linspace(1, 15, n)},
                       {"captured": captured, "t_capture": t, "status": np.zeros((n, n), np.int32)}, meta)


def test_a_big_map_is_sent_coarsened_and_a_zoom_fetches_its_finer_cells():
    n = 2048
    p = page([big_map(n)])
    values = plane(p.maps[0], "t_capture", {})[2]
    full = shown(p.heats[0])
    assert full.size <= MAX_VIEW_CELLS
    step = int(np.ceil(np.sqrt(n * n / MAX_VIEW_CELLS)))
    np.testing.assert_array_equal(full, values[::step, ::step].astype(np.float32))
    hover = {text: p.heats[0].source.data[f"v_{i}"][0] for i, (text, _) in enumerate(p.heats[0].hover.tooltips[2:])}
    captured = p.maps[0].read("captured", ())
    np.testing.assert_array_equal(hover["captured"], captured[::step, ::step].astype(np.float32))
    whole = (np.nanmin(values), np.nanmax(values))  # the colour scale: the whole plane's, not the sent cells'
    assert (p.heats[0].mapper.low, p.heats[0].mapper.high) == pytest.approx(whole, rel=0, abs=0)
    kd, kp = p.maps[0].coords("kd"), p.maps[0].coords("kp")
    zoom = types.SimpleNamespace(x0=kd[100], x1=kd[300], y0=kp[1000], y1=kp[1200])
    p.on_range(0, zoom)
    np.testing.assert_array_equal(shown(p.heats[0]), values[1000:1201, 100:301].astype(np.float32))
    hover = p.heats[0].source.data
    np.testing.assert_array_equal(hover["axis_y"][0][:, 0], kp[1000:1201].astype(np.float32))
    assert (p.heats[0].mapper.low, p.heats[0].mapper.high) == pytest.approx(whole, rel=0, abs=0)


def test_planes_of_every_orientation_are_read_window_by_window():
    """A map whose first axis has one value (the plane is (kd, kp): transposed), a map of one axis (its plane one
    column, PAD) and a robust map's fraction (its diverged cells: those where every plant diverged, as the PNG)."""
    from spong_mj.explorer.views import PAD, diverged, plane_shape, plane_view, window

    rng = np.random.default_rng(1)
    kd = np.linspace(1, 15, 9)
    t = rng.random((1, 9)).astype(np.float32)
    one_kp = as_map(map_dataset({"kp": np.array([20.0]), "kd": kd},
                                {"captured": t > 0.3, "t_capture": t, "status": np.zeros((1, 9), np.int32)},
                                dict(open_map(MAP).attrs)))
    win = window(plane_shape(one_kp, "t_capture"), max_cells=5)
    assert plane_shape(one_kp, "t_capture") == (9, 1) and win.step == 2
    expect = np.where(t > 0.3, t, np.nan)[0, ::2][:, None]
    np.testing.assert_array_equal(plane(one_kp, "t_capture", {}, win)[:2], ("kd", "kp"))
    np.testing.assert_array_equal(plane(one_kp, "t_capture", {}, win)[2], expect)
    one_axis_ds = map_dataset({"kd": kd}, {"captured": t[0] > 0.3, "t_capture": t[0],
                                           "status": np.zeros(9, np.int32)}, dict(open_map(MAP).attrs))
    one_axis = as_map(one_axis_ds)
    y, x, values = plane(one_axis, "t_capture", {}, win)
    assert (y, x) == ("kd", PAD) and plane_shape(one_axis, "t_capture") == (9, 1)
    np.testing.assert_array_equal(values, expect)
    p = page([one_axis_ds])
    fig = p.heats[0].fig
    assert shown(p.heats[0]).shape == (9, 1) and (fig.x_range.start, fig.x_range.end) == (-0.5, 0.5)
    assert not fig.xaxis.visible and [text for text, _ in p.heats[0].hover.tooltips][:2] == ["kd [1/s]", "captured"]
    # a robust map: cell (1, 2) diverged for every plant, (3, 4) for one of nine
    ds = open_map(ROBUST).copy(deep=True)
    ds["status"].values[1, 2] = 1
    ds["status"].values[3, 4, 1, 2] = 1
    robust = as_map(ds)
    every = diverged(robust, {}, dims=robust.dims["robust_fraction"])
    assert list(zip(*np.nonzero(every))) == [(1, 2)]
    assert list(zip(*np.nonzero(diverged(robust, {"m2": 1, "I2": 2})))) == [(1, 2), (3, 4)]
    np.testing.assert_array_equal(plane_view(robust, "robust_fraction", {}, None).diverged, every)


def test_a_zoom_reads_only_its_window_and_a_new_variable_keeps_the_zoom():
    """After the first view (its colour scale: the whole plane, once) a zoom and a variable switched in the zoomed
    view read only the window's cells of every variable; the difference of two big maps too."""
    import dataclasses

    m = open_maps([big_map(2048)])[0]
    reads = []

    def recording(variable, index):
        values = m.read(variable, index)
        reads.append((variable, np.size(values)))
        return values

    watched = dataclasses.replace(m, read=recording)
    p = Page([watched], CellRunner([watched], video=False), View())
    p.attach(Document())
    kd, kp = m.coords("kd"), m.coords("kp")
    reads.clear()
    p.on_range(0, types.SimpleNamespace(x0=kd[100], x1=kd[300], y0=kp[1000], y1=kp[1200]))
    assert reads and max(n for _, n in reads) == 201 * 201
    fig = p.heats[0].fig  # the page's range follows the zoom (the browser sets it)
    fig.x_range.update(start=kd[100], end=kd[300])
    fig.y_range.update(start=kp[1000], end=kp[1200])
    reads.clear()
    p.set_variable("status")
    assert [v for v, n in reads if n > 201 * 201] == ["status"]  # its colour scale, once; the rest: the window
    values = plane(m, "status", {})[2]
    np.testing.assert_array_equal(shown(p.heats[0]), values[1000:1201, 100:301].astype(np.float32))
    reads.clear()
    p.set_variable("t_capture")  # its scale read before
    assert reads and max(n for _, n in reads) == 201 * 201
    d = Page([watched, watched], CellRunner([watched], video=False), View("diff", "t_capture"))
    d.attach(Document())
    reads.clear()
    d.on_range(0, types.SimpleNamespace(x0=kd[100], x1=kd[300], y0=kp[1000], y1=kp[1200]))
    assert reads and max(n for _, n in reads) == 201 * 201
    window_ = plane(m, "t_capture", {})[2][1000:1201, 100:301]
    np.testing.assert_array_equal(shown(d.heats[0]), (window_ - window_).astype(np.float32))  # NaN: not captured


def test_a_one_axis_maps_click_names_its_one_axis():
    kd = np.linspace(1, 15, 9)
    t = np.linspace(1, 2, 9).astype(np.float32)
    p = page([map_dataset({"kd": kd}, {"captured": t > 1.2, "t_capture": t, "status": np.zeros(9, np.int32)},
                          dict(open_map(MAP).attrs))])
    asked = []
    p.request = lambda m, index: asked.append(index)
    p.on_tap(0, types.SimpleNamespace(x=0.1, y=kd[3]))
    assert asked == [{"kd": 3}]
    run = types.SimpleNamespace(map=p.maps[0].name, index=(3,))
    p.runs = [(0, run)]
    p.mark_runs()
    assert (p.heats[0].clicked.data["x"], p.heats[0].clicked.data["y"]) == ([0.0], [kd[3]])


def test_a_robust_map_of_one_gain_value_marks_and_samples_its_verdicts_on_their_planes():
    """kp varied, kd of one value, three plants: the fraction's plane is (kp, kd), the verdicts' (kp, m2); the
    black cells of the fraction are those where every plant diverged; the static file's sampled cells lie in the
    map and a diverged sample is a diverged run."""
    rng = np.random.default_rng(2)
    status = np.zeros((5, 1, 3), np.int32)
    status[1, 0, :] = 1  # every plant
    status[3, 0, 2] = 1  # one plant
    captured = rng.random((5, 1, 3)) < 0.5
    arrays = {"captured": captured, "t_capture": np.where(captured, 3.0, np.nan).astype(np.float32),
              "status": status, "robust_fraction": captured.mean(-1)}
    meta = dict(open_map(ROBUST).attrs)
    m = as_map(map_dataset({"kp": np.linspace(20, 44, 5), "kd": np.array([8.0]), "m2": np.array([0.9, 1.0, 1.1])},
                           arrays, meta))
    from spong_mj.explorer.views import diverged, plane_view

    view = plane_view(m, "robust_fraction", {}, None)
    assert (view.y, view.x) == ("kp", "kd") and view.diverged[:, 0].tolist() == [False, True, False, False, False]
    assert (plane(m, "captured", {})[:2]) == ("kp", "m2")
    np.testing.assert_array_equal(diverged(m, {}), status[:, 0, :] != 0)
    cells = chosen_cells(m, ("kp", "kd"), 12)
    assert cells and all(c["kd"] == 0 and 0 <= c["kp"] < 5 and 0 <= c["m2"] < 3 for c in cells)
    assert {(c["kp"], c["m2"]) for c in cells if status[c["kp"], 0, c["m2"]]} == {(1, 0), (1, 1), (1, 2), (3, 2)}


def test_two_maps_side_by_side_and_their_difference_with_the_disagreeing_cells_marked():
    a = open_map(MAP)
    b = a.copy(deep=True)
    flipped = [(3, 4), (10, 20), (22, 28)]
    for i, j in flipped:
        b["captured"].values[i, j] = ~b["captured"].values[i, j]
    p = page([a, b], View("side", "captured"))
    assert p.heats[1].fig.visible
    np.testing.assert_array_equal(shown(p.heats[1]), b["captured"].values.astype(np.float32))
    p.set_mode("diff")
    diff = b["captured"].values.astype(float) - a["captured"].values.astype(float)
    np.testing.assert_array_equal(shown(p.heats[0]), diff)
    marked = sorted(zip(p.heats[0].disagree.data["y"], p.heats[0].disagree.data["x"]))
    assert marked == sorted((a["kp"].values[i], a["kd"].values[j]) for i, j in flipped)
    assert "3 of 667 cells disagree" in p.heats[0].fig.title.text


def test_the_urls_view_keeps_only_the_served_maps_variables_and_cells():
    maps = open_maps([MAP])
    asked = parse_query("?map=/etc/passwd&var=../../secret&at=kp:99&at=kd:3&cell=999,1&cell=a,b&cell=18,14")
    assert view_from_query(asked, maps, 4) == View("0", None, (("kd", 3),), ((18, 14),))
    assert view_from_query({"map": [b"diff"]}, maps, 4).map == "0"  # one map: no difference
    p = page([MAP], view_from_query(parse_query(View("0", "status").query()), maps, 4))
    assert p.variable_select.value == "status"


def test_bad_maps_are_refused_in_one_line_before_serving(tmp_path, command):
    from spong_mj.explorer.server import explore

    with pytest.raises(InputError, match="file not found"):
        explore(tmp_path / "missing.npz")
    np.savez(tmp_path / "other.npz", x=np.arange(3))
    result = command("explore", tmp_path / "other.npz")
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert "is not a spong_mj" in result.stderr
    with pytest.raises(InputError, match="port must be a whole number in 0..65535"):
        explore(MAP, port=70000)
    result = command("explore", MAP, "--host", "")  # "" would be every interface
    assert result.returncode == 2 and result.stderr == "spong_mj.explore: error: --host must be an address (text), got ''\n"


def test_a_busy_port_is_refused_in_one_line(command):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        result = command("explore", MAP, "--port", port, "--no-video")
    assert result.returncode == 2
    assert result.stderr == f"spong_mj.explore: error: --port {port} on 127.0.0.1 is busy (another program listens" \
                            " there); 0 picks a free one\n"


def test_the_server_serves_the_page_and_bokehs_scripts_only():
    from spong_mj.explorer.server import explore

    explorer = explore(MAP, video=False)
    try:
        def status(path: str) -> int:
            request = urllib.request.Request(explorer.url.rstrip("/") + path)
            try:
                return urllib.request.urlopen(request, timeout=30).status
            except urllib.error.HTTPError as error:
                return error.code

        assert status("/") == 200
        page = urllib.request.urlopen(explorer.url, timeout=30).read().decode()
        scripts = re.findall(r'<script[^>]* src="([^"]+)"', page)
        # Bokeh's own scripts of the page's models only: BokehJS and its widgets, not its tables, WebGL, MathJax
        assert [re.sub(r"\?.*", "", s.rsplit("/", 1)[-1]) for s in scripts] == ["bokeh.min.js", "bokeh-widgets.min.js"]
        assert all(status(urllib.parse.urlsplit(s).path) == 200 for s in scripts)
        assert status("/?map=/etc/passwd&var=x") == 200  # the default view: nothing read from the query
        for path in ("/etc/passwd", "/static/../../../../etc/passwd", "/static/%2e%2e/%2e%2e/server/server.py",
                     "/" + str(MAP), "/sweeps/reference/default_pfl1.npz", "/%2e%2e/pyproject.toml"):
            assert status(path) in (403, 404), path
        body = urllib.request.Request(explorer.url, data=b"x" * (1 << 20), method="POST")
        with pytest.raises((urllib.error.HTTPError, urllib.error.URLError, ConnectionError)):
            urllib.request.urlopen(body, timeout=30)
    finally:
        explorer.stop()


def test_runs_in_flight_are_bounded_and_cells_outside_the_map_refused(monkeypatch):
    maps = open_maps([MAP])
    runner = CellRunner(maps, video=False)
    release = threading.Event()
    monkeypatch.setattr(runner, "run", lambda name, index: release.wait(30))
    try:
        futures = [runner.submit_run(maps[0].name, {"kp": 0, "kd": k}) for k in range(cells_module.MAX_PENDING_RUNS)]
        with pytest.raises(InputError, match="busy: 4 runs in flight"):
            runner.submit_run(maps[0].name, {"kp": 0, "kd": 9})
        with pytest.raises(InputError, match="cell index kd = 29 outside the map"):
            runner.submit_run(maps[0].name, {"kp": 0, "kd": 29})
        with pytest.raises(InputError, match="no map named"):
            runner.submit_run("/etc/passwd", {"kp": 0, "kd": 0})
        release.set()
        assert all(f.result(30) for f in futures)
        runner.submit_run(maps[0].name, {"kp": 0, "kd": 9}).result(30)  # room again
    finally:
        release.set()
        runner.close()


def test_a_score_map_and_a_noisy_map_show_why_their_cells_do_not_run():
    noisy = as_map(ROOT / "sweeps" / "reference" / "noisy_delayed_pfl1.npz")
    assert "jax.random" in cells_module.refusal(noisy)
    assert cells_module.refusal(as_map(MAP)) is None


def test_the_static_files_cells_are_the_marked_gains_then_each_verdict_in_turn():
    m = as_map(MAP)
    picked = chosen_cells(m, ("kp", "kd"), 6)
    kp, kd = m.coords("kp"), m.coords("kd")
    assert [(kp[c["kp"]], kd[c["kd"]]) for c in picked[:3]] == [(16.0, 8.0), (20.0, 8.0), (40.0, 8.0)]
    captured = open_map(MAP)["captured"].values
    assert [bool(captured[c["kp"], c["kd"]]) for c in picked[3:5]] == [True, False]
    assert len({(c["kp"], c["kd"]) for c in picked}) == len(picked) == 6


def test_clicked_runs_overlay_up_to_four_each_in_a_slot_of_its_own():
    from spong_mj.explorer.views import MAX_RUNS

    p = page([MAP])
    runs = [p.runner.run(p.maps[0].name, {"kp": 18, "kd": kd}) for kd in range(MAX_RUNS + 1)]
    for run in runs[:MAX_RUNS]:
        p.show_run(run)
    assert [k for k, _ in p.runs] == list(range(MAX_RUNS))
    np.testing.assert_array_equal(p.slots[2].data["q1"], runs[2].samples["q1"])
    p.show_run(runs[1])  # shown already: listed last, no second copy
    assert [r.index for _, r in p.runs] == [runs[i].index for i in (0, 2, 3, 1)]
    p.show_run(runs[MAX_RUNS])  # a fifth: the oldest's slot (0) is reused
    assert [k for k, _ in p.runs] == [2, 3, 1, 0]
    np.testing.assert_array_equal(p.slots[0].data["q1"], runs[MAX_RUNS].samples["q1"])
    assert p.state.text.count("cell=") == MAX_RUNS
    assert len(p.heats[0].clicked.data["x"]) == MAX_RUNS
    p.clear()
    assert p.runs == [] and all(len(slot.data["t"]) == 0 for slot in p.slots)


def test_the_first_document_holds_the_heatmap_and_the_time_plots_follow_once_shown():
    from bokeh.events import DocumentReady

    from spong_mj.explorer.figures import TRACES
    from spong_mj.explorer.views import MAX_RUNS

    p = page([MAP])
    names = {m.name for m in p.doc.models}
    assert "heatmap-image" in names and "heatmap-2-figure" not in names  # one map: no second heatmap
    assert not any(n and n.startswith("trace-") for n in names)
    p.doc.callbacks.trigger_event(DocumentReady())  # the browser has shown the page
    lines = {name: p.doc.get_model_by_name(f"trace-{name}").renderers for name, _, _ in TRACES}
    assert {name: len(r) for name, r in lines.items()} == {name: MAX_RUNS * len(keys) for name, _, keys in TRACES}
    assert [r.data_source for r in lines["angles"][::2]] == p.slots  # q1 of each slot, in its colour
    p.doc.callbacks.trigger_event(DocumentReady())  # once
    assert len(p.doc.get_model_by_name("trace-angles").renderers) == 2 * MAX_RUNS
    # a run shown before the page was (a shared link's cells): the time plots come with it
    q = page([MAP])
    q.show_run(q.runner.run(q.maps[0].name, {"kp": 18, "kd": 14}))
    assert len(q.doc.get_model_by_name("trace-torque").renderers) == MAX_RUNS
    np.testing.assert_array_equal(q.slots[0].data["tau"], q.runs[0][1].samples["tau"])
    assert "heatmap-2-figure" in {m.name for m in page([MAP, MAP]).doc.models}


PAGE_WITHOUT_XARRAY = """
import json
import sys
import numpy as np
from bokeh.document import Document
from spong_mj.explorer.cells import CellRunner
from spong_mj.explorer.page import Page
from spong_mj.explorer.links import View
from spong_mj.explorer.views import cell_record, open_maps

maps = open_maps(sys.argv[1:])
page = Page(maps, CellRunner(maps, video=False), View()).attach(Document())
assert "xarray" not in sys.modules and "pandas" not in sys.modules, "xarray or pandas was imported"
print(json.dumps(np.asarray(page.heats[0].source.data["image"][0], float).tolist()))
print(json.dumps(cell_record(maps[0], {a: 1 for a in maps[0].axes})))
"""


def test_a_map_files_page_is_built_without_xarray_and_holds_what_open_map_reads():
    """The command reads and checks its .npz maps and builds their page with NumPy alone (no xarray or pandas:
    ~0.4 s on the 2-core CPU): the heatmap holds open_map's values, a cell's record is the Dataset's, and a Map of
    the Dataset has the same axes and variables."""
    import json

    from spong_mj.explorer.views import cell_record

    for path in (MAP, ROBUST):
        proc = run_fresh_python(PAGE_WITHOUT_XARRAY, path)
        assert proc.returncode == 0, proc.stderr[-2000:]
        image, record = (json.loads(line) for line in proc.stdout.splitlines())
        image = np.array(image, float)
        ds, opened = open_map(path), as_map(open_map(path))
        variable = opened.default_variable()
        expect = ds[variable].values
        expect = expect.reshape(expect.shape[:2] + (-1,))[..., 0]  # the first slice of the axes beyond two
        if variable == "t_capture":
            expect = np.where(ds["captured"].values, expect, np.nan)
        np.testing.assert_array_equal(image, expect.astype(np.float32))
        np.testing.assert_equal(record, cell_record(opened, {a: 1 for a in opened.axes}))  # NaN where NaN
        np.testing.assert_equal(record, {v: float(ds[v].values[(1,) * ds[v].ndim]) for v in opened.variables})
        m = as_map(path)
        assert (m.axes, m.variables, dict(m.dims)) == (opened.axes, opened.variables, dict(opened.dims))


def test_each_tab_gets_a_page_of_its_own_with_its_links_view():
    import time

    from spong_mj.explorer.server import explore

    explorer = explore(MAP, video=False)
    try:
        for url in (explorer.url + "?var=peak_torque", explorer.url, explorer.url):
            assert urllib.request.urlopen(url, timeout=30).status == 200
        deadline = time.monotonic() + 60  # each tab's page is attached on the server's loop once built
        while True:  # (its models indexed by the document once attached: read the select itself)
            docs = [s.document for s in explorer._server.get_sessions("/")]
            selects = [d.get_model_by_name("variable-select") for d in docs]
            if None not in selects or time.monotonic() > deadline:
                break
            time.sleep(0.05)
        assert None not in selects, [getattr(r, "text", r) for d in docs for r in d.roots]  # a page's error line
        assert len(docs) == 3 and len({id(d.roots[0]) for d in docs}) == 3
        shown = sorted(s.value for s in selects)
        assert shown == ["peak_torque", "t_capture", "t_capture"]
    finally:
        explorer.stop()


def test_a_page_that_cannot_be_built_says_so_in_its_tab(monkeypatch, caplog):
    import time

    from spong_mj.explorer import page as page_module
    from spong_mj.explorer.server import explore

    def broken(*args):
        raise RuntimeError("no page today")

    monkeypatch.setattr(page_module, "Page", broken)
    explorer = explore(MAP, video=False)
    try:
        assert urllib.request.urlopen(explorer.url, timeout=30).status == 200
        deadline = time.monotonic() + 60
        while not (texts := [r.text for s in explorer._server.get_sessions("/") for r in s.document.roots]):
            assert time.monotonic() < deadline
            time.sleep(0.05)
        assert texts == ["the page could not be built: no page today"]
        assert "the page could not be built" in caplog.text
    finally:
        explorer.stop()


def test_every_keyword_of_explore_has_its_flag_and_every_flag_its_keyword():
    import inspect

    from spong_mj.cli.explore import build_parser
    from spong_mj.explorer.server import explore
    from spong_mj.explorer.static import explore_static

    flags = {max(a.option_strings, key=len) for a in build_parser()._actions if a.option_strings} - {"--help"}
    keywords = [k for f in (explore, explore_static) for k in inspect.signature(f).parameters if k not in ("maps", "out")]
    as_flags = {"--no-video" if k == "video" else "--" + k.replace("_", "-") for k in keywords}
    assert flags == as_flags | {"--static"}  # --static OUT.html: explore_static's out


def test_a_notebook_explores_a_dataset_and_shows_the_page_inline():
    import spong_mj as sm

    explorer = sm.explore(open_map(MAP), video=False)  # a Dataset, as gain_map returns it
    try:
        assert urllib.request.urlopen(explorer.url, timeout=30).status == 200
        assert f'<iframe src="{explorer.url}"' in explorer._repr_html_()
        assert [m.name for m in explorer.maps] == ["map 1"]
    finally:
        explorer.stop()


def test_a_server_that_cannot_start_raises_on_the_callers_thread(monkeypatch):
    from spong_mj.explorer import server

    def broken(self):
        raise RuntimeError("no server here")

    monkeypatch.setattr(server.Explorer, "_make_server", broken)
    with pytest.raises(RuntimeError, match="no server here"):
        server.explore(MAP, video=False)


NO_JAX_PAGE = """
import sys
import numpy as np
from bokeh.document import Document
from spong_mj.core.namespace import NUMPY, Vec, namespace
from spong_mj.explorer.cells import CellRunner
from spong_mj.explorer.page import Page
from spong_mj.explorer.links import View
from spong_mj.explorer.views import open_maps
import spong_mj.control.laws, spong_mj.maps.analysis

maps = open_maps([sys.argv[1]])
Page(maps, CellRunner(maps, video=False), View()).attach(Document())
early = Vec((np.zeros(3), np.ones(3)))  # a Vec made before JAX is imported
assert namespace(np.zeros(4)) is NUMPY and namespace(early[..., 0], np.ones(2)) is NUMPY
assert "jax" not in sys.modules, "JAX was imported"
import jax
import jax.numpy as jnp
from spong_mj.core.namespace import JAX_NUMPY, VEC_NAMESPACE
assert namespace(jnp.zeros(4)) is JAX_NUMPY and namespace(Vec((jnp.zeros(2),))) is VEC_NAMESPACE
# Vecs made after JAX's import are pytrees: vmapped over and returned
out = jax.vmap(lambda a: Vec((a, 2 * a)))(jnp.arange(3.0))
assert type(out) is Vec and out[..., 1].tolist() == [0.0, 2.0, 4.0]
print("ok")
"""


def test_the_page_and_the_laws_import_no_jax_until_a_jax_array_is_met():
    """The explorer's page (the laws' declarations, the map's analysis) is built without importing JAX
    (about 1.4 s of the first page on the 2-core CPU); once JAX is imported its arrays get jax.numpy and
    Vecs are pytrees."""
    proc = run_fresh_python(NO_JAX_PAGE, MAP)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr[-2000:]

