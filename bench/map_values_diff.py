"""Two maps of the same axes compared value by value (for bench/results): the verdicts' agreement
(`spong_mj.compare`), then per data variable the number of cells whose values differ and the largest
relative difference among cells captured in both maps.
    python bench/map_values_diff.py NEW.npz OLD.npz
"""

import sys

import numpy as np

import spong_mj as sm


def main(new_path: str, old_path: str) -> None:
    new, old = sm.open_map(new_path), sm.open_map(old_path)
    print(sm.compare(new, old))
    both = new["captured"].values & old["captured"].values
    for name in new.data_vars:
        a, b = new[name].values, old[name].values
        if a.shape != b.shape:
            print(f"{name}: shapes differ, {a.shape} vs {b.shape}")
            continue
        same = (a == b) | (np.isnan(a) & np.isnan(b)) if a.dtype.kind == "f" else a == b
        where = both & ~same if a.shape == both.shape else np.zeros(a.shape, bool)
        rel = float(np.max(np.abs(a[where] - b[where]) / np.maximum(np.abs(b[where]), 1e-30))) if where.any() else 0.0
        scope = f"in captured cells {int(where.sum())}, max rel there {rel:.2e}" if a.shape == both.shape else "(per gain cell)"
        print(f"{name}: differ in {int((~same).sum())} of {same.size} cells; {scope}")


if __name__ == "__main__":
    main(*sys.argv[1:3])
