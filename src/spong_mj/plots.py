"""Matplotlib helpers shared by the figures, the gain maps and the basin slices (Agg backend)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from spong_mj.controllers import BALANCE  # noqa: E402
from spong_mj.params import AcrobotParams  # noqa: E402

SWING_COLOR = "#1f5fb4"
BALANCE_COLOR = "#d2691e"


def save(fig, path: str | Path) -> Path:
    """Save a figure atomically (PNG) and close it."""
    from spong_mj.results import atomic_path

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, bbox_inches="tight", format="png")
    plt.close(fig)
    return path


def link_points(params: AcrobotParams, q1, q2):
    """Shoulder, elbow and tip (x, z) for paper angles (arrays): shapes (..., 3, 2)."""
    q1, q2 = np.asarray(q1), np.asarray(q2)
    elbow = np.stack([params.l1 * np.cos(q1), params.l1 * np.sin(q1)], -1)
    tip = elbow + np.stack([params.l2 * np.cos(q1 + q2), params.l2 * np.sin(q1 + q2)], -1)
    return np.stack([np.zeros_like(elbow), elbow, tip], -2)


def stick_strip(ax, t, x, mode, params: AcrobotParams, n: int = 14, t_range=None):
    """The Acrobot drawn at n instants side by side (like the paper's swing-up figures).

    Frames in swing-up mode are blue, in balance mode orange; each is labelled with its time.
    """
    lo, hi = t_range or (t[0], t[-1])
    times = np.linspace(lo, hi, n)
    idx = np.searchsorted(t, times).clip(0, len(t) - 1)
    reach = params.l1 + params.l2
    spacing = 1.15 * reach
    for j, k in enumerate(idx):
        pts = link_points(params, x[k, 0], x[k, 1]) + [j * spacing, 0.0]
        color = BALANCE_COLOR if mode[k] == BALANCE else SWING_COLOR
        ax.plot(pts[:, 0], pts[:, 1], "-", color=color, lw=2.2, solid_capstyle="round")
        ax.plot(pts[0, 0], pts[0, 1], "ko", ms=3)
        ax.plot(pts[2, 0], pts[2, 1], "o", color="#c0158f", ms=3.5)
        ax.text(j * spacing, -reach - 0.35, f"{t[k]:.2f} s", ha="center", va="top", fontsize=7)
    ax.axhline(0, color="0.8", lw=0.6, zorder=0)
    ax.set_aspect("equal")
    ax.set_xlim(-reach - 0.2, (n - 1) * spacing + reach + 0.2)
    ax.set_ylim(-reach - 0.9, reach + 0.2)
    ax.axis("off")
    ax.plot([], [], "-", color=SWING_COLOR, label="swing-up")
    ax.plot([], [], "-", color=BALANCE_COLOR, label="LQR balance")
    ax.legend(loc="upper left", fontsize=7, frameon=False, ncol=2)


def mark_switches(ax, t, mode, label: bool = True):
    """Vertical lines where the supervisor switched mode."""
    idx = np.nonzero(np.diff(mode) != 0)[0] + 1
    for i, k in enumerate(idx):
        to_balance = mode[k] == BALANCE
        ax.axvline(t[k], color=BALANCE_COLOR if to_balance else SWING_COLOR, ls="--", lw=1,
                   label=("switch to LQR" if to_balance else "release") if label and i < 2 else None)


def wrap_2pi(a):
    """Angles modulo 2 pi, in [0, 2 pi), with NaN at the wrap so plots show jumps as gaps."""
    w = np.mod(a, 2 * np.pi)
    jumps = np.abs(np.diff(w)) > np.pi
    w = w.astype(float).copy()
    w[1:][jumps] = np.nan
    return w


def wrap_pi(a):
    """Angles in [-pi, pi), with NaN at the wrap."""
    w = (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi
    jumps = np.abs(np.diff(w)) > np.pi
    w = w.astype(float).copy()
    w[1:][jumps] = np.nan
    return w
