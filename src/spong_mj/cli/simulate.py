"""`python -m spong_mj.simulate`: run one closed loop on the MuJoCo model and summarize it."""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from spong_mj.cli import (
    Parser,
    add_compile_cache_args,
    add_controller_args,
    add_disturbance_args,
    add_model_args,
    add_plant_set_arg,
    add_run_args,
    add_success_rule_args,
    announce_run,
    check_run_memory,
    controller_from_args,
    disturbance_flags,
    disturbances_from_args,
    load_model_from_args,
    plant_set_from_args,
    run,
    use_compile_cache,
)
from spong_mj.cli.options import add_declared
from spong_mj.cli.parsing import parse_state
from spong_mj.control.metrics import NONFINITE_TORQUE, SuccessRule
from spong_mj.core.errors import InputError
from spong_mj.core.files import check_writable
from spong_mj.core.steps import steps_for
from spong_mj.engines.simulation import SIMULATE_RESERVED, check_law_for
from spong_mj.engines.simulation import simulate as simulate_function
from spong_mj.engines.trajectory import Trajectory, check_scan_steps, simulate
from spong_mj.maps.files import save_trajectory


def summary(traj: Trajectory) -> str:
    """One paragraph: what ran, whether it was captured and when, peak torque, final error."""
    m, v = traj.meta, traj.verdict
    x0 = ", ".join(f"{a:.4g}" for a in m["x0"])
    head = (f"{m['description']}. From x0 = ({x0}) for {m['duration']:g} s at dt = {m['dt']:g} s"
            f" ({m['integrator']}, {m['engine']} engine: {m['path']}, {m['dtype']}).")
    switches = traj.switch_times()
    if int(v.status) == NONFINITE_TORQUE:
        bad = np.nonzero(~np.isfinite(traj.tau))[0]
        when = f" by t = {traj.t[bad[0]]:.3f} s" if len(bad) else ""
        body = f"NON-FINITE TORQUE{when}: the law's torque became NaN or infinite, and the run stopped there."
    elif int(v.status) != 0:
        bad = np.nonzero(~np.all(np.isfinite(traj.x), axis=1))[0]
        when = f" at t = {traj.t[bad[0]]:.3f} s" if len(bad) else ""
        body = f"DIVERGED{when} (non-finite state or rate beyond {m['success_rule']['max_rate']:g} rad/s)."
    elif bool(v.captured) and m["controller"]["law"] == "lqr":
        body = (f"Balanced: max(|q1 - pi/2|, |q2|) <= {m['success_rule']['tol']:g} rad over the last"
                f" {m['success_rule']['window']:g} s.")
    elif bool(v.captured):
        body = (f"Captured: the LQR took over at t = {float(v.t_capture):.3f} s and held"
                f" max(|q1 - pi/2|, |q2|) <= {m['success_rule']['tol']:g} rad over the last"
                f" {m['success_rule']['window']:g} s.")
    elif m["duration"] < m["success_rule"]["window"]:
        body = (f"Not captured: the run ({m['duration']:g} s) is shorter than the success window"
                f" ({m['success_rule']['window']:g} s), so no capture can count (a longer --duration or a shorter"
                " --window).")
    else:
        entered = f"entered balance mode {int(v.n_captures)} time(s) but " if int(v.n_captures) else ""
        body = f"Not captured: {entered}did not stay balanced to the end."
    if len(switches) and not bool(v.captured):
        body += f" Mode switches at t = {', '.join(f'{s:.3f}' for s in switches[:5])}{' ...' if len(switches) > 5 else ''} s."
    nominal = m["controller_params"]
    plant = {k: v for k, v in m["params"].items() if v != nominal[k]}
    if plant:
        body = (f"Plant: {', '.join(f'{k} = {v:g}' for k, v in plant.items())} (the controller's model:"
                f" {', '.join(f'{k} = {nominal[k]:g}' for k in plant)}). " + body)
    if "disturbances" in m:
        body = f"Disturbances: {disturbance_text(m['disturbances'])}. " + body
    energy, tau = (a[np.isfinite(a)] for a in (traj.energy, traj.tau))  # up to where a run stopped
    peak = float(v.peak_torque) if np.isfinite(v.peak_torque) else float(np.max(np.abs(tau), initial=0.0))
    tail = (f" Final angle error {float(v.final_error):.3g} rad; peak |tau| {peak:.4g} N m;"
            f" energy {energy[0]:.4g} -> {energy[-1]:.4g} J (upright {m['e_top']:.4g} J).")
    return head + " " + body + tail


def disturbance_text(settings: dict) -> str:
    """The settings of a run's Disturbances that differ from the defaults, with their units."""
    from spong_mj.control.disturbances import Disturbances

    default = dataclasses.asdict(Disturbances())
    parts = []
    for _, name, _, _, _, unit in disturbance_flags():
        v = settings[name]
        if v != default[name]:
            value = ", ".join(f"{a:g}" for a in v) if isinstance(v, (tuple, list)) else f"{v:g}"
            parts.append(f"{name.replace('_', ' ')} {value}{' ' + unit if unit else ''}")
    if settings["pulses"]:
        parts.append("torque pulses")
    return ", ".join(parts) + f" (seed {settings['seed']})"


def main(argv: Sequence[str] | None = None) -> int:
    parser = Parser(prog="python -m spong_mj.simulate", description=__doc__.split("\n\n")[0].split(": ", 1)[1])
    add_controller_args(parser)
    add_run_args(parser, duration=20.0)
    add_model_args(parser)
    add_plant_set_arg(parser)
    add_disturbance_args(parser)
    add_declared(parser, simulate_function, only=("engine",), defaults=True)  # as spong_mj.simulate declares them
    add_success_rule_args(parser)
    add_declared(parser, simulate_function, only=("dtype",), defaults=True)
    parser.add_argument("--out", metavar="FILE.npz", help="write t, q1, q2, dq1, dq2, tau, mode, energy and meta")
    add_compile_cache_args(parser)
    args = parser.parse_args(argv)
    use_compile_cache(not args.no_compile_cache)
    if args.dtype != "float64" and args.engine == "mujoco":
        raise InputError(f"--dtype {args.dtype}: for the JAX engines (--engine mjx or analytic); MuJoCo C runs float64")
    rule = SuccessRule(window=args.window, tol=args.tol, hold_tol=args.hold_tol)
    config = controller_from_args(args)
    check_law_for(config.law, (args.engine,), reserved=SIMULATE_RESERVED, options=dict(config.options))
    x0 = parse_state(args.x0)
    out = check_writable(args.out, (".npz",)) if args.out else None
    check_run_memory("--duration", args.duration, args.dt)
    nominal = load_model_from_args(args)
    plant_set = plant_set_from_args(args)
    model = load_model_from_args(args, plant_set) if plant_set else nominal
    disturbances = disturbances_from_args(args)
    if disturbances is not None:
        disturbances.spec(args.dt).check_feedback(config.feedback)
    if args.engine != "mujoco" and args.dtype != "float32":
        import jax

        jax.config.update("jax_enable_x64", True)
    check_scan_steps(args.engine, steps_for(args.duration, args.dt))  # before it is announced
    announce_run(model, config, x0, args.duration, args.dt, args.engine)
    traj = simulate(model, config, x0, args.duration, args.dt, engine=args.engine, rule=rule, controller_model=nominal,
                    disturbances=disturbances, dtype=None if args.engine == "mujoco" else args.dtype)
    print(summary(traj))
    if out:
        save_trajectory(out, traj)
        print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run("spong_mj.simulate", main))
