"""Result files: trajectories and gain maps, with their metadata, written atomically.

Every file carries a JSON string under the key `meta` (configuration, parameters,
integrator, dtype, versions, model hash, git revision, ...).  Writes go to a
temporary file in the same folder and are renamed into place, so a file that
exists is complete.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np

from spong_mj.core.errors import InputError
from spong_mj.core.files import _json_default, atomic_path, check_writable, existing_file, load_npz, save_npz

TRAJECTORY_ARRAYS = ("t", "q1", "q2", "dq1", "dq2", "tau", "mode", "energy")


def save_trajectory(path: str | Path, traj) -> Path:
    """A `Trajectory` as .npz: arrays t, q1, q2, dq1, dq2, tau, mode, energy and meta."""
    from spong_mj.model.mjcf import model_name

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
    root = Path(__file__).resolve().parents[3]
    try:
        rev = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return rev + ("-dirty" if dirty else "")


MAP_ARRAYS = ("captured", "t_capture", "final_error", "peak_torque", "peak_energy", "n_captures", "status")


def map_dtypes(dtype: str) -> dict[str, str]:
    """The verdict arrays' dtypes in a map computed in `dtype` (float32 or float64)."""
    return {k: {"captured": "bool", "n_captures": "int32", "status": "int32"}.get(k, dtype) for k in MAP_ARRAYS}


def map_dataset(coords: dict[str, np.ndarray], arrays: dict[str, np.ndarray], meta: dict):
    """A gain map as an xarray.Dataset: 1-D coordinates (one per axis, in axis order), data
    variables over the leading axes (all of them; robust_fraction: the gain axes), attrs = meta
    (with meta['axes'], the axis order)."""
    import xarray as xr

    return xr.Dataset({k: (dims, np.asarray(v)) for (k, v), dims in zip(arrays.items(), variable_dims(coords, arrays))},
                      coords={k: np.asarray(v) for k, v in coords.items()}, attrs={**meta, "axes": list(coords)})


def variable_dims(coords: dict[str, np.ndarray], arrays: dict[str, np.ndarray]) -> list[tuple[str, ...]]:
    """The dimensions of each array of a map (in order): its leading axes."""
    dims = tuple(coords)
    return [dims[:np.ndim(v)] for v in arrays.values()]


def map_axes(ds) -> list[str]:
    """The axis names of a map, in order."""
    return list(ds.attrs.get("axes") or ds[MAP_ARRAYS[0]].dims)


def _is_dataset(value) -> bool:
    xr = sys.modules.get("xarray")  # a Dataset exists only once xarray is imported
    return xr is not None and isinstance(value, xr.Dataset)


def save_map(ds, path: str | Path) -> Path:
    """Write a gain map (a Dataset of `map_dataset`) to path atomically; returns the path.  The data
    first, as in plot_map(ds, path); the order of earlier versions, save_map(path, ds), still works,
    with a DeprecationWarning.

    .npz: the coordinates and arrays as named arrays, meta as a JSON string under 'meta'
    (the axis order under meta['axes']).  .nc: a netCDF (classic, via xarray's scipy
    backend) Dataset with the same names and the JSON string as attribute 'meta'.
    """
    if isinstance(ds, (str, os.PathLike)) and _is_dataset(path):
        warnings.warn("save_map(path, ds) is deprecated: write save_map(ds, path), the data first as in"
                      " plot_map(ds, path)", DeprecationWarning, stacklevel=2)
        ds, path = path, ds
    if not _is_dataset(ds):
        raise InputError(f"save_map(ds, path): ds must be a gain map (an xarray.Dataset), got {type(ds).__name__}")
    if not isinstance(path, (str, os.PathLike)):
        raise InputError(f"save_map(ds, path): path must be a file path (str or os.PathLike),"
                         f" got {type(path).__name__}")
    path = check_writable(path, (".npz", ".nc"))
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
    """A gain map (or a score map, `spong_mj.studies.scores.maps`) written by save_map (.npz or .nc, old files
    included) as a Dataset, or one written into a zarr store by gain_map(..., out="m.zarr"), opened lazily
    (its arrays read when indexed)."""
    if not isinstance(path, (str, os.PathLike)):
        raise InputError(f"open_map(path): path must be a file path (str or os.PathLike), got {type(path).__name__}")
    if str(path).endswith(".zarr"):
        from spong_mj.maps.zarr_store import open_zarr_map

        if not Path(path).is_dir():
            raise InputError(f"map not found: {path}")
        return open_zarr_map(Path(path))
    return map_dataset(*read_map_file(path))


def read_map_file(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], dict]:
    """A map file's (.npz or .nc) coordinates, arrays and meta, checked (its meta names its axes, the map's arrays
    are there, each over the leading axes, the axes are valid): a one-line InputError where it is not a map.
    xarray is imported for a .nc file only."""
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
    check_axes(coords, str(path))
    return coords, arrays, meta


def check_axes(coords: dict[str, np.ndarray], what: str) -> None:
    """Refuse a map whose axis holds a value that is not a finite number (no map of spong_mj's has one)."""
    for name, values in coords.items():
        values = np.asarray(values)
        if values.dtype.kind not in "iuf":
            raise InputError(f"{what}: its axis {name} holds {values.dtype} values, not numbers (not a map of"
                             " spong_mj's)")
        if not np.isfinite(values).all():
            bad = float(values[~np.isfinite(values)][0])
            raise InputError(f"{what}: its axis {name} holds {bad:g}, not a finite number (not a map of spong_mj's)")


def map_parts(ds) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], dict]:
    """(coords, arrays, meta) of a map Dataset as plain NumPy arrays and a dict."""
    axes = map_axes(ds)
    return {k: ds[k].values for k in axes}, {k: ds[k].values for k in ds.data_vars}, dict(ds.attrs)
