"""`python -m spong_mj.validate`: the MuJoCo model against the analytic eqs. (1)-(2) and the paper.

Prints the parameters, the agreement of mass matrix and bias forces (MuJoCo C,
MJX and the analytic model) over random states, a passive trajectory simulated
by MuJoCo's RK4 and by an independent adaptive integration of eqs. (1)-(2), and
the linearization and LQR gain beside the paper's printed eqs. (25)-(28).
"""

from __future__ import annotations

import json
import sys
from typing import Sequence

from spong_mj.cli import (
    Parser,
    add_compile_cache_args,
    model_file,
    positive_float,
    positive_int,
    run,
    use_compile_cache,
)
from spong_mj.cli.parsing import bounded_int, defaults_of, parse_assignment
from spong_mj.model.params import PARAM_DOCS


def main(argv: Sequence[str] | None = None) -> int:
    from spong_mj.studies.validation import DEFAULT_STATES, validation_report

    d = defaults_of(validation_report)  # the defaults, shown in the help and used as the flags' values
    parser = Parser(prog="python -m spong_mj.validate", description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", type=model_file, metavar="PATH", help="MJCF file (default: models/acrobot.xml)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="NAME=VALUE",
                        help=f"override a parameter, repeatable; names: {', '.join(PARAM_DOCS)}")
    parser.add_argument("--states", type=positive_int, default=DEFAULT_STATES,
                        help=f"random states to compare (default {DEFAULT_STATES})")
    parser.add_argument("--seed", type=bounded_int(0, 2**32 - 1), default=d["seed"],
                        help=f"seed of the random states (default {d['seed']})")
    parser.add_argument("--duration", type=positive_float, default=d["duration"],
                        help=f"passive trajectory length [s] (default {d['duration']:g})")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    add_compile_cache_args(parser)
    args = parser.parse_args(argv)
    use_compile_cache(not args.no_compile_cache)
    from spong_mj.studies.validation import check_sizes

    check_sizes(args.states, args.duration)
    import jax

    jax.config.update("jax_enable_x64", True)
    overrides = dict(parse_assignment(s) for s in args.overrides)
    from spong_mj.model.mjcf import load_model
    from spong_mj.studies.validation import format_report, report

    model = load_model(args.model, overrides)
    result = report(model, args.states, args.seed, args.duration)
    if args.json:
        json.dump(result.as_dict(), sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(format_report(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(run("spong_mj.validate", main))
