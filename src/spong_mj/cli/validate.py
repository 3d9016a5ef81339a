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

from spong_mj.cli import Parser, add_compile_cache_args, add_model_args, run, use_compile_cache
from spong_mj.cli.options import add_declared
from spong_mj.cli.parsing import parse_assignment


def main(argv: Sequence[str] | None = None) -> int:
    from spong_mj.studies.validation import format_report, validation_report

    parser = Parser(prog="python -m spong_mj.validate", description=__doc__.split("\n\n")[0])
    add_model_args(parser)
    # the flags as validation_report declares its keywords (help, type, range, default)
    add_declared(parser, validation_report, defaults=True, skip=("model", "set"))
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    add_compile_cache_args(parser)
    args = parser.parse_args(argv)
    use_compile_cache(not args.no_compile_cache)
    result = validation_report(model=args.model, set=dict(parse_assignment(s) for s in args.overrides),
                               states=args.states, seed=args.seed, duration=args.duration)
    if args.json:
        json.dump(result.as_dict(), sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(format_report(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(run("spong_mj.validate", main))
