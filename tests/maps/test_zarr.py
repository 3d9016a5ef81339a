"""Maps written into a zarr store where they are computed: the same arrays as a map file of the same chunks,
opened lazily, resumed from the chunks present, several processes writing one store (equal to one process's),
a killed process and a rerun giving the identical store, a map past a per-process memory budget completing
where a map file is refused, and the refusals."""

import signal
import time

import numpy as np
import pytest
from test_distributed import TINY, env_without_x64, start_processes, sweep

import spong_mj as sm
from spong_mj.core.errors import InputError
from spong_mj.maps.zarr_store import zarr_chunks

KW = dict(kp=np.linspace(20, 44, 3), kd=np.linspace(5, 11, 5), duration=1.0, window=0.5, engine="analytic")


def same(a, b):
    assert list(a.data_vars) == list(b.data_vars) and a.attrs["axes"] == b.attrs["axes"]
    for name in list(a.data_vars) + a.attrs["axes"]:
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)


@pytest.mark.parametrize("shape, target, chunks", [
    ((23, 29), 512, (1, 29)), ((256, 256), 65536, (256, 256)), ((4096, 4096), 65536, (16, 4096)),
    ((20, 13, 3, 3), 512, (4, 13, 3, 3)), ((7,), 3, (1,)), ((8192, 8192), 4096, (1, 4096)), ((5, 6), 1, (1, 1))])
def test_the_stores_chunks_are_blocks_of_the_maps_flat_chunks(shape, target, chunks):
    assert zarr_chunks(shape, target) == chunks
    assert np.prod(chunks) <= max(1, target)


def test_a_zarr_map_equals_the_map_file_of_the_same_chunks_and_opens_lazily(tmp_path):
    ref = sm.gain_map("pfl1", out=tmp_path / "m.npz", chunk=5, **KW)
    z = sm.gain_map("pfl1", out=tmp_path / "m.zarr", chunk=5, **KW)  # blocks of (1, 5): 5 cells, as the file's
    same(z, ref)
    opened = sm.open_map(tmp_path / "m.zarr")
    assert not isinstance(opened["t_capture"].variable._data, np.ndarray)  # read when indexed
    same(opened, ref)
    # the explorer reads the store's planes, windows of them and cells as the map file's
    from spong_mj.explorer.views import as_map, cell_record, plane, window

    zm, fm = as_map(tmp_path / "m.zarr"), as_map(tmp_path / "m.npz")
    assert (zm.axes, zm.variables, dict(zm.dims)) == (fm.axes, fm.variables, dict(fm.dims))
    win = window((3, 5), max_cells=4)  # every 2nd cell
    assert win.step == 2
    for v in fm.variables:
        np.testing.assert_array_equal(plane(zm, v, {})[2], plane(fm, v, {})[2], err_msg=v)
        np.testing.assert_array_equal(plane(zm, v, {}, win)[2], plane(fm, v, {})[2][::2, ::2], err_msg=v)
    np.testing.assert_equal(cell_record(zm, {"kp": 2, "kd": 3}), cell_record(fm, {"kp": 2, "kd": 3}))
    assert opened.attrs["config"] == ref.attrs["config"] and opened.attrs["chunk"] == 5
    assert sm.summary(opened).splitlines()[:2] == sm.summary(ref).splitlines()[:2]
    assert sm.gain_map("pfl1", out=tmp_path / "m.zarr", chunk=5, **KW).attrs["timing"] == opened.attrs["timing"]


def test_robust_fraction_is_reduced_in_the_store(tmp_path):
    kw = dict(KW, kd=8.0, vary={"m2": (10, 3), "I2": (20, 3)})
    ref = sm.gain_map("pfl1", chunk=3, **kw)
    z = sm.gain_map("pfl1", out=tmp_path / "r.zarr", chunk=3, **kw)
    same(z, ref)


def test_an_interrupted_zarr_map_resumes_from_its_chunks(tmp_path):
    out = tmp_path / "m.zarr"
    calls = []

    def stop_after_two(done, total, rate):
        calls.append(done)
        if len(calls) == 3:  # the first call reports 0 cells done
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sm.gain_map("pfl1", out=out, chunk=5, progress=stop_after_two, **KW)
    with pytest.raises(InputError, match="unfinished map"):
        sm.open_map(out)
    z = sm.gain_map("pfl1", out=out, chunk=5, **KW)
    assert z.attrs["timing"]["resumed_chunks"] == 2 and z.attrs["timing"]["cells_run"] == 5
    same(z, sm.gain_map("pfl1", chunk=5, **KW))


def test_zarr_refusals(tmp_path):
    out = tmp_path / "m.zarr"
    sm.gain_map("pfl1", out=out, chunk=5, **KW)
    with pytest.raises(InputError, match="holds the map of another configuration"):
        sm.gain_map("pfl1", out=out, chunk=5, **{**KW, "duration": 2.0})
    folder = tmp_path / "other.zarr"
    folder.mkdir()
    (folder / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match="not a zarr store"):
        sm.gain_map("pfl1", out=folder, force=True, **KW)
    assert (folder / "notes.txt").exists()  # never removed
    with pytest.raises(InputError, match="its own checkpoint"):
        sm.gain_map("pfl1", out=tmp_path / "n.zarr", checkpoint=tmp_path / "ck", **KW)
    with pytest.raises(InputError, match="map not found"):
        sm.open_map(tmp_path / "missing.zarr")


@pytest.mark.slow
def test_a_map_past_the_memory_budget_completes_in_a_zarr_store(tmp_path):
    big = ["--kp", "10:40:64", "--kd", "4:12:64", "--duration", "0.02", "--window", "0.01", "--engine", "analytic",
           "--no-progress", "--chunk", "512"]  # 4096 cells: 123 KB assembled; the axes 26 KB
    env = env_without_x64(SPONG_MJ_MEMORY_BUDGET=str(100_000))
    refused = sweep([*big, "--out", str(tmp_path / "m.npz")], env=env)
    assert refused.returncode == 2 and "a map of 4,096 cells needs 120.0 KiB of memory" in refused.stderr, refused.stderr
    assert refused.stderr.endswith("or write it into a zarr store (an out ending in .zarr)\n")
    made = sweep([*big, "--out", str(tmp_path / "m.zarr")], env=env)
    assert made.returncode == 0, made.stderr
    ds = sm.open_map(tmp_path / "m.zarr")
    assert ds["captured"].shape == (64, 64) and ds.attrs["chunk"] == 512


@pytest.fixture(scope="module")
def one_process(tmp_path_factory):
    out = tmp_path_factory.mktemp("one") / "one.zarr"
    proc = sweep([*TINY, "--chunk", "5", "--out", str(out)], env=env_without_x64())
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.mark.slow
@pytest.mark.parametrize("n", [2, 3])
def test_several_processes_write_one_store_equal_to_one_processs(n, one_process, tmp_path):
    out = tmp_path / "multi.zarr"
    procs = start_processes(n, out, chunk=5)
    results = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [r[1][-2000:] for r in results]
    same(sm.open_map(out), sm.open_map(one_process))
    assert sm.open_map(out).attrs["timing"]["processes"] == n
    assert "completes" in results[1][0]


@pytest.mark.slow
def test_a_killed_process_and_a_rerun_give_the_identical_store(one_process, tmp_path):
    out = tmp_path / "killed.zarr"
    slow = ["--duration", "20", "--dt", "0.0005"]
    procs = start_processes(2, out, ["--heartbeat-timeout", "5", *slow], chunk=5)
    deadline = time.time() + 120
    while time.time() < deadline and not any((out / "done" / "c").glob("*")):
        time.sleep(0.05)
    procs[1].send_signal(signal.SIGKILL)
    procs[0].communicate(timeout=120)
    assert procs[0].returncode != 0
    with pytest.raises(InputError, match="unfinished map"):
        sm.open_map(out)
    procs = start_processes(2, out, slow, chunk=5)
    results = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [r[1][-2000:] for r in results]
    ref = tmp_path / "ref.zarr"
    proc = sweep([*TINY, *slow, "--chunk", "5", "--out", str(ref)], env=env_without_x64())
    assert proc.returncode == 0, proc.stderr
    same(sm.open_map(out), sm.open_map(ref))
    assert 0 < sm.open_map(out).attrs["timing"]["resumed_chunks"] < 3


def synthetic_store(path, n: int, seed: int = 0):
    """An n x n zarr map of random verdicts, written chunk by chunk through the store (the committed default
    map's metadata): (the lazily opened map, the same map in memory)."""
    from spong_mj.maps.files import map_dataset, map_dtypes
    from spong_mj.maps.zarr_store import ZarrStore

    meta = {k: v for k, v in sm.open_map("sweeps/reference/default_pfl1.npz").attrs.items() if k != "axes"}
    axes = {"kp": np.linspace(4, 48, n), "kd": np.linspace(1, 15, n)}
    rng = np.random.default_rng(seed)
    captured = rng.random((n, n)) < 0.3
    arrays = {"captured": captured, "t_capture": np.where(captured, rng.random((n, n)) * 9 + 1, np.nan).astype(np.float32),
              "final_error": rng.random((n, n)).astype(np.float32), "peak_torque": rng.random((n, n)).astype(np.float32),
              "peak_energy": rng.random((n, n)).astype(np.float32), "n_captures": captured.astype(np.int32),
              "status": (rng.random((n, n)) < 0.01).astype(np.int32)}
    blocks = zarr_chunks((n, n), 4096)
    store = ZarrStore(path, {"synthetic": n}, axes, map_dtypes("float32"), blocks, print, create=True)
    flat = {k: v.reshape(-1) for k, v in arrays.items()}
    chunk = int(np.prod(blocks))
    for i in range(n * n // chunk):
        store.save(i, {k: v[i * chunk:(i + 1) * chunk] for k, v in flat.items()}, i * chunk, (i + 1) * chunk)
    store.finish(meta, None)
    return sm.open_map(path), map_dataset(axes, arrays, {**meta, "axes": ["kp", "kd"]})


def test_summary_and_compare_read_a_big_map_slab_by_slab(tmp_path, monkeypatch):
    from spong_mj.maps import analysis

    lazy, memory = synthetic_store(tmp_path / "big.zarr", 256)
    other, _ = synthetic_store(tmp_path / "other.zarr", 256, seed=1)
    whole = analysis.summary(memory), analysis.best_cells(memory), analysis.compare_maps(memory, other)
    monkeypatch.setattr(analysis, "SLAB_CELLS", 3 * 256 + 5)  # slabs of 3 rows: the halo and the edges count
    assert (analysis.summary(lazy), analysis.best_cells(lazy), analysis.compare_maps(lazy, other)) == whole
    cap, t = memory["captured"].values, memory["t_capture"].values
    i, j = np.unravel_index(np.argmin(np.where(cap, t, np.inf)), cap.shape)
    assert whole[1][0][1] == {"kp": memory["kp"].values[i], "kd": memory["kd"].values[j]}
    assert f"{int(cap.sum())} of {cap.size} cells captured" in whole[0]


def test_a_big_maps_png_is_drawn_from_a_coarsened_view(tmp_path, monkeypatch):
    from spong_mj.viz import plots

    monkeypatch.setattr(plots, "MAX_PLOT_CELLS", 100 * 100)  # a 300 x 300 map is big here
    lazy, memory = synthetic_store(tmp_path / "big.zarr", 300)
    view, step = plots.coarsened(lazy, ["kp", "kd"])
    assert step == 3 and view["captured"].shape == (100, 100)
    np.testing.assert_array_equal(view["t_capture"].values, memory["t_capture"].values[::3, ::3])
    assert plots.plot_map(lazy, tmp_path / "big.png").stat().st_size > 10_000
    assert plots.coarsened(memory.isel(kp=slice(0, 100), kd=slice(0, 100)), ["kp", "kd"])[1] == 1  # small: as it is
