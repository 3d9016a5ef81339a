"""Maps over several devices of one host (forced CPU devices) and several processes (jax.distributed on
localhost): the same arrays as one device, one process; resume after a killed process; bad input."""

import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

import spong_mj as sm

TINY = ["--kp", "20:44:3", "--kd", "5:11:5", "--duration", "1", "--window", "0.5", "--engine", "analytic",
        "--no-progress"]  # 15 cells: divides neither 2, 3 nor 4


def env_without_x64(**extra):
    """The environment of a plain command: no x64, one CPU device unless XLA_FLAGS says otherwise."""
    env = {k: v for k, v in os.environ.items() if k not in ("JAX_ENABLE_X64", "XLA_FLAGS")}
    return {**env, "SPONG_MJ_HOST_DEVICES": "off", **extra}


def sweep(args, **kw):
    return subprocess.run([sys.executable, "-m", "spong_mj.sweep", *args], capture_output=True, text=True, **kw)


def assert_same_map(a, b):
    a, b = sm.open_map(a), sm.open_map(b)
    assert list(a.data_vars) == list(b.data_vars)
    for name in a.data_vars:
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    for name in a.attrs["axes"]:
        np.testing.assert_array_equal(a[name].values, b[name].values)


@pytest.fixture(scope="module")
def one_device(tmp_path_factory):
    out = tmp_path_factory.mktemp("one") / "one.npz"
    proc = sweep([*TINY, "--chunk", "4", "--out", str(out)], env=env_without_x64())
    assert proc.returncode == 0, proc.stderr
    assert sm.open_map(out).attrs["device"]["count"] == 1
    return out


@pytest.mark.slow
def test_the_commands_split_the_cpu_into_devices(one_device, tmp_path):
    """By default a command runs on 2 x cores CPU devices (cli.use_host_devices), with the same map."""
    out = tmp_path / "default.npz"
    env = {k: v for k, v in env_without_x64().items() if k != "SPONG_MJ_HOST_DEVICES"}
    proc = sweep([*TINY, "--out", str(out)], env=env)
    assert proc.returncode == 0, proc.stderr
    assert sm.open_map(out).attrs["device"]["count"] == min(16, 2 * os.cpu_count())
    assert_same_map(out, one_device)


@pytest.mark.slow
@pytest.mark.parametrize("n", [2, 4])
@pytest.mark.parametrize("kernel", ["xla", "pallas"])
def test_several_devices_give_the_one_device_map(n, kernel, one_device, tmp_path):
    out = tmp_path / f"{n}.npz"
    env = env_without_x64(XLA_FLAGS=f"--xla_force_host_platform_device_count={n}")
    proc = sweep([*TINY, "--kernel", kernel, "--out", str(out)], env=env)
    assert proc.returncode == 0, proc.stderr
    ds = sm.open_map(out)
    assert ds.attrs["device"]["count"] == n and ds.attrs["kernel"] == kernel
    assert_same_map(out, one_device)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def start_processes(n, out, extra=(), chunk=2, **kw):
    port = free_port()
    return [subprocess.Popen([sys.executable, "-m", "spong_mj.sweep", *TINY, "--chunk", str(chunk), "--out", str(out),
                              "--coordinator", f"localhost:{port}", "--num-processes", str(n), "--process-id", str(i),
                              *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             env=env_without_x64(), **kw) for i in range(n)]


@pytest.mark.slow
@pytest.mark.parametrize("n", [2, 3])
def test_several_processes_give_the_one_process_map(n, one_device, tmp_path):
    out = tmp_path / "multi.npz"
    procs = start_processes(n, out)
    results = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [r[1][-2000:] for r in results]
    assert_same_map(out, one_device)
    meta = sm.open_map(out).attrs
    assert meta["timing"]["processes"] == n and meta["timing"]["cells_run"] < 15  # process 0 ran only its share
    assert "wrote" in results[0][0] and "wrote" not in results[1][0]  # process 0 writes and reports
    assert not (tmp_path / "multi.npz.partial").exists()


@pytest.mark.slow
def test_several_processes_on_mjx(tmp_path):
    """MJX's model and data live on each process's own device (JAX's default device is process 0's)."""
    one, multi = tmp_path / "one.npz", tmp_path / "multi.npz"
    proc = sweep([*TINY, "--engine", "mjx", "--chunk", "2", "--out", str(one)], env=env_without_x64())
    assert proc.returncode == 0, proc.stderr
    procs = start_processes(2, multi, extra=["--engine", "mjx"])
    results = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [r[1][-2000:] for r in results]
    assert_same_map(multi, one)


@pytest.mark.slow
def test_a_killed_process_is_resumed_by_a_rerun(one_device, tmp_path):
    out = tmp_path / "killed.npz"
    partial = tmp_path / "killed.npz.partial"
    slow = ["--duration", "20", "--dt", "0.0005"]  # chunks slow enough that a kill leaves some undone
    procs = start_processes(2, out, extra=["--heartbeat-timeout", "5", *slow])
    deadline = time.time() + 120
    while time.time() < deadline and len(list(partial.glob("chunk_*.npz"))) < 1:
        time.sleep(0.05)
    procs[1].send_signal(signal.SIGKILL)
    procs[0].communicate(timeout=120)  # the coordination service ends process 0 too (heartbeat timeout)
    assert procs[0].returncode != 0 and not out.exists()
    done_before = len(list(partial.glob("chunk_*.npz")))
    assert 0 < done_before < 8
    procs = start_processes(2, out, extra=slow)
    results = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [r[1][-2000:] for r in results]
    ref = tmp_path / "ref.npz"
    proc = sweep([*TINY, *slow, "--chunk", "2", "--out", str(ref)], env=env_without_x64())
    assert proc.returncode == 0, proc.stderr
    assert_same_map(out, ref)
    assert sm.open_map(out).attrs["timing"]["resumed_chunks"] == done_before


@pytest.mark.slow
def test_bad_distributed_input(tmp_path):
    out = str(tmp_path / "x.npz")
    proc = sweep([*TINY, "--out", out, "--coordinator", "localhost:1234", "--num-processes", "2", "--process-id", "2"],
                 env=env_without_x64())
    assert proc.returncode == 2 and "--process-id must lie in 0..1, got 2" in proc.stderr
    t0 = time.time()
    proc = sweep([*TINY, "--out", out, "--coordinator", f"localhost:{free_port()}", "--num-processes", "2",
                  "--process-id", "1", "--dist-timeout", "3"], env=env_without_x64())
    assert proc.returncode == 2 and "cannot reach the coordinator" in proc.stderr and time.time() - t0 < 60
    assert len(proc.stderr.strip().splitlines()) == 1
    procs = start_processes(2, tmp_path / "m.npz")
    procs[1].kill()
    procs[1].wait()
    port = procs[0].args[procs[0].args.index("--coordinator") + 1]
    other = subprocess.run([sys.executable, "-m", "spong_mj.sweep", *TINY, "--duration", "2", "--chunk", "2",
                            "--out", str(tmp_path / "m.npz"), "--coordinator", port, "--num-processes", "2",
                            "--process-id", "1"], capture_output=True, text=True, env=env_without_x64(), timeout=300)
    first = procs[0].communicate(timeout=300)
    assert other.returncode == 2 and "different map configurations" in other.stderr
    assert procs[0].returncode == 2 and "different map configurations" in first[1]


@pytest.mark.slow
def test_a_store_resumes_only_on_the_same_device_layout(tmp_path):
    """A device's batch size can change float32 results in the last bits, so an interrupted map's chunks
    are not mixed with chunks computed on another number of devices: the resume is refused."""
    out = tmp_path / "m.npz"

    def interrupt(done, total, _):
        if done:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sm.gain_map("pfl1", kp=np.linspace(20, 44, 3), kd=np.linspace(5, 11, 5), duration=1.0, window=0.5,
                    engine="analytic", chunk=2, checkpoint=str(out) + ".partial", progress=interrupt)
    assert list((tmp_path / "m.npz.partial").glob("chunk_*.npz"))
    env = env_without_x64(XLA_FLAGS="--xla_force_host_platform_device_count=2")
    proc = sweep([*TINY, "--chunk", "2", "--out", str(out)], env=env)
    assert proc.returncode == 2 and "or number of devices" in proc.stderr, proc.stderr
    proc = sweep([*TINY, "--chunk", "2", "--out", str(out)], env=env_without_x64())  # the same layout: resumes
    assert proc.returncode == 0 and "resuming: " in proc.stdout, proc.stderr


@pytest.mark.slow
def test_commands_freeze_the_objects_left_at_exit_once():
    """run() registers gc.freeze as an atexit handler, once however often it runs: the other handlers
    still run, and Python's final collections skip the objects left (`use_quick_exit`)."""
    script = """
import atexit, gc, sys
freeze = gc.freeze
def counted():
    print("gc.freeze at exit", flush=True)
    freeze()
gc.freeze = counted  # what use_quick_exit registers, counted
atexit.register(lambda: print("frozen at the end:", gc.get_freeze_count() > 0, flush=True))
from spong_mj.cli import run
code = run("prog", lambda argv: print("main ran", flush=True) or 3)
run("prog", lambda argv: 0)
atexit.register(lambda: print("a later handler ran; frozen yet:", gc.get_freeze_count() > 0, flush=True))
sys.exit(code)
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 3, proc.stderr
    assert proc.stdout.splitlines() == ["main ran", "a later handler ran; frozen yet: False", "gc.freeze at exit",
                                        "frozen at the end: True"]


def test_commands_take_gpu_memory_on_demand_unless_told():
    from spong_mj.cli import use_memory_on_demand

    env = {}
    use_memory_on_demand(env)
    assert env == {"XLA_PYTHON_CLIENT_PREALLOCATE": "false"}
    env = {"XLA_PYTHON_CLIENT_PREALLOCATE": "true"}
    use_memory_on_demand(env)
    assert env == {"XLA_PYTHON_CLIENT_PREALLOCATE": "true"}
