"""Shared command-line plumbing: one-line errors, checked number types, text tables."""

from __future__ import annotations

import argparse
import atexit
import dataclasses
import functools
import gc
import math
import os
import sys
from typing import Callable, Sequence

# argparse's number types, which every command takes from here
from spong_mj.cli.parsing import (  # noqa: F401 (re-exported for the commands)
    check_model_file,
    eval_number,
    finite_float,
    model_file,
    nonnegative_float,
    positive_float,
    positive_int,
)
from spong_mj.core.caches import use_compile_cache  # noqa: F401 (re-exported for the commands)
from spong_mj.core.errors import InputError
from spong_mj.engines.devices import use_cpu_devices


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error message (no usage dump) and exit status 2.

    A value that starts with '-' (--x0 -pi/2,0,0,0 or --kp -5:5:3) is taken as the
    option's value rather than as an unknown option.  No abbreviations: `--u 5:80:256` is an unknown
    option (or a law's gain `u`), never `--unroll`.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, allow_abbrev=False, **kwargs)

    def parse_args(self, args=None, namespace=None):
        args = list(sys.argv[1:] if args is None else args)
        takes_value = {s for a in self._actions if a.option_strings and a.nargs is None
                       and not isinstance(a, (argparse._StoreTrueAction, argparse._StoreFalseAction))
                       for s in a.option_strings}
        glued, i = [], 0
        while i < len(args):
            tok = args[i]
            if tok in takes_value and i + 1 < len(args) and args[i + 1].startswith("-") \
                    and args[i + 1] not in self._option_string_actions:
                glued.append(f"{tok}={args[i + 1]}")
                i += 2
                continue
            glued.append(tok)
            i += 1
        return super().parse_args(glued, namespace)

    def error(self, message: str):  # noqa: D401 - argparse API
        sys.stderr.write(f"{self.prog}: error: {message} (see --help)\n")
        raise SystemExit(2)


def use_memory_on_demand(environ=os.environ) -> None:
    """Let JAX take GPU memory as it needs it (XLA_PYTHON_CLIENT_PREALLOCATE=false) unless the user
    chose: preallocating 75 % of a GPU's memory cost about 3 s of every command's start on one H200
    (139 GiB; 4.6 s -> 0.3 s from `import jax` to the first transfer), more than any map needs."""
    environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")


def use_quick_exit() -> None:
    """At exit, leave the objects still alive to the operating system: `gc.freeze()` in an atexit handler,
    so that Python's last garbage collections, while it finalizes, need not traverse them (after a small map
    on the 2-core CPU, 0.22-0.45 s between the command's last line and its end, 0.07 s with this; most of it
    traversing JAX's objects).  The other atexit handlers still run, and objects freed by reference counting
    are still freed; only objects in reference cycles at exit are not collected, and Python does not promise
    their finalizers then anyway (the commands close their files and processes themselves).  It holds for
    the rest of the process, also where run() is called in one (tests, a notebook)."""
    atexit.unregister(gc.freeze)  # once, however often run() is called
    atexit.register(gc.freeze)


def run(prog: str, main: Callable[[Sequence[str] | None], int | None], argv: Sequence[str] | None = None) -> int:
    """Run a CLI main (the entry point's set-up: CPU devices, see engines.devices.use_cpu_devices; GPU memory on
    demand, use_memory_on_demand; a quick exit, use_quick_exit): InputError -> 'prog: error: ...' and
    exit 2; Ctrl-C -> exit 130."""
    use_cpu_devices()
    use_memory_on_demand()
    use_quick_exit()
    try:
        return int(main(argv) or 0)
    except InputError as exc:
        sys.stderr.write(f"{prog}: error: {exc.flagged()}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"{prog}: interrupted\n")
        return 130


def progress_bar(desc: str, enabled: bool, unit: str = "cell"):
    """A progress(done, total, steps_per_s=None) callback and its closer: a tqdm bar on stderr where
    stderr is a terminal; elsewhere (a log file, a pipe) whole lines, each ending with a newline, at
    most one per PLAIN_INTERVAL_S seconds and the last one at the end."""
    from tqdm import tqdm

    state = {}
    if enabled and not sys.stderr.isatty():
        return _plain_progress(desc, unit)

    def progress(done: int, total: int, steps_per_s=None) -> None:
        bar = state.get("bar")
        if bar is None:
            bar = state["bar"] = tqdm(total=total, unit=unit, disable=not enabled, dynamic_ncols=True,
                                      file=sys.stderr, desc=desc)
        bar.update(done - bar.n)
        if steps_per_s:
            bar.set_postfix_str(f"{steps_per_s:.3g} steps/s")

    return progress, lambda: state.get("bar") and state["bar"].close()


PLAIN_INTERVAL_S = 5.0


def _plain_progress(desc: str, unit: str):
    import time

    state = {"last": None, "line": None, "t": -math.inf}

    def line(done: int, total: int, steps_per_s) -> str:
        rate = f", {steps_per_s:.3g} steps/s" if steps_per_s else ""
        return f"{desc}: {done:,}/{total:,} {unit}s ({100 * done / max(total, 1):.0f} %){rate}\n"

    def progress(done: int, total: int, steps_per_s=None) -> None:
        state["line"] = line(done, total, steps_per_s)
        now = time.monotonic()
        if now - state["t"] >= PLAIN_INTERVAL_S or done >= total:
            state["t"], state["last"] = now, state["line"]
            sys.stderr.write(state["line"])
            sys.stderr.flush()

    def close() -> None:
        if state["line"] is not None and state["line"] != state["last"]:
            sys.stderr.write(state["line"])

    return progress, close


# --- options shared by simulate, render and sweep -------------------------------------------


def add_model_args(parser: argparse.ArgumentParser) -> None:
    """--model and --set, as spong_mj.model.params declares them."""
    from spong_mj.cli.options import add_option
    from spong_mj.model.params import MODEL_OPTION, SET_OPTION

    add_option(parser, "model", MODEL_OPTION, None, defaults=True)
    add_option(parser, "set", SET_OPTION, (), defaults=True)


def load_model_from_args(args, plant_set: dict[str, float] | None = None):
    """The model of --model with its --set parameters (and then the `plant_set` ones)."""
    from spong_mj.cli.parsing import parse_assignment
    from spong_mj.model.mjcf import load_model

    return load_model(args.model, {**dict(parse_assignment(s) for s in args.overrides), **(plant_set or {})})


def add_plant_set_arg(parser) -> None:
    """--plant-set, as spong_mj.model.params declares it."""
    from spong_mj.cli.options import add_option
    from spong_mj.model.params import PLANT_SET_OPTION

    add_option(parser, "plant_set", PLANT_SET_OPTION, (), defaults=True)


def plant_set_from_args(args) -> dict[str, float]:
    from spong_mj.cli.parsing import parse_assignment

    return dict(parse_assignment(s, "--plant-set") for s in args.plant_set or ())


@functools.cache
def disturbance_flags() -> tuple:
    """(flag, field, argparse type, metavar, help, unit) of each option `Disturbances` declares for the
    command line (the pulses and the seed have flags of their own); read when a parser asks."""
    from spong_mj.cli.options import number_type
    from spong_mj.control.disturbances import Disturbances
    from spong_mj.core.options import declared, flag

    return tuple((flag(name), name, str if spec.kind == "pair" else number_type(spec), spec.metavar, spec.help,
                  spec.unit) for name, spec, _ in declared(Disturbances) if spec.cli)



def add_disturbance_args(parser) -> None:
    from spong_mj.control.disturbances import Disturbances, Pulses

    g = parser.add_argument_group("disturbances (spong_mj.control.disturbances; all off by default; noise, delay and the"
                                  " torque's response model a sampled controller: --feedback zoh)")
    for flag, _, kind, metavar, text, unit in disturbance_flags():
        g.add_argument(flag, type=kind, metavar=metavar, help=text + (f" [{unit}]" if unit else ""))

    p = Pulses()
    g.add_argument("--pulses", action="store_true",
                   help="Gaussian torque pulses, drawn from --seed as the leaderboard draws them (spong_mj.control.disturbances."
                        f"Pulses: {p.per_joint} a joint on joints {p.joints}, over {p.horizon:g} s, {p.gap:g} s apart"
                        f" and more, {p.width[0]:g}-{p.width[1]:g} s wide, {p.amplitude[0]:g}-{p.amplitude[1]:g} N m)")
    g.add_argument("--seed", type=int, help=f"seed of the noise and the pulses (default {Disturbances().seed})")


def disturbances_from_args(args):
    """The `Disturbances` the flags give (None: no flag given)."""
    from spong_mj.cli.parsing import parse_joint_pair
    from spong_mj.control.disturbances import Disturbances, Pulses

    given = {field: getattr(args, field) for _, field, *_ in disturbance_flags() if getattr(args, field) is not None}
    for flag, field in (("--damping", "damping"), ("--coulomb", "coulomb")):
        if field in given:
            given[field] = parse_joint_pair(given[field], flag)
    if args.pulses:
        given["pulses"] = Pulses()
    if args.seed is not None:
        given["seed"] = args.seed
    disturbances = Disturbances(**given) if given else None
    if args.seed is not None and not disturbances.random:
        raise InputError(f"--seed {args.seed} has no effect: nothing is random without --position-noise,"
                         " --velocity-noise, --torque-noise or --pulses")
    return disturbances


CONTROLLER_HELP = ("pfl1: Sigma1 (non-collocated PFL); pfl2: Sigma2 (collocated PFL); energy: energy shaping;"
                   " lqr: balance only; dfki_pfl: DFKI's non-collocated PFL (the leaderboard's); dfki_energy: Xin's energy"
                   " controller (DFKI's); or a law of your own"
                   " as an import path MODULE:NAME (default pfl1)")


def gain_type(gain):
    """The argparse type of a gain option: its range's check where a standard one fits."""
    if gain.lo == 0 and math.isinf(gain.hi):
        return nonnegative_float if gain.closed_lo else positive_float
    return finite_float


def add_law_args(group, axes: bool = False) -> None:
    """The built-in laws' gains, settings and options as options (None: the law's default), and
    --gain NAME=VALUE for any law's.  axes: values are map axes (LO:HI:N, A,B,C or a number)."""
    from spong_mj.control.laws import BUILTIN_LAWS, builtin_numbers

    for name, gain in builtin_numbers().items():
        users = "/".join(law.name for law in BUILTIN_LAWS.values() if name in law.number_names())
        if axes:
            group.add_argument(f"--{name.replace('_', '-')}", metavar="LO:HI:N", default=None,
                               help=f"{gain.doc} ({users}) axis (or A,B,C or a number)")
        else:
            group.add_argument(f"--{name.replace('_', '-')}", type=gain_type(gain), default=None,
                               help=f"{gain.doc} ({users}; default: the law's documented setting)")
    options = {o.name: o for law in BUILTIN_LAWS.values() for o in law.options}
    for name, option in options.items():
        group.add_argument(f"--{name}", choices=option.choices, default=None, help=f"{option.doc} (default {option.default})")
    group.add_argument("--gain", action="append", default=None, metavar="NAME=" + ("LO:HI:N" if axes else "VALUE"),
                       help="a gain, setting or option of any law by name, repeatable (for laws of your own)")


def law_values(args, axes: bool = False) -> dict:
    """The gain/setting/option values given on the command line (name -> text, number or choice)."""
    from spong_mj.control.laws import BUILTIN_LAWS, builtin_numbers

    names = list(builtin_numbers()) + [o.name for law in BUILTIN_LAWS.values() for o in law.options]
    values = {n: getattr(args, n) for n in names if getattr(args, n, None) is not None}
    for text in getattr(args, "gain", None) or []:
        name, sep, value = text.partition("=")
        name = name.strip()
        if not sep or not name.isidentifier():
            raise InputError(f"--gain expects NAME={'LO:HI:N' if axes else 'VALUE'}, got {text!r}")
        if name in values:
            raise InputError(f"--gain {name}: given twice")
        values[name] = value.strip()
    return values


def add_controller_args(parser: argparse.ArgumentParser, gains: bool = True) -> None:
    """--controller, its gains (None: the law's documented default), capture, switch, limits (the supervisor's
    flags as `spong_mj.simulate` declares them)."""
    from spong_mj.cli.options import add_declared
    from spong_mj.engines.simulation import simulate

    g = parser.add_argument_group("controller")
    g.add_argument("--controller", default="pfl1", metavar="LAW", help=CONTROLLER_HELP)
    if gains:
        add_law_args(g)
    add_declared(g, simulate, only=("capture", "release"), defaults=True)
    g.add_argument("--no-switch", action="store_true", help="never hand over to the LQR")
    add_declared(g, simulate, only=("torque_limit", "feedback"), defaults=True)


def controller_from_args(args):
    """The ControllerConfig of the options; a gain or option the law does not have is refused."""
    from spong_mj.control.laws import resolve_law
    from spong_mj.control.supervisor import Capture, ControllerConfig

    law = resolve_law(args.controller)
    capture = dataclasses.replace(Capture.parse(args.capture), release=args.release)
    return ControllerConfig(law, **law_settings(args, law), capture=capture, switch=not args.no_switch,
                            torque_limit=args.torque_limit, feedback=args.feedback)


def law_settings(args, law) -> dict:
    """The command line's values for `law`: numbers for its gains and settings (--gain text evaluated,
    'pi' allowed), choices for its options; checked by ControllerConfig."""
    values = law_values(args)
    for name, value in values.items():
        if isinstance(value, str) and name not in {o.name for o in law.options}:
            try:
                values[name] = float(eval_number(value))
            except ValueError:
                raise InputError(f"--gain {name}: {value!r} is not a number") from None
    return values


BYTES_PER_SAMPLE = 150  # one sample of a trajectory (t, state, torque, mode, energy), with the engines' copies


def check_run_memory(what: str, duration: float, dt: float) -> None:
    """Refuse up front a run whose trajectory (duration / dt samples) cannot fit in memory."""
    from spong_mj.core.files import check_memory

    n = round(duration / dt) + 1
    check_memory(f"{what} {duration:g} s ({n:,} samples at dt = {dt:g} s)", n, BYTES_PER_SAMPLE,
                 lambda m: f"at most {(m - 1) * dt:g} s here")


def announce_run(model, config, x0, duration: float, dt: float, engine: str = "mujoco") -> None:
    """On stderr, before a run of more than a few seconds: what runs and about how long it takes.
    The MuJoCo C loop reports no progress of its own: it is timed here on 10 and 1,010 steps (after a
    few steps that pay the one-time set-up), which give its cost per rollout and per step."""
    import time

    from spong_mj.engines.trajectory import simulate

    n = round(duration / dt)
    if engine != "mujoco":
        if n > 100_000:
            sys.stderr.write(f"compiling the {engine} engine's loop, then {n:,} steps ...\n")
        return
    if n <= 5000:
        return
    simulate(model, config, x0, 10 * dt, dt)
    t0 = time.perf_counter()
    simulate(model, config, x0, 10 * dt, dt)
    t1 = time.perf_counter()
    simulate(model, config, x0, 1010 * dt, dt)
    per_step = max(time.perf_counter() - t1 - (t1 - t0), 0.0) / 1000
    eta = (t1 - t0) + n * per_step
    finish = time.strftime("%H:%M:%S", time.localtime(time.time() + eta))
    sys.stderr.write(f"simulating {duration:g} s ({n:,} RK4 steps) on MuJoCo C: about {eta:.2g} s,"
                     f" until {finish} ...\n")


def add_success_rule_args(parser: argparse.ArgumentParser) -> None:
    """--window, --tol, --hold-tol: the success rule (`spong_mj.SuccessRule`: its declarations and defaults)."""
    from spong_mj.cli.options import add_declared
    from spong_mj.control.metrics import SuccessRule

    add_declared(parser.add_argument_group("success rule (spong_mj.SuccessRule)"), SuccessRule, defaults=True)


def add_run_args(parser: argparse.ArgumentParser, duration: float) -> None:
    """--duration (default `duration`), --dt and --x0, as `spong_mj.simulate` declares them."""
    from spong_mj.cli.options import add_option
    from spong_mj.core.options import declared
    from spong_mj.engines.simulation import DEFAULT_X0_TEXT, simulate

    g = parser.add_argument_group("simulation")
    specs = {name: (spec, default) for name, spec, default in declared(simulate)}
    add_option(g, "duration", specs["duration"][0], duration, defaults=True)
    add_option(g, "dt", *specs["dt"], defaults=True)
    add_option(g, "x0", specs["x0"][0], DEFAULT_X0_TEXT, defaults=True)


# --- JAX's persistent compilation cache --------------------------------------------------------

def add_batch_args(parser: argparse.ArgumentParser, engine: str = "mjx") -> None:
    """--engine (default `engine`) and --dtype of the batched studies (basin, robustness, score; as
    spong_mj.studies._keywords declares them) and the compile-cache switch."""
    from spong_mj.cli.options import add_option
    from spong_mj.studies._keywords import DTYPE, ENGINE

    add_option(parser, "engine", ENGINE, engine, defaults=True)
    add_option(parser, "dtype", DTYPE, "float32", defaults=True)
    add_compile_cache_args(parser)


def add_compile_cache_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--no-compile-cache", action="store_true", default=None,
                        help="don't use JAX's persistent compilation cache and the traced programs kept in it"
                             " (default: on, in $SPONG_MJ_COMPILE_CACHE or ~/.cache/spong_mj/jax;"
                             " SPONG_MJ_COMPILE_CACHE=off turns it off too)")
