"""`python -m spong_mj.sweep`: maps of where the swing-up is captured and balanced, over the gains.

Batches of closed-loop rollouts on MJX (or the analytic JAX engine), one
jit(vmap(...)) over the cells of a grid of gains, chunked, sharded over all local
devices, resumable.  With no arguments it runs the embedded default map (Sigma1
over kp x kd around the paper's gains) sized for a 2-core CPU in a few minutes.
An --out that holds the map of the same configuration is reused; one that holds
anything else is refused unless --force.
"""

from __future__ import annotations

import shlex
import sys
import tomllib
from pathlib import Path
from typing import Any, Sequence

from spong_mj.cli import (
    CONTROLLER_HELP,
    Parser,
    add_compile_cache_args,
    add_law_args,
    law_values,
    positive_int,
    progress_bar,
    run,
    use_compile_cache,
)
from spong_mj.cli.options import add_declared, parse_declared
from spong_mj.cli.parsing import bounded_int, parse_axis
from spong_mj.cli.score import SCORE_KEYS
from spong_mj.core.errors import InputError
from spong_mj.core.options import declared

# keys of a TOML file beyond the map's own (SweepConfig): what the command line does with the map
RUN_KEYS = ("preset", "out", "verify", "no_progress", "force")
ACTIONS = ("show", "compare", "config")  # command-line only: they replace the sweep or name the file


def config_from_mapping(values: dict[str, Any], source: str):
    """A SweepConfig from option values as text or TOML values (LO:HI:N axes, 'pi' arithmetic,
    NAME=VALUE, NAME=±PCT:N), refusing unknown keys."""
    from spong_mj.control.laws import builtin_numbers, describe_parameters, resolve_law
    from spong_mj.maps.config import FIELD_NAMES, SweepConfig, sweep_config

    values = {k.replace("-", "_"): v for k, v in values.items()}
    law = resolve_law(str(values.get("controller", "pfl1")))
    gain_keys = set(builtin_numbers()) | set(law.number_names()) | {"rho"}
    option_keys = {"reference"} | {o.name for o in law.options}
    unknown = sorted(set(values) - set(FIELD_NAMES) - gain_keys - option_keys)
    if unknown:
        allowed = ", ".join(FIELD_NAMES + tuple(sorted((gain_keys | option_keys) - set(FIELD_NAMES))))
        raise InputError(f"{source}: unknown key {unknown[0]!r} (not a gain of {law.name}: {describe_parameters(law)});"
                         f" allowed: {allowed}")
    specs = {name: spec for name, spec, _ in declared(SweepConfig)}
    kw: dict[str, Any] = {}
    for key, v in values.items():
        if key in gain_keys:
            kw[key] = parse_axis(v, key)
        elif key in specs:
            kw[key] = parse_declared(key, specs[key], v, source)
        else:
            kw[key] = str(v)
    return sweep_config(**kw)


def load_toml(path: str) -> dict[str, Any]:
    p = Path(path)
    if p.is_dir():
        raise InputError(f"config file {p} is a folder, not a file")
    if not p.is_file():
        raise InputError(f"config file not found: {p}")
    try:
        with open(p, "rb") as f:
            return tomllib.load(f)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot parse {p} as TOML: {exc}") from None


def build_parser() -> Parser:
    from spong_mj.maps.config import PRESETS, SweepConfig
    from spong_mj.maps.distributed import LIMIT_S

    p = Parser(prog="python -m spong_mj.sweep", description=__doc__.split("\n\n")[0].split(": ", 1)[1],
               epilog="Axes take LO:HI:N (inclusive, like numpy.linspace) or a single number. "
                      "Options override --config, which overrides --preset. Results: runs/<preset>_<controller>.npz"
                      " (or --out), a heatmap PNG beside it.")
    p.add_argument("--preset", choices=tuple(PRESETS), default=None,
                   help="default: sized for a 2-core CPU (Sigma1: kp 4:48:23 x kd 1:15:29);"
                        " large: for a GPU (Sigma1: 256 x 256 cells)")
    p.add_argument("--config", metavar="FILE.toml", help="the same options as a TOML file (keys as the long options)")
    p.add_argument("--controller", default=None, metavar="LAW", help=CONTROLLER_HELP.replace("lqr: balance only; ", ""))
    g = p.add_argument_group("gain axes")
    add_law_args(g, axes=True)
    g.add_argument("--rho", metavar="LO:HI:N", default=None, help="capture-level axis (lyapunov capture x~'Sx~ < rho)")
    add_declared(p, SweepConfig)
    p.add_argument("--out", metavar="FILE", default=None,
                   help="result .npz (default), .nc, or .zarr (a store written where the chunks are computed, by every"
                        " process, nothing assembled in memory; the default above 4096 x 4096 cells); if it holds this"
                        " configuration's map, that map is reused")
    p.add_argument("--force", action="store_true", default=None,
                   help="overwrite --out even if it holds the map of another configuration")
    p.add_argument("--verify", type=int, default=None, metavar="N", help="re-simulate N random cells on MuJoCo C")
    p.add_argument("--no-progress", action="store_true", default=None, help="no progress bar")
    d = p.add_argument_group("several processes (process 0 and the others over TCP, or jax.distributed with"
                             " --distributed; the checkpoint OUT.partial on a shared file system)")
    d.add_argument("--coordinator", metavar="HOST:PORT", default=None, help="process 0's address (with the next two)")
    d.add_argument("--num-processes", type=positive_int, default=None, help="how many processes run this map")
    d.add_argument("--process-id", type=int, default=None, help="this process's index, 0 .. N-1")
    d.add_argument("--distributed", action="store_true", default=None,
                   help="join the processes that JAX detects (Slurm, Open MPI) instead of the three options above")
    d.add_argument("--dist-timeout", type=bounded_int(1, LIMIT_S), default=None,
                   help=f"seconds, 1..{LIMIT_S}, to wait at the start for the other processes (process 0) or for"
                        " process 0 (the others); then one line names the missing processes and the command exits"
                        " with status 2 (default 60)")
    d.add_argument("--heartbeat-timeout", type=bounded_int(1, LIMIT_S), default=None,
                   help=f"seconds, 1..{LIMIT_S}, after which a silent process counts as stopped; a process that"
                        " stops ends the others at once, each with one line naming it and exit status 2 (default 100)")
    add_compile_cache_args(p)
    sc = p.add_argument_group("score maps (the RealAIGym leaderboard's scores of every gain cell; spong_mj.score)")
    sc.add_argument("--score", choices=("performance", "robustness"), default=None,
                    help="map this leaderboard score instead of captures (the leaderboard fixes dt, duration,"
                         " start and zoh feedback; --torque-limit default: the profile's)")
    sc.add_argument("--profile", choices=("spong", "leaderboard"), default=None,
                    help="with --score: the constants scaled to Spong's plant (default) or as published")
    sc.add_argument("--criteria", default=None, help="with --score robustness: criteria, comma-separated (default all)")
    sc.add_argument("--seed", type=int, default=None, help="with --score: seed of the noise and pulse draws (default 0)")
    p.add_argument("--show", metavar="FILE", help="re-plot an existing map (and print its summary); no sweep")
    p.add_argument("--compare", nargs=2, metavar=("A", "B"), help="cell-by-cell agreement of two maps; no sweep")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    from spong_mj.maps.config import PRESETS, SWEEP_LAWS

    parser = build_parser()
    args = parser.parse_args(argv)
    if args.show or args.compare:
        check_alone(parser, args)
    if args.show:
        from spong_mj.maps.analysis import summary
        from spong_mj.maps.files import open_map

        ds = open_map(args.show)
        if ds.attrs.get("kind") == "score map":
            from spong_mj.studies.scores.maps import plot_score_map, score_map_summary

            png = plot_score_map(ds, Path(args.show).with_suffix(".png"))
            print(score_map_summary(ds))
        else:
            from spong_mj.viz.plots import plot_map

            png = plot_map(ds, Path(args.show).with_suffix(".png"))
            print(summary(ds))
        print(f"wrote {png}")
        return 0
    if args.compare:
        from spong_mj.maps.analysis import compare_maps

        print(compare_maps(*args.compare))
        return 0
    file_values = load_toml(args.config) if args.config else {}
    for key in ACTIONS:
        if key in file_values:
            raise InputError(f"{args.config}: {key!r} is a command-line action, not a key of a config file")
    run_values = {k: file_values.pop(k) for k in RUN_KEYS if k in file_values}
    skip = ("preset", "config", "out", "verify", "no_progress", "force", "show", "compare", "gain") + DIST_KEYS \
        + SCORE_KEYS
    cli = {k: v for k, v in vars(args).items() if v is not None and k not in skip}
    cli.update(law_values(args, axes=True))
    for key in RUN_KEYS:
        if getattr(args, key) is not None:
            run_values[key] = getattr(args, key)
    preset = run_values.get("preset")
    if preset is not None and preset not in PRESETS:
        raise InputError(f"{args.config}: preset {preset!r}: allowed {', '.join(PRESETS)}")
    verify_n = run_values.get("verify", 0)
    if isinstance(verify_n, bool) or not isinstance(verify_n, int) or verify_n < 0:
        raise InputError(f"--verify must be a whole number >= 0, got {verify_n!r}")
    for key in ("no_progress", "force"):
        if not isinstance(run_values.get(key, False), bool):
            raise InputError(f"{args.config}: {key} must be true or false, got {run_values[key]!r}")
    if not isinstance(run_values.get("out", ""), str):
        raise InputError(f"{args.config}: out must be a file name (a string), got {run_values['out']!r}")
    controller = cli.get("controller") or file_values.get("controller") or "pfl1"
    # a preset applies unless a config file is given without one
    values: dict[str, Any] = {"controller": controller}
    if ":" not in str(controller) and controller not in SWEEP_LAWS:
        raise InputError(f"controller {controller!r}: allowed {', '.join(SWEEP_LAWS)} or MODULE:NAME")
    if preset and controller not in SWEEP_LAWS:
        raise InputError(f"--preset {preset}: presets exist for the built-in laws ({', '.join(SWEEP_LAWS)}) only")
    if (preset or not args.config) and controller in SWEEP_LAWS:
        values.update(PRESETS[preset or "default"][controller])
    values.update(file_values)
    values.update(cli)
    config = config_from_mapping(values, args.config or "options")
    if verify_n:  # the verified cells run on MuJoCo C too
        from spong_mj.engines.simulation import check_law_for

        check_law_for(config.law, ("mujoco",), options=dict(config.options))
    stem = f"{preset or ('default' if not args.config else Path(args.config).stem)}_{config.law.name}"
    from spong_mj.maps.gain_map import default_suffix, map_size

    out_name = f"{stem}{default_suffix(map_size(config)[0])}" if not args.score else f"{stem}_{args.score}.npz"
    out = run_values.get("out") or Path("runs") / out_name
    if args.score or any(getattr(args, k) is not None for k in SCORE_KEYS):
        from spong_mj.cli.score import run_score_map

        return run_score_map(args, cli, config, Path(out), verify_n, progress=not run_values.get("no_progress"),
                             force=bool(run_values.get("force")))
    join_processes(args)
    use_compile_cache(not args.no_compile_cache)
    return run_sweep(config, out, verify_n, progress=not run_values.get("no_progress"),
                     force=bool(run_values.get("force")), argv=argv)


DIST_KEYS = ("coordinator", "num_processes", "process_id", "distributed", "dist_timeout", "heartbeat_timeout",
             "no_compile_cache")


def join_processes(args) -> None:
    """jax.distributed.initialize for --coordinator/--num-processes/--process-id or --distributed."""
    from spong_mj.maps import distributed

    explicit = [args.coordinator, args.num_processes, args.process_id]
    if args.distributed and any(v is not None for v in explicit):
        raise InputError("--distributed detects the processes itself: give it without --coordinator,"
                         " --num-processes and --process-id")
    if args.distributed or any(v is not None for v in explicit):
        timeouts = {"timeout_s": args.dist_timeout, "heartbeat_timeout_s": args.heartbeat_timeout}
        distributed.initialize(*explicit, **{k: v for k, v in timeouts.items() if v is not None},
                               log=lambda line: print(line, flush=True))
    elif args.dist_timeout or args.heartbeat_timeout:
        raise InputError("--dist-timeout and --heartbeat-timeout go with a distributed run (--coordinator ... or"
                         " --distributed)")


def check_alone(parser, args) -> None:
    """--show and --compare replace the sweep: refuse the options they would ignore."""
    if args.show and args.compare:
        raise InputError("--show and --compare: give one of them")
    action = "--show" if args.show else "--compare"
    ignored = [max(a.option_strings, key=len) for a in parser._actions
               if a.dest not in ("help", "show", "compare") and getattr(args, a.dest) is not None]
    if ignored:
        raise InputError(f"{', '.join(ignored)}: not used with {action}, which reads the map(s) as they are")


def run_sweep(config, out, verify_n: int, *, progress: bool, force: bool, argv) -> int:
    """Compute (or resume, or reuse) the map into `out`, verify cells, plot its heatmap, print the summary."""
    from tqdm import tqdm

    from spong_mj.core.files import check_writable
    from spong_mj.maps import distributed
    from spong_mj.maps.analysis import summary, verify_map
    from spong_mj.maps.files import save_map
    from spong_mj.maps.gain_map import check_size, existing_map, gain_map, map_size
    from spong_mj.maps.zarr_store import is_zarr, set_meta

    index, n_processes = distributed.process()
    lead = index == 0
    out = check_writable(out, (".npz", ".nc", ".zarr"))
    zarr = is_zarr(out)  # the store is written where the chunks are computed, and is its own checkpoint
    kept = out if zarr else Path(f"{out}.partial")
    ds = existing_map(out, config, force=force)
    progress = progress and lead
    written = [out] if ds is None or verify_n else []
    if ds is not None:
        print(f"{out} holds the map of this configuration already: reused, no cells run (--force recomputes it)")
    else:
        check_size(*map_size(config), folder=out.parent, copies=1 if zarr else 2, assembled=not zarr)  # before the work
        if progress:
            sys.stderr.write(f"setting up the {config.engine} engine and compiling a batch of cells"
                             " (seconds to a minute, before the progress bar) ...\n")
        bar, close = progress_bar(f"{config.law.name} map", progress)
        try:
            ds = gain_map(config, checkpoint=None if zarr else kept, out=out, force=force if zarr else True,
                          progress=bar, log=print, compile_cache=False)  # the command's --no-compile-cache decided it
        except KeyboardInterrupt:
            close()
            command = shlex.join(["python", "-m", "spong_mj.sweep", *(sys.argv[1:] if argv is None else argv)])
            sys.stderr.write(f"finished chunks are kept in {kept}; resume with: {command}\n")
            raise
        close()
        if ds is None:  # a process other than process 0: its share is in the checkpoint folder
            print(f"process {index} of {n_processes}: its chunks are done; process 0 "
                  + (f"completes {out}" if zarr else f"writes {out}"))
            return 0
    if verify_n:
        n = min(verify_n, ds["captured"].size)
        clamp = f" (the map has {n} cells)" if n < verify_n else ""
        print(f"verifying {n} random cells on MuJoCo C (float64){clamp} ...")
        bar, close = progress_bar("verify on MuJoCo C", progress)
        try:
            report = verify_map(ds, n, config=config, log=lambda line: tqdm.write(line, file=sys.stdout), progress=bar)
        finally:
            close()
        ds.attrs["verify"] = report.as_dict()
        if zarr:
            set_meta(out, ds.attrs)
        else:
            save_map(ds, out)
        print(f"verify: {report.agree} of {report.n} verdicts agree with MuJoCo C;"
              f" {report.disagree_on_boundary} disagreement(s) next to the success boundary,"
              f" {report.disagree_off_boundary} elsewhere")
    from spong_mj.viz.plots import plot_map

    written.append(plot_map(ds, out.with_suffix(".png")))
    print(summary(ds))
    print(f"wrote {' and '.join(map(str, written))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run("spong_mj.sweep", main))
