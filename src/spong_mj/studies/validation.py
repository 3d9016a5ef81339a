"""Validation of the MuJoCo model against the analytic eqs. (1)-(2) and the paper (`python -m spong_mj.validate`).

Prints the parameters, the agreement of mass matrix and bias forces (MuJoCo C,
MJX and the analytic model) over random states, a passive trajectory simulated
by MuJoCo's RK4 and by an independent adaptive integration of eqs. (1)-(2), and
the linearization and LQR gain beside the paper's printed eqs. (25)-(28).
"""

from __future__ import annotations

import dataclasses
from typing import Mapping

import numpy as np

from spong_mj.control.lqr import PAPER_A, PAPER_B, PAPER_K, linearize_analytic, linearize_mujoco, lqr_design
from spong_mj.core.deprecation import keyword_only
from spong_mj.core.errors import InputError
from spong_mj.core.options import Option, check_keywords, declare
from spong_mj.core.records import Record
from spong_mj.core.text import table
from spong_mj.engines.mjx_terms import terms_at
from spong_mj.model import analytic
from spong_mj.model.mjcf import AcrobotModel, model_name
from spong_mj.model.params import MODEL_OPTION, PAPER_TABLE1, PARAM_DOCS, SET_OPTION

PASSIVE_START = np.array([-np.pi / 2 + 0.5, 0.0, 0.0, 0.0])  # 0.5 rad from the hanging rest
BYTES_PER_STATE = 1000  # one random state: its MuJoCo terms (as Python objects and stacked), MJX's, the analytic
DEFAULT_STATES = 1000  # random states compared (validate --states)
BYTES_PER_SAMPLE = 200  # one sample of the passive trajectory: MuJoCo's and the reference's states, t, energy


def check_sizes(n_states: int, duration: float, dt: float = 1e-3) -> None:
    """Refuse up front a state count or passive duration whose arrays cannot fit in memory."""
    from spong_mj.core.files import check_memory

    check_memory(f"--states {n_states:,}", n_states, BYTES_PER_STATE, lambda m: f"at most --states {m:,} here")
    n = round(duration / dt) + 1
    check_memory(f"--duration {duration:g} s ({n:,} samples)", n, BYTES_PER_SAMPLE,
                 lambda m: f"at most --duration {(m - 1) * dt:g} s here")


def random_states(n: int, seed: int) -> np.ndarray:
    """n states: angles uniform in [-pi, pi), rates uniform in [-10, 10) rad/s."""
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.uniform(-np.pi, np.pi, (n, 2)), rng.uniform(-10, 10, (n, 2))], axis=1)


def relative_error(got: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Per-sample ||got - ref|| / ||ref|| over the trailing axes."""
    axes = tuple(range(1, ref.ndim))
    return np.sqrt(((got - ref) ** 2).sum(axes)) / np.sqrt((ref**2).sum(axes))


def dynamics_agreement(model: AcrobotModel, states: np.ndarray, programs=True) -> dict[str, float]:
    """Max relative error of M and h + phi: MuJoCo C vs analytic, and MJX (float64) vs MuJoCo C, for MJX's
    arrays (`mjx_terms`) and for its flat program, as the rollouts evaluate it (`mjx_flat_terms`).

    programs: where MJX's batch keeps its exported program (`spong_mj.engines.compiled.program_cache`), so that a
    repeated call loads it instead of building the MJX model and tracing MJX (about 2 s)."""
    import jax
    import jax.numpy as jnp

    from spong_mj.core.namespace import as_vec
    from spong_mj.engines.compiled import model_digest, program_cache
    from spong_mj.engines.mjx_model import import_mjx, mjx_flat_terms, mjx_terms, put_mjx

    c = model.params.lumped()
    data = model.make_data()
    mujoco_terms = [terms_at(model, data, x) for x in states]
    M_c = np.stack([m for m, _ in mujoco_terms])
    b_c = np.stack([b for _, b in mujoco_terms])
    if not jax.config.jax_enable_x64:
        raise RuntimeError("dynamics_agreement compares MJX in float64: enable jax_enable_x64 first")

    @jax.jit
    def mjx_batch(x):  # traced only where no saved program is loaded
        with jax.ensure_compile_time_eval():  # the model as constants, as a map's batch has it
            mx = put_mjx(model)
            dx = import_mjx().make_data(mx)

        def flat(s):
            M, b = mjx_flat_terms(mx, dx, as_vec(s))
            return jnp.stack([jnp.stack([M[..., i, j] for j in range(2)]) for i in range(2)]), jnp.stack([*b])

        return jax.vmap(lambda s: mjx_terms(mx, dx, s))(x), jax.vmap(flat)(x)

    x = jnp.asarray(states)
    cache = program_cache(programs)
    terms = mjx_batch if cache is None else cache.compile(
        mjx_batch, jax.ShapeDtypeStruct(x.shape, x.dtype), ("validate.dynamics_agreement", model_digest(model.mj)))[0]
    (M_j, b_j), (M_f, b_f) = jax.tree_util.tree_map(np.asarray, terms(x))
    return {
        "mass_matrix_max_rel_error": float(relative_error(M_c, analytic.mass_matrix(c, states)).max()),
        "bias_max_rel_error": float(relative_error(b_c, analytic.bias(c, states)).max()),
        "mjx_mass_matrix_max_rel_error": float(relative_error(M_j, M_c).max()),
        "mjx_bias_max_rel_error": float(relative_error(b_j, b_c).max()),
        "mjx_flat_mass_matrix_max_rel_error": float(relative_error(M_f, M_c).max()),
        "mjx_flat_bias_max_rel_error": float(relative_error(b_f, b_c).max()),
    }


def passive_trajectories(model: AcrobotModel, x0: np.ndarray, duration: float, dt: float):
    """Passive motion (tau = 0) by MuJoCo's RK4 (mj_step) and by scipy's DOP853 at rtol = atol = 1e-12.

    Returns (t, x_mujoco, x_reference), each x of shape (n + 1, 4), paper coordinates.
    """
    import mujoco
    from scipy.integrate import solve_ivp

    from spong_mj.engines.compiled import scalar_program
    from spong_mj.model.coords import mujoco_to_paper, paper_to_mujoco

    n = int(round(duration / dt))
    mj = model.mj
    saved = (mj.opt.timestep, mj.opt.integrator)
    mj.opt.timestep, mj.opt.integrator = dt, mujoco.mjtIntegrator.mjINT_RK4
    try:
        data = mujoco.MjData(mj)
        data.qpos[:], data.qvel[:] = paper_to_mujoco(x0)
        out = np.empty((n + 1, 4))
        out[0] = x0
        for k in range(n):
            mujoco.mj_step(mj, data)
            out[k + 1] = mujoco_to_paper(data.qpos, data.qvel)
    finally:
        mj.opt.timestep, mj.opt.integrator = saved
    t = np.arange(n + 1) * dt
    c = model.params.lumped()
    # eqs. (1)-(2) as one scalar program: the same numbers as the NumPy code, 30x faster per call
    rhs = scalar_program(lambda x: analytic.forward_dynamics(c, x, 0.0), [float(v) for v in x0])
    ref = solve_ivp(
        lambda _t, x: np.array(rhs(x.tolist())), (0.0, t[-1]), x0,
        method="DOP853", rtol=1e-12, atol=1e-12, t_eval=t,
    )
    return t, out, ref.y.T


def report(model: AcrobotModel, n_states: int, seed: int, duration: float) -> dict:
    """Everything `validate` prints, as a JSON-ready dict."""
    check_sizes(n_states, duration)
    params = model.params
    agreement = dynamics_agreement(model, random_states(n_states, seed))
    dt = 1e-3
    t, x_mj, x_ref = passive_trajectories(model, PASSIVE_START, duration, dt)
    c = params.lumped()
    energy_mj = analytic.total_energy(c, x_mj)
    A, B = linearize_analytic(params)
    A_fd, B_fd = linearize_mujoco(model, dt=dt, eps=1e-5)
    design = lqr_design(A, B)
    paper_design = lqr_design(PAPER_A, PAPER_B)
    return ValidationReport(
        model=model_name(model.source), model_sha256=model.sha256, params=params.as_dict(),
        table1=PAPER_TABLE1.as_dict(),
        strong_inertial_coupling={"holds": params.strong_inertial_coupling, "margin": params.coupling_margin},
        armature=list(model.armature), damping=list(model.damping), n_states=n_states, **agreement,
        passive={
            "x0": PASSIVE_START.tolist(), "duration": duration, "dt": dt, "integrator": "RK4",
            "reference": "scipy solve_ivp DOP853, rtol=atol=1e-12",
            "max_angle_error": float(np.abs(x_mj[:, :2] - x_ref[:, :2]).max()),
            "max_rate_error": float(np.abs(x_mj[:, 2:] - x_ref[:, 2:]).max()),
            "energy_drift": float(np.abs(energy_mj - energy_mj[0]).max()),
        },
        A=A.tolist(), B=B.tolist(), A_fd=A_fd.tolist(), B_fd=B_fd.tolist(),
        fd_max_abs_error=float(max(np.abs(A - A_fd).max(), np.abs(B - B_fd).max())),
        K=design.K.tolist(), S=design.S.tolist(), poles=[[float(p.real), float(p.imag)] for p in design.poles],
        paper={"A": PAPER_A.tolist(), "B": PAPER_B.tolist(), "K": PAPER_K.tolist(),
               "K_from_printed_A_B": paper_design.K.tolist()},
    )


@dataclasses.dataclass(frozen=True)
class ValidationReport(Record):
    """The model checked against Table 1 and eqs. (1)-(2) (`validation_report`); `as_dict()` is what
    `validate --json` prints, `format_report(r)` its text.  Errors are max relative errors (2-norm) at
    n_states random states; passive: the unforced trajectory against DOP853; A, B (eqs. 24-26) analytic
    and by finite differences (A_fd, B_fd); K, S, poles: the LQR of eqs. (27)-(28); paper: the printed
    A, B, K and the LQR of the printed A, B."""

    model: str
    model_sha256: str
    params: dict
    table1: dict
    strong_inertial_coupling: dict
    armature: list
    damping: list
    n_states: int
    mass_matrix_max_rel_error: float
    bias_max_rel_error: float
    mjx_mass_matrix_max_rel_error: float
    mjx_bias_max_rel_error: float
    mjx_flat_mass_matrix_max_rel_error: float
    mjx_flat_bias_max_rel_error: float
    passive: dict
    A: list
    B: list
    A_fd: list
    B_fd: list
    fd_max_abs_error: float
    K: list
    S: list
    poles: list
    paper: dict


VALIDATE_ALIASES = {"n_states": "states"}  # the name of earlier versions (report's)


@keyword_only("model", "states", "seed", "duration")
@declare(
    model=MODEL_OPTION, set=SET_OPTION,
    states=Option("random states to compare", kind="whole", minimum=1, default_text=f"{DEFAULT_STATES}"),
    seed=Option("seed of the random states", kind="whole", minimum=0, maximum=2**32 - 1),
    duration=Option("passive trajectory length", unit="s", minimum=0, strict=True),
)
def validation_report(*, model=None, states: int | None = None, seed: int = 0, duration: float = 10.0,
                      set: Mapping[str, float] | None = None, **old) -> ValidationReport:
    """Everything `python -m spong_mj.validate --json` prints, as a `ValidationReport` (`as_dict()`: the
    JSON; `format_report` gives the text); keywords: its long options with '_' for '-', and its defaults.

    model: an AcrobotModel, an MJCF path or None (the packaged model), with `set` (NAME -> value).
    states: random states at which MuJoCo C, MJX and eqs. (1)-(2) are compared (default 1000); seed: theirs;
    duration [s]: of the passive trajectory.  MJX runs in float64 under jax.enable_x64 (the global
    flag unchanged).  validation_report(model, n_states, seed, duration) of earlier versions still works
    (by position, or n_states=, with a DeprecationWarning)."""
    import jax

    from spong_mj.studies._keywords import keyword_names, renamed, study_model

    who = "validation_report"
    if "json" in old:
        raise InputError(f"{who}: json is the command's choice of printing; the function returns the report"
                         " (report.as_dict() is the JSON, format_report(report) the text)")
    given = renamed(who, {"states": states}, old, VALIDATE_ALIASES, keyword_names(validation_report))
    checked = check_keywords(validation_report, who, seed=seed, duration=duration,
                             states=DEFAULT_STATES if given["states"] is None else given["states"])
    states, seed, duration = checked["states"], checked["seed"], float(checked["duration"])
    check_sizes(states, duration)
    model = study_model(who, model, set)
    with jax.enable_x64(True):
        return report(model, states, seed, duration)


def _rel(ours: float, paper: float) -> float:
    return (ours - paper) / paper if paper else float("nan")


def format_report(report: ValidationReport) -> str:
    r = report.as_dict()
    p, t1 = r["params"], r["table1"]
    out = [f"Model {r['model']} (sha256 {r['model_sha256'][:12]})", "", "Parameters (read back from the compiled model)"]
    out.append(table(["name", "model", "Table 1", "meaning"],
                     [[k, p[k], t1[k], PARAM_DOCS[k]] for k in PARAM_DOCS]))
    sic = r["strong_inertial_coupling"]
    out.append(f"strong inertial coupling I2 > m2 lc2 (l1 - lc2): {'holds' if sic['holds'] else 'FAILS'}"
               f" (margin {sic['margin']:.4g} kg m^2)")
    if any(r["armature"]) or any(r["damping"]):
        out.append(f"note: armature {r['armature']} and damping {r['damping']} are not in eqs. (1)-(2);"
                   " the analytic model leaves them out")
    out += ["", f"Dynamics terms at {r['n_states']} random states (max relative error, 2-norm)"]
    out.append(table(["quantity", "MuJoCo C vs analytic", "MJX float64 vs MuJoCo C", "MJX flat program vs MuJoCo C"], [
        ["mass matrix D(q)", r["mass_matrix_max_rel_error"], r["mjx_mass_matrix_max_rel_error"],
         r["mjx_flat_mass_matrix_max_rel_error"]],
        ["bias h + phi", r["bias_max_rel_error"], r["mjx_bias_max_rel_error"], r["mjx_flat_bias_max_rel_error"]],
    ]))
    ps = r["passive"]
    out += ["", f"Passive trajectory, {ps['duration']:g} s from x0 = {np.round(ps['x0'], 4).tolist()}:"
            f" MuJoCo {ps['integrator']} dt = {ps['dt']:g} s vs {ps['reference']}"]
    out.append(table(["max |angle error| [rad]", "max |rate error| [rad/s]", "MuJoCo energy drift [J]"],
                     [[ps["max_angle_error"], ps["max_rate_error"], ps["energy_drift"]]]))
    out += ["", "Linearization at upright, x = (q1 - pi/2, q2, dq1, dq2), u = tau (eqs. 24-26)"]
    A, A_fd, B, B_fd = (np.asarray(r[k]) for k in ("A", "A_fd", "B", "B_fd"))
    PA, PB = np.asarray(r["paper"]["A"]), np.asarray(r["paper"]["B"])
    rows = [[f"A[{i},{j}]", A[i, j], A_fd[i, j], PA[i, j], f"{100 * _rel(A[i, j], PA[i, j]):+.2f} %"]
            for i in (2, 3) for j in (0, 1)]
    rows += [[f"B[{i}]", B[i], B_fd[i], PB[i], f"{100 * _rel(B[i], PB[i]):+.2f} %"] for i in (2, 3)]
    out.append(table(["entry", "analytic", "MuJoCo FD", "paper", "analytic vs paper"], rows))
    out.append(f"(other entries: 0 or 1 as in eq. (25); max |analytic - FD| = {r['fd_max_abs_error']:.2e})")
    out += ["", "LQR, Q = I, R = 1, u = -K x (eqs. 27-28)"]
    K, PK, PKab = (np.asarray(v) for v in (r["K"], r["paper"]["K"], r["paper"]["K_from_printed_A_B"]))
    out.append(table(["gain", "from Table 1", "paper eq. (28)", "Table 1 vs paper", "LQR of paper's A, B"],
                     [[f"K[{i}]", K[i], PK[i], f"{100 * _rel(K[i], PK[i]):+.2f} %", PKab[i]] for i in range(4)]))
    poles = ", ".join(f"{re:.4g}{im:+.4g}j" if im else f"{re:.4g}" for re, im in r["poles"])
    out.append(f"closed-loop poles of A - BK: {poles}")
    ab_ours = np.concatenate([A[2:, :2].ravel(), B[2:]])
    ab_paper = np.concatenate([PA[2:, :2].ravel(), PB[2:]])
    ab_rel = np.abs(ab_ours / ab_paper - 1).max()
    k_rel = np.abs(K / PK - 1).max()
    kab_rel = np.abs(PKab / PK - 1).max()
    out.append(f"These parameters give A, B up to {100 * ab_rel:.2f} % and K up to {100 * k_rel:.2f} % away from the"
               f" printed values; the LQR of the printed A, B matches the printed K to {100 * kab_rel:.3f} %.")
    return "\n".join(out)
