"""Saving and drawing a big map on the CPU, without stepping it: a synthetic N x N map of random verdicts written
as a map file (`save_map`, .npz) and its heatmap drawn whole (the PNG before coarsening) or coarsened (now),
beside the same map written chunk by chunk into a zarr store (as `gain_map(out="m.zarr")` writes it) and its
heatmap drawn from the lazily opened store.  Each variant runs in a fresh process, which reports its time and
peak memory.

    .venv/bin/python bench/zarr_saving.py [--n 4096] [--chunk 65536]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

VARIANTS = ("npz, PNG drawn whole", "npz, PNG coarsened", "zarr store, PNG coarsened")


def synthetic(n: int, seed: int = 0) -> tuple[dict, dict]:
    rng = np.random.default_rng(seed)
    captured = rng.random((n, n)) < 0.3
    arrays = {"captured": captured, "t_capture": np.where(captured, rng.random((n, n)) * 9 + 1, np.nan).astype(np.float32),
              "final_error": rng.random((n, n), np.float32), "peak_torque": rng.random((n, n), np.float32),
              "peak_energy": rng.random((n, n), np.float32), "n_captures": captured.astype(np.int32),
              "status": (rng.random((n, n)) < 0.01).astype(np.int32)}
    return {"kp": np.linspace(4, 48, n), "kd": np.linspace(1, 15, n)}, arrays


def variant(name: str, n: int, chunk: int, folder: Path) -> dict:
    """One variant in this process: the seconds to save and to draw (the arrays made beforehand)."""
    import spong_mj as sm
    from spong_mj.maps.files import map_dataset, map_dtypes
    from spong_mj.maps.zarr_store import ZarrStore, zarr_chunks
    from spong_mj.viz import plots

    meta = {k: v for k, v in sm.open_map(Path(__file__).parents[1] / "sweeps/reference/default_pfl1.npz").attrs.items()
            if k != "axes"}
    axes, arrays = synthetic(n)
    t0 = time.perf_counter()
    if name.startswith("npz"):
        ds = map_dataset(axes, arrays, meta)
        sm.save_map(ds, folder / "m.npz")
        if name.endswith("whole"):
            plots.MAX_PLOT_CELLS = n * n  # the heatmap as it was drawn before coarsening
    else:
        blocks = zarr_chunks((n, n), chunk)
        store = ZarrStore(folder / "m.zarr", {"bench": n}, axes, map_dtypes("float32"), blocks, print, create=True)
        flat = {k: v.reshape(-1) for k, v in arrays.items()}
        size = int(np.prod(blocks))
        for i in range(-(-n * n // size)):
            lo, hi = i * size, min(n * n, (i + 1) * size)
            store.save(i, {k: v[lo:hi] for k, v in flat.items()}, lo, hi)
        store.finish(meta, None)
        ds = sm.open_map(folder / "m.zarr")
    t_save = time.perf_counter() - t0
    t0 = time.perf_counter()
    plots.plot_map(ds, folder / "m.png")
    return {"save_s": t_save, "draw_s": time.perf_counter() - t0,
            "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=4096, help="cells a side (default 4096)")
    parser.add_argument("--chunk", type=int, default=65536, help="cells a chunk of the store (default 65536)")
    parser.add_argument("--variant", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.variant:
        with tempfile.TemporaryDirectory() as folder:
            print(json.dumps(variant(args.variant, args.n, args.chunk, Path(folder))))
        return
    arrays_mib = args.n * args.n * 25 / 2**20  # bytes a cell: captured 1, five arrays of 4
    print(f"{args.n} x {args.n} cells ({arrays_mib:.0f} MiB of verdict arrays), chunks of {args.chunk} cells")
    for name in VARIANTS:
        out = subprocess.run([sys.executable, __file__, "--n", str(args.n), "--chunk", str(args.chunk), "--variant",
                              name], capture_output=True, text=True, check=True).stdout.splitlines()[-1]
        r = json.loads(out)
        print(f"{name}: save {r['save_s']:.2f} s, draw {r['draw_s']:.2f} s, peak memory {r['peak_mib']:.0f} MiB")


if __name__ == "__main__":
    main()
