"""`python -m spong_mj.robustness`: rank gain sets by the share of perturbed plants they capture.

Every candidate runs against the same set of plants (the controller keeps the
nominal model, the simulated plant's parameters differ: --vary, --plant-set),
with optional observation noise, delay and torque limit.  Candidates: the
paper's Sigma1 gains (16, 8) and (20, 8), the documented defaults of Sigma1,
Sigma2 and energy shaping, and the most robust cell of a robustness map
(`--map`, written by `python -m spong_mj.sweep --vary ...`).
"""

from __future__ import annotations

import sys
from typing import Sequence

from spong_mj.cli import (
    Parser,
    add_batch_args,
    add_model_args,
    law_settings,
    plant_set_from_args,
    run,
    use_compile_cache,
)
from spong_mj.cli.options import add_declared
from spong_mj.cli.parsing import parse_vary
from spong_mj.core.errors import InputError
from spong_mj.core.text import table


def main(argv: Sequence[str] | None = None) -> int:
    from spong_mj.control.metrics import SuccessRule
    from spong_mj.studies import robustness

    parser = Parser(prog="python -m spong_mj.robustness", description=__doc__.split("\n\n")[0].split(": ", 1)[1])
    # the flags as rank_robustness declares its keywords (help, type, range, default)
    add_declared(parser, robustness.rank_robustness, defaults=True, skip=("model", "set", "engine", "dtype", "out"))
    parser.add_argument("--out", default="runs/robustness.json",
                        help="JSON report (default runs/robustness.json; `make robustness` writes the committed"
                             " sweeps/robustness.json)")
    add_model_args(parser)
    add_batch_args(parser)
    args = parser.parse_args(argv)
    use_compile_cache(not args.no_compile_cache)
    from spong_mj.cli.parsing import parse_assignment
    from spong_mj.control.laws import resolve_law

    gains = law_settings(args, resolve_law(args.controller)) if args.controller is not None else None
    if args.gain and args.controller is None:
        raise InputError("--gain gives the gains of --controller's candidate: give --controller too")
    varies = [parse_vary(v) for v in args.vary] if args.vary else list(robustness.DEFAULT_VARY)
    plant_set = plant_set_from_args(args)
    rows = robustness.rank_robustness(
        model=args.model, set=dict(parse_assignment(s) for s in args.overrides), vary=varies, plant_set=plant_set,
        obs_noise=args.obs_noise, delay=args.delay, torque_limit=args.torque_limit, feedback=args.feedback,
        map=args.map, controller=args.controller, gain=gains, duration=args.duration, out=args.out, force=args.force,
        engine=args.engine, dtype=args.dtype, rule=SuccessRule(),
        log=lambda text: print(text, file=sys.stderr, flush=True),
        progress=lambda label, r: print(f"  {label}: {100 * r['captured_fraction']:.0f} % of {r['n_plants']} plants",
                                        flush=True))  # r: the candidate's figures (a dict)
    feedback = args.feedback or ("zoh" if (args.obs_noise or args.delay) else "continuous")
    print(f"Plants: {', '.join(f'{n} x (1 ± {p:g} %), {k} values' for n, p, k in varies) or 'nominal'}"
          f"{'; ' + ', '.join(args.plant_set) if args.plant_set else ''}; obs noise {args.obs_noise:g},"
          f" delay {args.delay:g} s, torque limit {args.torque_limit:g}, {feedback} feedback")
    print(table(["rank", "candidate", "plants captured", "median t_capture [s]", "median peak |tau| [N m]"],
                [[i + 1, r.candidate, f"{100 * r.captured_fraction:.0f} %",
                  "-" if r.median_t_capture is None else round(r.median_t_capture, 2),
                  "-" if r.median_peak_torque is None else round(r.median_peak_torque, 1)]
                 for i, r in enumerate(rows)]))
    print("(medians over the captured plants)")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run("spong_mj.robustness", main))
