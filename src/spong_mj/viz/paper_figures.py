"""The paper's Figs. 2-7 reproduced on the MuJoCo model, as PNGs (`python -m spong_mj.figures`).

fig2: phase portrait of the zero dynamics, eq. (23).  fig3, fig4: Sigma1 responses
for (kp, kd) = (16, 8) and (20, 8) without the LQR.  fig3_4_orbits: which
zero-dynamics orbit Sigma1 settles on, against kp.  fig5: Sigma1 swing-up and LQR
capture.  fig6: Sigma2 swing-up and LQR capture.  fig7: total energy during the
Sigma2 swing-up.  energy: the energy-shaping swing-up.  compare: Sigma1, Sigma2 and energy shaping side by side (gain
maps on the analytic JAX engine; their files go beside the figure, compare_*.npz).  Single
closed loops run on MuJoCo C (RK4, dt = 1 ms).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence

import matplotlib
import numpy as np

from spong_mj.control.supervisor import ControllerConfig
from spong_mj.core.options import Option, declare
from spong_mj.engines.trajectory import Trajectory, simulate
from spong_mj.model import analytic
from spong_mj.model.mjcf import AcrobotModel
from spong_mj.model.params import MODEL_OPTION, Lumped
from spong_mj.viz.plots import (
    NOT_CAPTURED,
    Figure,
    colormap,
    edges,
    gain_label,
    mark_switches,
    pretty,
    save,
    status_legend,
    stick_strip,
    wrap_2pi,
    wrap_pi,
)

HANGING = np.array([-np.pi / 2, 0.0, 0.0, 0.0])
H_UNIT = "kg² m⁴/s²"  # of the zero dynamics' first integral H
NEAR_HANGING = np.array([-np.pi / 2 + 0.1, 0.0, 0.0, 0.0])


def zero_dynamics_integral(c: Lumped, q2, dq2):
    """First integral of eq. (23): H = 1/2 d12^2 dq2^2 + theta5 g (theta2 cos q2 + theta3 cos^2 q2 / 2).

    d/dt (1/2 d12^2 dq2^2) = d12 dq2 (d12 q2'' + d12' dq2^2) = theta5 g sin(q2) d12 dq2 along (23),
    which the potential term cancels.  H = H(0, 0) on the homoclinic orbit of the saddle.
    """
    d12 = c.theta2 + c.theta3 * np.cos(q2)
    return 0.5 * d12**2 * dq2**2 + c.theta5 * c.g * (c.theta2 * np.cos(q2) + 0.5 * c.theta3 * np.cos(q2) ** 2)


def separatrix_level(c: Lumped) -> float:
    return float(zero_dynamics_integral(c, 0.0, 0.0))


def fig2(model: AcrobotModel, out: Path) -> Path:
    """Phase portrait of eq. (23): saddle at (0, 0), centre at (pi, 0), the homoclinic orbits."""
    c = model.params.lumped()
    q2 = np.linspace(-np.pi, 2 * np.pi, 400)
    dq2 = np.linspace(-7, 7, 300)
    Q, D = np.meshgrid(q2, dq2)
    flow = analytic.zero_dynamics(c, np.stack([Q, D], -1))
    fig = Figure(figsize=(8, 5))
    ax = fig.subplots()
    speed = np.hypot(flow[..., 0], flow[..., 1] / 5)
    ax.streamplot(Q, D, flow[..., 0], flow[..., 1], color=speed, cmap="Blues", density=1.3, linewidth=0.8,
                  arrowsize=0.8)
    H = zero_dynamics_integral(c, Q, D)
    Hs = separatrix_level(c)
    ax.contour(Q, D, H, levels=[Hs], colors="#c0392b", linewidths=1.8)
    ax.plot([], [], color="#c0392b", lw=1.8, label="homoclinic orbits (H = H(0, 0))")
    for q in (0.0, 2 * np.pi):
        ax.plot(q, 0, "s", color="#c0392b", ms=7, label="saddle" if q == 0 else None)
    for q in (-np.pi, np.pi):
        ax.plot(q, 0, "o", color="#2c7a2c", ms=7, label="centre" if q > 0 else None)
    ax.set_xlabel(r"$q_2$ [rad]")
    ax.set_ylabel(r"$\dot q_2$ [rad/s]")
    ax.set_xticks(np.pi * np.array([-1, -0.5, 0, 0.5, 1, 1.5, 2]),
                  [r"$-\pi$", r"$-\pi/2$", "0", r"$\pi/2$", r"$\pi$", r"$3\pi/2$", r"$2\pi$"])
    ax.set_title("Fig. 2: zero dynamics of Σ₁ with $q_1 \\equiv \\pi/2$, eq. (23)")
    ax.legend(loc="upper right", fontsize=8)
    return save(fig, out / "fig2_zero_dynamics.png")


def _sigma1_response(model: AcrobotModel, kp: float, kd: float, duration: float = 20.0) -> Trajectory:
    cfg = ControllerConfig.for_law("pfl1", kp=kp, kd=kd, switch=False)
    return simulate(model, cfg, HANGING, duration)


def _response_figure(model: AcrobotModel, traj: Trajectory, number: int, out: Path) -> Path:
    c = model.params.lumped()
    kp, kd = traj.meta["controller"]["kp"], traj.meta["controller"]["kd"]
    H = zero_dynamics_integral(c, traj.q2, traj.dq2) - separatrix_level(c)
    steady = "rotates (outside the homoclinic orbit)" if H[-1] > 0 else "oscillates about the centre (pi, 0)"
    fig = Figure(figsize=(11, 6.5))
    grid = fig.add_gridspec(2, 2, width_ratios=(1.6, 1))
    ax1 = fig.add_subplot(grid[0, 0])
    ax1.plot(traj.t, traj.q1, color="#1f5fb4", label=r"$q_1$")
    ax1.axhline(np.pi / 2, color="0.5", ls=":", lw=1, label=r"$q_1^d = \pi/2$")
    ax1.set_ylabel(r"$q_1$ [rad]")
    ax1.legend(fontsize=8, loc="lower right")
    ax2 = fig.add_subplot(grid[1, 0], sharex=ax1)
    ax2.plot(traj.t, wrap_2pi(traj.q2), color="#d2691e", lw=1)
    ax2.set_ylabel(r"$q_2$ mod $2\pi$ [rad]")
    ax2.set_xlabel("t [s]")
    ax3 = fig.add_subplot(grid[:, 1])
    late = traj.t >= traj.t[-1] / 2
    ax3.plot(wrap_2pi(traj.q2[late]), traj.dq2[late], color="#d2691e", lw=1, label="second half of the run")
    q = np.linspace(0, 2 * np.pi, 400)
    D = np.linspace(-1.2 * np.abs(traj.dq2[late]).max() - 1, 1.2 * np.abs(traj.dq2[late]).max() + 1, 300)
    Qg, Dg = np.meshgrid(q, D)
    ax3.contour(Qg, Dg, zero_dynamics_integral(c, Qg, Dg), levels=[separatrix_level(c)], colors="#c0392b")
    ax3.plot([], [], color="#c0392b", label="homoclinic orbit")
    ax3.set_xlabel(r"$q_2$ mod $2\pi$ [rad]")
    ax3.set_ylabel(r"$\dot q_2$ [rad/s]")
    ax3.legend(fontsize=8, loc="upper right")
    fig.suptitle(f"Fig. {number}: Σ₁ response, $k_p$ = {kp:g}, $k_d$ = {kd:g}, from the hanging rest, no LQR.\n"
                 f"Steady state: link 2 {steady}; H - H_sep = {H[-1]:+.2f} {H_UNIT} (peak |τ| {np.abs(traj.tau).max():.0f} N m)",
                 fontsize=10)
    return save(fig, out / f"fig{number}_sigma1_kp{kp:g}_kd{kd:g}.png")


def fig3(model: AcrobotModel, out: Path) -> Path:
    return _response_figure(model, _sigma1_response(model, 16.0, 8.0), 3, out)


def fig4(model: AcrobotModel, out: Path) -> Path:
    return _response_figure(model, _sigma1_response(model, 20.0, 8.0), 4, out)


def orbit_levels(model: AcrobotModel, kps: np.ndarray, kds: Sequence[float], x0=HANGING, duration: float = 8.0):
    """H - H_sep that Sigma1 (no switch) settles on, for each (kd, kp): shape (len(kds), len(kps)).

    Runs the batch on the JAX analytic engine (float64), validated against MuJoCo.
    """
    import jax
    import jax.numpy as jnp

    from spong_mj.control.metrics import SuccessRule
    from spong_mj.control.supervisor import compile_controller, with_values
    from spong_mj.engines.rollout import cast_floats, make_plant, rollout_jit

    law, gains, nominal = compile_controller(ControllerConfig.for_law("pfl1", switch=False), model.params)
    engine, plant = make_plant("analytic", model, model.params, jnp.float64)
    KD, KP = np.meshgrid(np.asarray(kds, float), np.asarray(kps, float), indexing="ij")
    batch = with_values(gains, {"kp": jnp.asarray(KP.ravel()), "kd": jnp.asarray(KD.ravel())})
    batch = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(jnp.asarray(a, jnp.float64), KP.size), batch)
    n = int(round(duration / 1e-3))

    def final_state(g):
        _, (x, *_rest) = rollout_jit(engine, law, SuccessRule(), n, 1e-3, True, plant, g, cast_floats(nominal, jnp.float64),
                                     jnp.asarray(x0, jnp.float64))
        return x[-1]

    xf = np.asarray(jax.jit(jax.vmap(final_state))(batch))
    c = model.params.lumped()
    return (zero_dynamics_integral(c, xf[:, 1], xf[:, 3]) - separatrix_level(c)).reshape(KP.shape)


def fig3_4_orbits(model: AcrobotModel, out: Path) -> Path:
    """Which orbit of eq. (23) Sigma1 reaches from the hanging rest, against kp (rotation iff H > H_sep)."""
    kps = np.linspace(4, 40, 73)
    kds = (4.0, 8.0, 12.0)
    levels = orbit_levels(model, kps, kds)
    fig = Figure(figsize=(8, 4.5))
    ax = fig.subplots()
    for kd, row in zip(kds, levels):
        ax.plot(kps, row, label=f"$k_d$ = {kd:g} 1/s")
    ax.axhline(0, color="#c0392b", lw=1.2, label="homoclinic orbit: H = H_sep")
    for kp in (16, 20):
        ax.axvline(kp, color="0.6", ls=":", lw=1)
        ax.text(kp, 1.5, f" paper's $k_p$ = {kp}", rotation=90, fontsize=7, va="bottom")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_xlabel("$k_p$ [1/s²]")
    ax.set_ylabel(f"$H - H_{{sep}}$ after 8 s [{H_UNIT}] (symlog)")
    ax.set_title("Σ₁ from the hanging rest: above 0 link 2 rotates, below it oscillates about (π, 0)", fontsize=9)
    ax.legend(fontsize=8)
    return save(fig, out / "fig3_4_orbit_vs_kp.png")


def _swing_up_figure(model: AcrobotModel, traj: Trajectory, title: str, strip_range, out: Path, name: str,
                     whole: bool = False) -> Path:
    """Angles, torque and the strip of frames over strip_range, on one time axis; whole: the angles and the
    torque over the whole run, strip_range shaded on them and the strip on its own time axis."""
    fig = Figure(figsize=(12, 8))
    grid = fig.add_gridspec(3, 1, height_ratios=(1, 0.8, 1.25), hspace=0.45)
    ax1 = fig.add_subplot(grid[0])
    ax1.plot(traj.t, wrap_pi(traj.q1), color="#1f5fb4", lw=1, label=r"$q_1$ (wrapped)")
    ax1.plot(traj.t, wrap_pi(traj.q2), color="#d2691e", lw=1, label=r"$q_2$ (wrapped)")
    ax1.axhline(np.pi / 2, color="0.6", ls=":", lw=1)
    mark_switches(ax1, traj.t, traj.mode)
    ax1.set_ylabel("angle [rad]")
    ax2 = fig.add_subplot(grid[1], sharex=ax1)
    ax2.plot(traj.t, traj.tau, color="0.25", lw=0.8)
    mark_switches(ax2, traj.t, traj.mode, label=False)
    ax2.set_ylabel(r"$\tau$ [N m]")
    ax2.set_xlabel("t [s]")
    if whole:
        for ax in (ax1, ax2):
            ax.axvspan(*strip_range, color="0.92", zorder=0, label="the frames below" if ax is ax1 else None)
        shown = ""
    else:
        ax1.set_xlim(*strip_range)
        shown = f" (shown: {strip_range[0]:g}-{strip_range[1]:.2f} s of {traj.t[-1]:g} s)"
    ax1.legend(fontsize=8, loc="lower right", ncol=4)
    ax3 = fig.add_subplot(grid[2], sharex=None if whole else ax1)
    stick_strip(ax3, traj.t, traj.x, traj.mode, model.params, n=14, t_range=strip_range)
    mark_switches(ax3, traj.t, traj.mode, label=False)
    v = traj.verdict
    status = (f"captured at t = {float(v.t_capture):.2f} s" if bool(v.captured) else "NOT captured")
    fig.suptitle(pretty(f"{title}: {status}; peak |tau| = {float(v.peak_torque):.0f} N m{shown}\n"
                        f"{traj.meta['description']}"), fontsize=9)
    return save(fig, out / name)


def sigma1_swing_up(model: AcrobotModel) -> Trajectory:
    return simulate(model, ControllerConfig.for_law("pfl1"), NEAR_HANGING, 8.0)


def sigma2_swing_up(model: AcrobotModel) -> Trajectory:
    return simulate(model, ControllerConfig.for_law("pfl2"), NEAR_HANGING, 50.0)


def fig5(model: AcrobotModel, out: Path) -> Path:
    traj = sigma1_swing_up(model)
    end = float(traj.verdict.t_capture) + 1.0 if bool(traj.verdict.captured) else 3.0
    return _swing_up_figure(model, traj, "Fig. 5: swing-up with Σ₁ and LQR capture", (0.0, end), out,
                            "fig5_sigma1_swing_up.png")


def fig6_fig7(model: AcrobotModel, out: Path) -> list[Path]:
    traj = sigma2_swing_up(model)
    tc = float(traj.verdict.t_capture) if bool(traj.verdict.captured) else traj.t[-1]
    p6 = _swing_up_figure(model, traj, "Fig. 6: swing-up with Σ₂ and LQR capture",
                          (max(0.0, tc - 6.0), min(traj.t[-1], tc + 1.5)), out, "fig6_sigma2_swing_up.png", whole=True)
    c = model.params.lumped()
    e_top = float(analytic.upright_energy(c))
    fig = Figure(figsize=(10, 4.5))
    ax = fig.subplots()
    ax.plot(traj.t, traj.energy, color="#1f5fb4", lw=1, label="total energy E = T + V")
    turning = np.nonzero(np.diff(np.sign(traj.dq1)) != 0)[0]
    turning = turning[traj.mode[turning] == 0]
    ax.plot(traj.t[turning], traj.energy[turning], ".", color="#d2691e", ms=4, label="at each turning point of link 1")
    ax.axhline(e_top, color="#c0392b", ls="--", lw=1, label=f"upright rest E_top = {e_top:.2f} J")
    ax.axhline(-e_top, color="0.5", ls=":", lw=1, label=f"hanging rest -E_top = {-e_top:.2f} J")
    mark_switches(ax, traj.t, traj.mode)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("E [J]")
    ax.set_title("Fig. 7: total energy during the Σ₂ swing-up (potential zero at the pivot's height)",
                 fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    p7 = save(fig, out / "fig7_energy.png")
    return [p6, p7]


def fig_energy_shaping(model: AcrobotModel, out: Path) -> Path:
    """Swing-up with the energy-shaping law (documented gains) and LQR capture."""
    traj = simulate(model, ControllerConfig.for_law("energy"), NEAR_HANGING, 8.0)
    end = float(traj.verdict.t_capture) + 1.0 if bool(traj.verdict.captured) else 4.0
    return _swing_up_figure(model, traj, "Beyond the paper: energy-shaping swing-up and LQR capture", (0.0, end), out,
                            "fig_energy_shaping_swing_up.png")


COMPARE_AXES = {  # the two main gains of each law, on grids of the same size
    "pfl1": {"kp": (4.0, 48.0), "kd": (1.0, 15.0)},
    "pfl2": {"kp": (20.0, 140.0), "alpha": (0.2, 1.0)},
    "energy": {"k1": (0.5, 8.0), "k3": (5.0, 50.0)},
}


def compare_maps(maps_dir: Path, n: int = 24, duration: float = 60.0, engine: str = "analytic",
                 progress: Callable[[str, int, int], None] | None = None):
    """Sigma1, Sigma2 and energy shaping on n x n grids of their two main gains, same horizon and x0.
    progress(law, cells_done, n_cells): called as each map runs (see `gain_map`)."""
    from spong_mj.maps.files import map_parts
    from spong_mj.maps.gain_map import gain_map

    maps = {}
    for law, axes in COMPARE_AXES.items():
        values = {name: np.linspace(lo, hi, n) for name, (lo, hi) in axes.items()}
        maps_dir.mkdir(parents=True, exist_ok=True)
        report = None if progress is None else lambda done, total, _rate, law=law: progress(law, done, total)
        maps[law] = map_parts(gain_map(law, **values, duration=duration, engine=engine,
                                       out=maps_dir / f"compare_{law}.npz", progress=report, log=lambda *_: None,
                                       compile_cache=False))  # the command's cache setting stands
    return maps


def fig_compare(model: AcrobotModel, out: Path, maps_dir: Path | None = None, n: int = 24, duration: float = 60.0,
                engine: str = "analytic", progress: Callable[[str, int, int], None] | None = None) -> Path:
    """One PNG: capture maps (time to capture) and peak torque of the three swing-up laws side by side;
    the maps are written to maps_dir (default: beside the figure); progress as in `compare_maps`."""
    maps = compare_maps(maps_dir or out, n, duration, engine, progress)
    names = {"pfl1": "Σ₁ (non-collocated PFL)", "pfl2": "Σ₂ (collocated PFL, atan)",
             "energy": "energy shaping"}
    fig = Figure(figsize=(15, 8.5), layout="constrained")
    axs = fig.subplots(2, 3)
    t_all = np.concatenate([np.where(a["captured"], a["t_capture"], np.nan).ravel() for _, a, _ in maps.values()])
    t_max = np.nanmax(t_all) if np.isfinite(t_all).any() else 1.0
    for col, (law, (coords, arrays, meta)) in enumerate(maps.items()):
        ya, xa = list(COMPARE_AXES[law])
        y, x = coords[ya], coords[xa]
        cap = arrays["captured"].reshape(len(y), len(x))
        t = np.where(cap, arrays["t_capture"].reshape(cap.shape), np.nan)
        torque = np.where(cap, arrays["peak_torque"].reshape(cap.shape), np.nan)
        cmap_t = colormap("viridis_r").with_extremes(bad=NOT_CAPTURED)
        cmap_u = colormap("magma_r").with_extremes(bad=NOT_CAPTURED)
        im_t = axs[0, col].pcolormesh(edges(x), edges(y), np.ma.masked_invalid(t), cmap=cmap_t, vmin=0,
                                      vmax=t_max, shading="flat")
        im_u = axs[1, col].pcolormesh(edges(x), edges(y), np.ma.masked_invalid(torque), cmap=cmap_u,
                                      norm=matplotlib.colors.LogNorm(vmin=10, vmax=1000), shading="flat")
        fixed = ", ".join(f"{k} = {meta['controller'][k]:g}" for k in ("kd", "k2") if k in meta["controller"]
                          and k not in COMPARE_AXES[law] and k in ControllerConfig.for_law(law).gain_names())
        axs[0, col].set_title(f"{names[law]}: {int(cap.sum())}/{cap.size} captured" + (f"\n({fixed})" if fixed else ""),
                              fontsize=10)
        for row in (0, 1):
            axs[row, col].set_xlabel(gain_label(xa))
            axs[row, col].set_ylabel(gain_label(ya))
    if np.isfinite(t_all).any():
        fig.colorbar(im_t, ax=axs[0].tolist(), label="time to capture [s]", shrink=0.9)
        fig.colorbar(im_u, ax=axs[1].tolist(), label="peak |τ| of captured runs [N m]", shrink=0.9)
    fig.legend(handles=status_legend()[:1], loc="outside lower center", fontsize=9, frameon=False)
    fig.suptitle(pretty(f"The three swing-up laws on {n} x {n} gain grids, {duration:g} s from x0 = (-π/2 + 0.1, 0, 0, 0),"
                        f" LQR capture x~'Sx~ < 30, {engine} engine (float32)"), fontsize=10)
    return save(fig, out / "fig_compare_controllers.png")


FIGURES: dict[str, Callable[[AcrobotModel, Path], object]] = {
    "fig2": fig2, "fig3": fig3, "fig4": fig4, "fig3_4_orbits": fig3_4_orbits, "fig5": fig5, "fig6_fig7": fig6_fig7,
    "energy": fig_energy_shaping, "compare": fig_compare,
}


@declare(model=MODEL_OPTION,
         only=Option("a subset of the figures, comma-separated", kind="names", choices=tuple(FIGURES), noun="figure",
                     metavar="NAMES", optional=True, default_text="all: " + ",".join(FIGURES)))
def paper_figures(*, out: str | Path = "runs/figures", only: Sequence[str] | None = None, model=None,
                  progress: Callable[[str, int, int], None] | None = None,
                  log: Callable[[str], None] | None = None) -> list[Path]:
    """The paper's Figs. 2-7, the energy-shaping swing-up and the comparison of the laws as PNGs in the folder
    `out`, as `python -m spong_mj.figures` draws them (in float64, under jax.enable_x64, the global flag unchanged).
    only: their names (FIGURES; default all, in its order); model: an AcrobotModel or an MJCF path (default: the
    packaged model); progress(law, cells_done, n_cells): the comparison's gain maps; log(text): a line before
    them.  Returns the files written."""
    import jax

    from spong_mj.core.errors import InputError
    from spong_mj.model.mjcf import load_model

    names = list(FIGURES) if only is None else [only] if isinstance(only, str) else list(only)
    unknown = [n for n in names if n not in FIGURES]
    if unknown or not names:
        raise InputError(f"only {unknown[0] if unknown else names!r}: allowed {', '.join(FIGURES)}", options=("only",))
    out = Path(out)
    if out.suffix.lower() in (".png", ".pdf", ".svg", ".jpg", ".jpeg") and not out.is_dir():
        raise InputError(f"out {out} looks like an image file: out is the folder the figures are written into"
                         " (each as NAME.png)", options=("out", "out"))
    model = model if isinstance(model, AcrobotModel) else load_model(model)  # refused before the folder is made
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create output folder {out}: {exc.strerror}") from None
    written: list[Path] = []
    with jax.enable_x64(True):
        for name in names:
            if name == "compare" and log:
                log("compare: three gain maps (set-up and compile before each map's progress bar) ...")
            files = FIGURES[name](model, out, progress=progress) if name == "compare" else FIGURES[name](model, out)
            written += files if isinstance(files, list) else [files]
    return written
