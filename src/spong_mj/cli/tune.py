"""`python -m spong_mj.tune`: tune a law's gains by CMA-ES, a whole population per batch.

The law's gains are searched inside their declared ranges (or --range NAME=LO:HI), log-scaled
where a range spans a decade; a gain given a value (--kd 6, --gain NAME=VALUE) is held fixed.
Objectives: capture_rate (share of the plant set captured; default plant set m2=±10:3,
lc2=±10:3, I2=±20:3, the robustness ranking's), time (mean time to capture, uncaptured = the
run's duration), performance and robustness (the leaderboard scores).  Constraints:
--torque-limit (hard: the torque is clipped), --max-time (hard: a later capture does not
count), --min-capture-rate (hard, by ranking: candidates below it rank after all that meet it).
After every generation the optimizer's state and the history are written to --out; the same
command resumes there, a different configuration there is refused unless --force.
Exit status 0; 1 when no evaluated candidate met --min-capture-rate; 2 for bad input.
"""

from __future__ import annotations

import math
import sys
from typing import Sequence

from spong_mj.cli import (
    Parser,
    add_compile_cache_args,
    add_law_args,
    add_model_args,
    law_settings,
    load_model_from_args,
    positive_int,
    run,
    use_compile_cache,
)
from spong_mj.cli.options import add_declared, parse_declared
from spong_mj.cli.parsing import eval_number
from spong_mj.core.errors import InputError
from spong_mj.core.options import declared
from spong_mj.core.text import table


def parse_range(text: str) -> tuple[str, tuple[float, float]]:
    """'NAME=LO:HI' ('pi' allowed) -> (name, (lo, hi)); the values are checked against the law by the library."""
    name, sep, rest = text.partition("=")
    lo, colon, hi = rest.partition(":")
    name = name.strip()
    if not sep or not colon or not name:
        raise InputError(f"--range expects NAME=LO:HI, got {text!r}")
    try:
        return name, (float(eval_number(lo)), float(eval_number(hi)))
    except ValueError:
        raise InputError(f"--range {text!r}: LO and HI must be numbers") from None


def main(argv: Sequence[str] | None = None) -> int:
    from spong_mj.studies.tuning.config import CONSTRAINTS, OPTIMIZER, SIMULATION, TuneConfig

    parser = Parser(prog="python -m spong_mj.tune", description=__doc__.split("\n\n")[0].split(": ", 1)[1])
    g = parser.add_argument_group("what is tuned", "a gain given a value (--kd 6, --gain NAME=VALUE) is held there;"
                                                   " the law's other gains are tuned")
    g.add_argument("--controller", default="pfl1", metavar="LAW",
                   help="pfl1, pfl2, energy or a law of your own MODULE:NAME (default pfl1)")
    add_law_args(g)
    g.add_argument("--range", dest="ranges", action="append", default=[], metavar="NAME=LO:HI",
                   help="search range of a gain, inside the law's declared range (repeatable; default: the declared"
                        " range, a decade either side of the default where it is unbounded)")
    g = parser.add_argument_group(CONSTRAINTS)
    add_declared(g, TuneConfig, group=CONSTRAINTS)
    g.add_argument("--nominal", action="store_true", help="the plant set is the nominal plant alone (no --vary)")
    g = parser.add_argument_group(SIMULATION)
    add_declared(g, TuneConfig, group=SIMULATION)
    g = parser.add_argument_group(OPTIMIZER)
    add_declared(g, TuneConfig, group=OPTIMIZER)
    g.add_argument("--max-evaluations", type=positive_int, default=2000,
                   help="budget: gain settings evaluated, each over the whole plant set (default 2000)")
    g.add_argument("--max-generations", type=positive_int, default=None, help="stop after this many generations")
    g.add_argument("--max-restarts", type=int, default=8, help="most restarts after the first run (default 8)")
    g = parser.add_argument_group("output")
    g.add_argument("--out", default=None, help="output folder (default runs/tune_LAW_OBJECTIVE)")
    g.add_argument("--force", action="store_true", help="start over in an --out that holds another configuration")
    g.add_argument("--map", help="a gain map of the two tuned gains to draw the final population on")
    g.add_argument("--no-verify", action="store_true", help="don't re-run the winner on MuJoCo C and MJX")
    g.add_argument("--quiet", action="store_true", help="no line per generation")
    add_declared(parser, TuneConfig, group="")
    add_model_args(parser)
    add_compile_cache_args(parser)
    args = parser.parse_args(argv)
    use_compile_cache(not args.no_compile_cache)
    from spong_mj.control.laws import resolve_law
    from spong_mj.core.files import check_writable
    from spong_mj.studies.tuning.search import tune

    law = resolve_law(args.controller)
    if args.nominal and args.vary:
        raise InputError("--nominal and --vary: give one")
    options = {name: parse_declared(name, spec, getattr(args, name), "options")
               for name, spec, _ in declared(TuneConfig) if spec.cli and getattr(args, name) is not None}
    options.update(fixed=law_settings(args, law), ranges=dict(parse_range(r) for r in args.ranges))
    if args.nominal:
        options["vary"] = ()
    out = args.out or f"runs/tune_{law.name}_{options.get('objective', TuneConfig.objective)}"
    check_writable(f"{out}/result.json", (".json",))
    model = load_model_from_args(args)

    def progress(r: dict) -> None:
        if not args.quiet:
            print(f"  restart {r['restart']} generation {r['restart_generation']:3d} (population"
                  f" {r['population']}): best {r['best']:.4g}, median {r['median']:.4g}, best so far"
                  f" {r['best_so_far']:.4g}; {r['evaluations']} evaluated, {r['wall_s']:.0f} s", flush=True)

    try:
        result = tune(args.controller, model=model, max_evaluations=args.max_evaluations,
                      max_generations=args.max_generations, max_restarts=args.max_restarts, out=out, force=args.force,
                      verify=not args.no_verify, map_path=args.map, progress=progress,
                      log=None if args.quiet else lambda text: print(f"  {text}", file=sys.stderr, flush=True),
                      **options)
    except KeyboardInterrupt:
        sys.stderr.write(f"the finished generations are kept in {out}: the same command resumes there\n")
        raise
    print(summary(result))
    return 0 if result.feasible else 1


def summary(result) -> str:
    """What was tuned, the winner with its figures and verification, and the files written."""
    c = result.config
    pct = lambda v: "-" if v is None or math.isnan(v) else f"{100 * v:.0f} %"  # noqa: E731
    num = lambda v, unit="": "-" if v is None or math.isnan(v) else f"{v:.4g}{unit}"  # noqa: E731
    plants = ", ".join(f"{n} x (1 ± {p:g} %), {k} values" for n, p, k in c.vary) or "nominal plant"
    lines = [f"{c.controller_config(result.gains).describe()}",
             f"objective {c.objective}; plants: {plants}{'; ' + ', '.join(f'{k}={v:g}' for k, v in c.plant_set) if c.plant_set else ''};"
             f" {c.duration:g} s rollouts on {c.engine} ({c.dtype})"
             + (f"; captures after {c.max_time:g} s do not count" if math.isfinite(c.max_time) else "")
             + (f"; at least {pct(c.min_capture_rate)} of the plants" if c.min_capture_rate else ""),
             f"{result.evaluations} gain settings evaluated in {result.generations} generations of {result.runs}"
             f" CMA-ES run(s) (IPOP restarts), {result.wall_s:.0f} s; stopped: {result.stop}",
             table(["gain", "search range", "best"],
                   [[d.name, f"{d.lo:.4g} .. {d.hi:.4g}{' (log)' if d.log else ''}", f"{result.gains[d.name]:.5g}"]
                    for d in c.space]),
             f"best {c.objective} = {num(result.value)}; plants captured {pct(result.capture_rate)}, mean time to"
             f" capture {num(result.mean_time, ' s')}, median peak |tau| {num(result.peak_torque, ' N m')}"]
    if result.nonfinite_torque_evaluations:
        lines.append(f"{result.nonfinite_torque_evaluations} of {result.evaluations} evaluated settings had runs stopped"
                     " on a NON-FINITE TORQUE (NaN or inf) of the law; those runs count as failures")
    if not result.feasible:
        lines.append(f"NO evaluated setting captured at least {pct(c.min_capture_rate)} of the plants")
    v = result.verification
    if v:
        agree = lambda key: (f" ({v[key]['agree_with_tuning']} of {v['n_plants']} verdicts as on {v['tuning_engine']})"  # noqa: E731
                             if "agree_with_tuning" in v[key] else "")
        nominal = [cap for cap, nom in zip(v["mujoco"]["captured"], v["mujoco"]["nominal_plant"]) if nom]
        lines.append(f"verification of the winner over the plant set (float64): MJX {pct(v['mjx']['capture_rate'])}"
                     f" captured{agree('mjx')}; MuJoCo C {pct(v['mujoco']['capture_rate'])}{agree('mujoco')}, the"
                     " controller on the nominal model on both"
                     + (f" (the nominal plant: {'captured' if nominal[0] else 'NOT captured'})" if nominal else ""))
    if result.files:
        lines.append("wrote " + ", ".join(result.files.values()))
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(run("spong_mj.tune", main))
