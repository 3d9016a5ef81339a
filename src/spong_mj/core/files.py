"""Files written whole or not at all, and the checks before writing: paths, memory, disk.

Writes go to a temporary file in the same folder and are renamed into place, so a file that exists is
complete.  `.npz` files carry a JSON string under the key `meta`."""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from spong_mj.core.errors import InputError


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
    if path.is_dir() and path.suffix != ".zarr":  # a zarr store is a folder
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
    """Bytes of memory available now (Linux: MemAvailable; else free pages), None where unknown; at most
    SPONG_MJ_MEMORY_BUDGET bytes where that is set (a per-process budget: the refusals' tests, a shared host)."""
    available = _available_memory()
    budget = os.environ.get("SPONG_MJ_MEMORY_BUDGET", "")
    if budget.isdigit():
        return int(budget) if available is None else min(available, int(budget))
    return available


def _available_memory() -> int | None:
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
