"""A gain map as a zarr (v3) store, written where it is computed: `gain_map(..., out="m.zarr")`.

The store is a folder holding one chunked, compressed (zstd, CRC32C-checked) array per verdict over the map's
axes, the axes as coordinate arrays, a `done` flag per chunk and, in the group's attributes, the manifest (what
the map is: its configuration's fingerprint, the physics hash, the cell count, the chunk) and, once complete, the
metadata of a map file.  A chunk of the computation is one chunk of every array (`zarr_chunks` aligns them: whole
trailing axes and a divisor of the next), so each process of a distributed run writes its own chunks straight into
the store, never another's; its flag is set after its arrays, so a chunk cut short by a kill is computed again on
resume.  Nothing is assembled in memory: the robust fraction is reduced slab by slab, and `open_map` opens the
store lazily (xarray's zarr backend).
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from spong_mj.core.errors import InputError
from spong_mj.core.files import _json_default

SLAB_BYTES = 64 << 20  # what one step of the robust fraction's reduction reads
WRITES_IN_FLIGHT = 2  # chunks handed to the writer thread and not yet written


def zarr_chunks(shape: Sequence[int], target: int) -> tuple[int, ...]:
    """The chunk shape of a map of `shape` for about `target` cells a chunk (at most target, at least one cell):
    whole trailing axes, then the largest divisor of the next axis that fits, ones before; so that the map's
    flat chunk i (cells i c .. (i + 1) c in C order) is exactly the store's chunk i in C order."""
    shape = tuple(int(n) for n in shape)
    cells, j = 1, len(shape)
    while j > 0 and cells * shape[j - 1] <= max(1, target):
        cells *= shape[j - 1]
        j -= 1
    if j == 0:
        return shape
    n = shape[j - 1]
    r = max(d for d in range(1, n + 1) if n % d == 0 and d * cells <= max(1, target))
    return (1,) * (j - 1) + (r,) + shape[j:]


def compressors() -> list:
    """zstd, then a CRC32C checksum: a chunk cut short or corrupted fails to decode instead of reading wrong."""
    from zarr.codecs import Crc32cCodec, ZstdCodec

    return [ZstdCodec(level=3), Crc32cCodec()]


def is_zarr(path) -> bool:
    return str(path).endswith(".zarr")


def unfinished(path: Path) -> bool:
    """Whether `path` is a zarr store of a map whose chunks are not all done yet."""
    import zarr

    try:
        return not zarr.open_group(path, mode="r").attrs.get("complete")
    except (FileNotFoundError, ValueError, OSError):
        return False


def set_meta(path: Path, meta: dict) -> None:
    """Replace the metadata of a complete zarr map (e.g. with the cells `verify_map` re-simulated)."""
    import zarr

    zarr.open_group(path, mode="r+").attrs["meta"] = json.dumps(dict(meta), default=_json_default)


def remove_store(path: Path) -> None:
    """Remove a zarr store (force=True); a folder that is not one is refused, never removed."""
    if not (Path(path) / "zarr.json").is_file():
        raise InputError(f"out {path} is a folder that is not a zarr store: choose another out", options=("out",))
    shutil.rmtree(path)


class ZarrStore:
    """The store of one map at `path` (created if missing; resumed if it holds the same manifest)."""

    def __init__(self, path: str | Path, manifest: dict, axes: Mapping[str, Sequence[float]],
                 arrays: Mapping[str, str], chunks: tuple[int, ...], log: Callable[[str], None], *, create: bool):
        import zarr

        self.path = Path(path)
        self.manifest = manifest
        self.axes = {k: np.asarray(v, float) for k, v in axes.items()}
        self.shape = tuple(len(v) for v in self.axes.values())
        self.chunks = chunks
        self.grid = tuple(math.ceil(s / c) for s, c in zip(self.shape, chunks))
        self.log = log
        self._writer, self._pending = None, []
        if create and not self.path.exists():
            self._create(arrays)
        try:
            self.group = zarr.open_group(self.path, mode="r+")
        except (FileNotFoundError, ValueError, OSError) as exc:
            raise InputError(f"{self.path} is not a zarr store of a gain map: {exc}") from None
        if self.group.attrs.get("manifest") != json.loads(json.dumps(manifest)):
            raise InputError(f"{self.path} holds a zarr map of a different configuration (or chunk size, or number of"
                             " devices); rerun that command on the same machine to finish it, or delete the folder")
        self.done = self._finished()
        if self.done and not self.group.attrs.get("complete"):
            log(f"resuming: {len(self.done)} finished chunk(s) found in {self.path}")

    def _create(self, arrays: Mapping[str, str]) -> None:
        import zarr

        try:
            group = zarr.open_group(self.path, mode="w-")
        except (OSError, ValueError) as exc:
            raise InputError(f"cannot create the zarr store {self.path}: {exc}") from None
        names = tuple(self.axes)
        for name, values in self.axes.items():
            group.create_array(name, data=values, dimension_names=[name])
        for name, dtype in arrays.items():
            group.create_array(name, shape=self.shape, chunks=self.chunks, dtype=dtype, fill_value=0,
                               dimension_names=list(names), compressors=compressors())
        group.create_array("done", shape=(math.prod(self.grid),), chunks=(1,), dtype="bool", fill_value=False,
                           dimension_names=["chunk"])
        group.attrs["manifest"] = json.loads(json.dumps(self.manifest))
        group.attrs["variables"] = list(arrays)  # the Dataset's order

    def _finished(self) -> set[int]:
        done_flags = self.group["done"]
        try:
            flags = done_flags[:]
        except Exception:  # noqa: BLE001 (a flag cut short by a kill: read them one by one)
            flags = np.zeros(done_flags.shape, bool)
            for i in range(done_flags.shape[0]):
                try:
                    flags[i] = done_flags[i]
                except Exception:  # noqa: BLE001
                    self.log(f"warning: chunk {i}'s flag in {self.path} is unreadable; computing that chunk again")
        return {int(i) for i in np.flatnonzero(flags)}

    def block(self, i: int) -> tuple[slice, ...]:
        """The store's index of the map's flat chunk i."""
        index = np.unravel_index(i, self.grid)
        return tuple(slice(b * c, min((b + 1) * c, s)) for b, c, s in zip(index, self.chunks, self.shape))

    def save(self, i: int, result: Mapping[str, np.ndarray], lo: int, hi: int) -> None:
        """Write flat chunk i (cells lo..hi, C order) of every array, then its flag, on the store's writer thread
        while the next chunk is computed (at most WRITES_IN_FLIGHT chunks wait, so memory stays bounded); an error
        of a write is raised by a later save or by flush()."""
        import concurrent.futures

        if self._writer is None:
            self._writer = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="spong_mj-zarr")
        while len(self._pending) >= WRITES_IN_FLIGHT:
            self._pending.pop(0).result()
        self._pending.append(self._writer.submit(self._write, i, result, lo, hi))

    def flush(self) -> None:
        """Wait for the chunks still being written (raising a write's error); the writer thread then ends."""
        try:
            while self._pending:
                self._pending.pop(0).result()
        finally:
            if self._writer is not None:
                self._writer.shutdown()
                self._writer = None

    def _write(self, i: int, result: Mapping[str, np.ndarray], lo: int, hi: int) -> None:
        where = self.block(i)
        shape = tuple(s.stop - s.start for s in where)
        if math.prod(shape) != hi - lo:
            raise ValueError(f"chunk {i}: {hi - lo} cells for a block of {shape}")
        for name, values in result.items():
            self.group[name][where] = np.asarray(values).reshape(shape)
        self.group["done"][i] = True
        self.done.add(i)

    def finish(self, meta: dict, n_gain_axes: int | None) -> None:
        """Mark the map complete with its metadata; with n_gain_axes (plants or seeds vary), first the robust
        fraction: the captured share over the other axes, reduced slab by slab along the first axis."""
        self.flush()
        if n_gain_axes is not None:
            gain_shape = self.shape[:n_gain_axes]
            names = list(self.axes)[:n_gain_axes]
            fraction = self.group.require_array("robust_fraction", shape=gain_shape, chunks=self.chunks[:n_gain_axes],
                                                dtype="float64", fill_value=0.0, dimension_names=names,
                                                compressors=compressors())
            captured = self.group["captured"]
            row = math.prod(self.shape[1:])
            step = max(1, SLAB_BYTES // max(row, 1))
            for a in range(0, self.shape[0], step):
                b = min(self.shape[0], a + step)
                part = np.asarray(captured[a:b]).reshape((b - a,) + gain_shape[1:] + (-1,))
                fraction[a:b] = part.mean(-1)
            self.group.attrs["variables"] = [*self.group.attrs["variables"], "robust_fraction"]
        self.group.attrs["meta"] = json.dumps({**meta, "axes": list(self.axes)}, default=_json_default)
        self.group.attrs["complete"] = True

    def remove(self) -> None:
        self.flush()
        shutil.rmtree(self.path, ignore_errors=True)


def open_zarr_map(path: Path):
    """A complete zarr map as a lazily read Dataset (coordinates: the axes; attrs: its metadata)."""
    import xarray as xr

    try:
        ds = xr.open_zarr(path, consolidated=False, chunks=None, drop_variables=["done"])
    except (OSError, ValueError, KeyError) as exc:
        raise InputError(f"cannot read {path} as a spong_mj gain map: {exc}") from None
    if not ds.attrs.get("complete"):
        raise InputError(f"{path} is an unfinished map (its chunks so far): the command that made it resumes it")
    meta = json.loads(ds.attrs["meta"])
    ds = ds[list(ds.attrs["variables"])]  # in the order of a map file's
    ds.attrs = {**meta, "axes": list(meta["axes"])}
    return ds
