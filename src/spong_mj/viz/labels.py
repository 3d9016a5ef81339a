"""What a map's pictures say, without drawing: the gains' units, the paper's and the documented gains marked on a
Sigma1 map, the map's title, cell edges and log spacing (the PNG of `spong_mj.viz.plots` and the browser's
`spong_mj.explorer` both use them; nothing here imports matplotlib)."""

from __future__ import annotations

import textwrap
from typing import Mapping

import numpy as np

# units of the built-in laws' gains and settings (laws.Gain has no unit field; its docs name the same units)
GAIN_UNITS = {"kp": "1/s²", "kd": "1/s", "alpha": "rad", "k1": "1/s²", "k2": "1/s", "k3": "1/s²", "q1_des": "rad",
              "rho": "-"}
NOT_CAPTURED, DIVERGED_COLOR = "#d9d9d9", "black"


PAPER_GAINS = ((16.0, 8.0), (20.0, 8.0))  # Sigma1 (kp, kd) of the paper's Figs. 3 and 4


def pretty(text: str) -> str:
    """Plain-text names as the figures write them: Sigma1 -> Σ₁, x~'Sx~ -> x̃ᵀSx̃, |tau| -> |τ|."""
    return text.replace("Sigma1", "Σ₁").replace("Sigma2", "Σ₂").replace("x~'Sx~", "x̃ᵀSx̃").replace("|tau|", "|τ|")


def gain_label(name: str) -> str:
    """An axis label with the gain's unit: 'kp [1/s²]' (a name without a known unit as it is)."""
    return f"{name} [{GAIN_UNITS[name]}]" if name in GAIN_UNITS else name


def geometric(c) -> bool:
    """Whether axis values are log-spaced (3 or more, positive, constant ratio, not evenly spaced)."""
    c = np.asarray(c, float)
    if len(c) < 3 or (c <= 0).any():
        return False
    return np.allclose(np.diff(np.log(c)), np.log(c[1] / c[0])) and not np.allclose(np.diff(c), c[1] - c[0])


def edges(c: np.ndarray, log: bool = False) -> np.ndarray:
    """Cell edges for pcolormesh from cell centres (midpoints, geometric ones for a log axis; one value: +-0.5)."""
    c = np.asarray(c, float)
    if len(c) == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    if log:
        return np.exp(edges(np.log(c)))
    mid = (c[1:] + c[:-1]) / 2
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


def map_title(meta: Mapping, captured: np.ndarray) -> str:
    """Two lines of a map's metadata (its Dataset's attrs) and its captured cells: what was mapped and the capture
    rule; how much was captured, engine, dtype, duration, x0."""
    cap = np.asarray(captured)
    head = textwrap.shorten(pretty(meta["description"].split("; ")[0]), 110, placeholder=" ...")
    capture = pretty(meta.get("capture_rule", "").split(": ", 1)[-1].split(";")[0])
    return (f"{head}; {capture}\n{int(cap.sum())}/{cap.size} captured; {meta['engine']} {meta['dtype']},"
            f" {meta['config']['duration']:g} s from x0 = ({', '.join(f'{v:.3g}' for v in meta['config']['x0'])})")


def gain_marks(meta: Mapping, axis_values: Mapping[str, np.ndarray]) -> list[tuple[str, list[tuple[float, float]],
                                                                                 str]]:
    """The marks of a Sigma1 map (its metadata, with 'axes', and each axis's values) whose first two gain axes of
    more than one value are (kp, kd): the paper's (16, 8), (20, 8) and the documented setting where they lie on the
    map, as (label, [(kp, kd), ...], colour)."""
    from spong_mj.maps.analysis import gain_names

    names = [n for n in gain_names(meta["axes"]) if len(axis_values[n]) > 1]
    if names[:2] != ["kp", "kd"] or meta.get("config", {}).get("controller") != "pfl1":
        return []
    x, y = np.asarray(axis_values["kd"], float), np.asarray(axis_values["kp"], float)
    ex, ey = edges(x, geometric(x)), edges(y, geometric(y))
    marks = []
    paper = [(kp, kd) for kp, kd in PAPER_GAINS if ex.min() <= kd <= ex.max() and ey.min() <= kp <= ey.max()]
    if paper:
        marks.append(("paper's gains " + ", ".join(f"({kp:g}, {kd:g})" for kp, kd in paper), paper, "#ff4d4d"))
    documented = _documented_gains(meta)
    if documented and ex.min() <= documented[1] <= ex.max() and ey.min() <= documented[0] <= ey.max():
        marks.append((f"documented gains ({documented[0]:g}, {documented[1]:g})", [documented], "#ffd84d"))
    return marks


def _documented_gains(meta: dict) -> tuple[float, float] | None:
    from spong_mj.control.laws import PFL1

    return (PFL1.gains[0].default, PFL1.gains[1].default) if meta.get("config", {}).get("controller") == "pfl1" \
        else None
