"""Result files: trajectories and gain maps, with their metadata, written atomically.

Every file carries a JSON string under the key `meta` (configuration, parameters,
integrator, dtype, versions, model hash, git revision, ...).  Writes go to a
temporary file in the same folder and are renamed into place, so a file that
exists is complete.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import threading
import zipfile
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from spong_mj.errors import InputError

TRAJECTORY_ARRAYS = ("t", "q1", "q2", "dq1", "dq2", "tau", "mode", "energy")


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary path beside `path` (its folder made if missing), ending in the same suffix (writers
    that go by the suffix, like ffmpeg, still work); renamed onto `path` when the block succeeds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the file the usual permissions
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def check_writable(path: str | Path, suffixes: tuple[str, ...]) -> Path:
    """Refuse an output path that cannot be written, before any work is done and leaving nothing
    behind: the nearest existing folder on the way is probed by creating and removing a file (or,
    where folders are missing, a folder) in it; permission bits do not tell, e.g. for root in /proc.
    Missing folders are made when the file is written."""
    path = Path(path)
    if path.suffix not in suffixes:
        raise InputError(f"output {path} must end in {' or '.join(suffixes)}")
    if path.is_dir():
        raise InputError(f"output {path} is a folder")
    parent = existing = path.parent
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    try:
        if not existing.is_dir():
            raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR))
        if existing == parent:
            fd, probe = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".tmp", dir=parent)
            os.close(fd)
            os.unlink(probe)
        else:
            os.rmdir(tempfile.mkdtemp(prefix=".probe.", dir=existing))
    except OSError as exc:
        if existing == parent and parent.is_dir():
            raise InputError(f"output folder {parent} is not writable: {exc.strerror}") from None
        raise InputError(f"cannot create folder {parent} for {path}: {exc.strerror}") from None
    if path.exists() and not os.access(path, os.W_OK):
        raise InputError(f"output {path} exists and is not writable")
    return path


def byte_size(n_bytes: float) -> str:
    """A byte count for messages: '2.5 GiB', '58.6 KiB', '1000 bytes'."""
    for unit, size in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n_bytes >= size:
            return f"{n_bytes / size:.1f} {unit}"
    return f"{n_bytes:.0f} bytes"


def free_memory() -> int | None:
    """Bytes of memory available now (Linux: MemAvailable; else free pages), None where unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        return None


def check_memory(what: str, count: float, bytes_each: float, limit: Callable[[int], str]) -> None:
    """Refuse up front `count` items of `bytes_each` bytes that need more than half the memory
    available; limit(n) words the largest value allowed for n items (e.g. 'at most --grid 900')."""
    available = free_memory()
    if available is not None and count * bytes_each > available / 2:
        raise InputError(f"{what} needs {byte_size(count * bytes_each)} of memory, this machine has"
                         f" {byte_size(available)} available: {limit(int(available / 2 // bytes_each))}")


def check_disk(what: str, need: float, folder: str | Path) -> None:
    """Refuse up front files of `need` bytes that `folder` (or its nearest existing parent) cannot hold."""
    folder = Path(folder).absolute()
    while not folder.exists():
        folder = folder.parent
    free = shutil.disk_usage(folder).free
    if need > free:
        raise InputError(f"{what} needs {byte_size(need)} on disk, {folder} has {byte_size(free)} free")


def save_npz(path: str | Path, arrays: dict[str, np.ndarray], meta: dict) -> Path:
    """Write arrays and meta (as JSON under 'meta') to path atomically."""
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, meta=np.asarray(json.dumps(meta, default=_json_default)), **arrays)
    return path


def existing_file(path: str | Path, what: str = "file") -> Path:
    """The path of an existing file; a folder or a missing path is refused ('{what} not found: ...')."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path} is a folder, not a {what}")
    if not path.is_file():
        raise InputError(f"{what} not found: {path}")
    return path


def load_npz(path: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    path = existing_file(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            if not hasattr(z, "files"):
                raise ValueError("a single array, not an .npz archive")
            arrays = {k: z[k] for k in z.files if k != "meta"}
            meta = json.loads(str(z["meta"])) if "meta" in z.files else {}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        why = "not an .npz archive" if "pickled" in str(exc) else str(exc)
        raise InputError(f"cannot read {path}: truncated, corrupted or not a spong_mj .npz file ({why})") from None
    return arrays, meta


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


def save_trajectory(path: str | Path, traj) -> Path:
    """A `rollout.Trajectory` as .npz: arrays t, q1, q2, dq1, dq2, tau, mode, energy and meta."""
    from spong_mj.model import model_name

    v = traj.verdict
    meta = dict(traj.meta)
    if "model" in meta:
        meta["model"] = model_name(meta["model"])
    meta["verdict"] = {k: (None if isinstance(val, float) and np.isnan(val) else val)
                       for k, val in ((k, np.asarray(x).item()) for k, x in v._asdict().items())}
    arrays = {"t": traj.t, "q1": traj.q1, "q2": traj.q2, "dq1": traj.dq1, "dq2": traj.dq2,
              "tau": traj.tau, "mode": traj.mode, "energy": traj.energy}
    return save_npz(path, arrays, meta)


def load_trajectory(path: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    arrays, meta = load_npz(path)
    missing = [k for k in TRAJECTORY_ARRAYS if k not in arrays]
    if missing:
        raise InputError(f"{path} is not a spong_mj trajectory: missing arrays {', '.join(missing)}")
    return arrays, meta


def provenance() -> dict:
    """Package versions, device, git revision and host: what every result records."""
    import importlib.metadata as md

    import jax

    versions = {}
    for name in ("spong_mj", "mujoco", "mujoco-mjx", "jax", "jaxlib", "numpy", "scipy"):
        try:
            versions[name] = md.version(name)
        except md.PackageNotFoundError:
            versions[name] = None
    devices = jax.devices()
    return {
        "versions": versions,
        "python": platform.python_version(),
        "device": {"platform": devices[0].platform, "kind": devices[0].device_kind, "count": len(devices)},
        "host": platform.node(),
        "git_revision": git_revision(),
    }


def git_revision() -> str | None:
    """The source checkout's commit (with '-dirty' if modified), or None outside git."""
    root = Path(__file__).resolve().parents[2]
    try:
        rev = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return rev + ("-dirty" if dirty else "")


MAP_ARRAYS = ("captured", "t_capture", "final_error", "peak_torque", "peak_energy", "n_captures", "status")


def import_xarray_meanwhile() -> threading.Thread | None:
    """Start importing xarray, which `map_dataset` needs, on a thread of its own, for a caller about to wait
    for a device: JAX releases the GIL while it waits, so the import (0.3 s on the 2-core CPU, about 0.4 s on
    an H100) is then done by the time the map is assembled, and `map_dataset`'s own import waits for it where
    it is not (Python's import lock).  Not a daemon: the interpreter's exit waits for it rather than stopping
    it inside an extension module's start.  None where xarray is imported already.  A failed import is left
    to the import that needs it, which raises it."""
    if "xarray" in sys.modules:
        return None
    thread = threading.Thread(target=_import_xarray, name="spong_mj: import xarray")
    thread.start()
    return thread


def _import_xarray() -> None:
    try:
        import xarray  # noqa: F401
    except Exception:  # noqa: BLE001 - raised again, where it is needed, by map_dataset's import
        pass


def map_dataset(coords: dict[str, np.ndarray], arrays: dict[str, np.ndarray], meta: dict):
    """A gain map as an xarray.Dataset: 1-D coordinates (one per axis, in axis order), data
    variables over the leading axes (all of them; robust_fraction: the gain axes), attrs = meta
    (with meta['axes'], the axis order)."""
    import xarray as xr

    dims = tuple(coords)
    return xr.Dataset({k: (dims[:np.ndim(v)], np.asarray(v)) for k, v in arrays.items()},
                      coords={k: np.asarray(v) for k, v in coords.items()}, attrs={**meta, "axes": list(dims)})


def map_axes(ds) -> list[str]:
    """The axis names of a map, in order."""
    return list(ds.attrs.get("axes") or ds[MAP_ARRAYS[0]].dims)


def save_map(path: str | Path, ds) -> Path:
    """Write a gain map (a Dataset of `map_dataset`) atomically.

    .npz: the coordinates and arrays as named arrays, meta as a JSON string under 'meta'
    (the axis order under meta['axes']).  .nc: a netCDF (classic, via xarray's scipy
    backend) Dataset with the same names and the JSON string as attribute 'meta'.
    """
    path = Path(path)
    axes = map_axes(ds)
    meta = {**ds.attrs, "axes": axes}
    if path.suffix == ".nc":
        out = ds.copy()
        out.attrs = {"meta": json.dumps(meta, default=_json_default)}
        with atomic_path(path) as tmp:
            out.to_netcdf(tmp, engine="scipy")
        return path
    arrays = {k: ds[k].values for k in axes}
    arrays.update({k: ds[k].values for k in ds.data_vars})
    return save_npz(path, arrays, meta)


def open_map(path: str | Path):
    """A gain map (or a score map, `spong_mj.scoremap`) written by save_map (.npz or .nc, old files
    included) as a Dataset."""
    path = existing_file(path)
    if path.suffix == ".nc":
        import xarray as xr

        try:
            with xr.open_dataset(path, engine="scipy") as f:
                meta = json.loads(f.attrs["meta"])
                coords = {k: f[k].values for k in meta["axes"]}
                arrays = {k: f[k].values for k in f.data_vars}
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise InputError(f"cannot read {path} as a spong_mj gain map: {exc}") from None
    else:
        data, meta = load_npz(path)
        if "axes" not in meta or any(k not in data for k in meta["axes"]):
            raise InputError(f"{path} is not a spong_mj gain map (no 'axes' in its meta)")
        coords = {k: data[k] for k in meta["axes"]}
        arrays = {k: v for k, v in data.items() if k not in coords}
    required = ("performance", "swung_up") if meta.get("kind") == "score map" else MAP_ARRAYS
    missing = [k for k in required if k not in arrays]
    if missing:
        raise InputError(f"{path} is not a spong_mj gain map: missing arrays {', '.join(missing)}")
    shape = tuple(len(c) for c in coords.values())
    bad = [k for k, v in arrays.items() if v.shape != shape[:v.ndim]]
    if bad:
        raise InputError(f"{path} is not a consistent gain map: array {bad[0]!r} has shape {arrays[bad[0]].shape},"
                         f" its axes {shape}")
    return map_dataset(coords, arrays, meta)


def map_parts(ds) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], dict]:
    """(coords, arrays, meta) of a map Dataset as plain NumPy arrays and a dict."""
    axes = map_axes(ds)
    return {k: ds[k].values for k in axes}, {k: ds[k].values for k in ds.data_vars}, dict(ds.attrs)
