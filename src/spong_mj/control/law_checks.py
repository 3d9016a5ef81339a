"""A user's law checked once, when it is loaded, on the engines it will run on, before any long work.

`check_law` checks its gain names against the options of what takes them, its torque function's
parameters, and its torque on sample states: one floating-point number per state for a NumPy
batch and a single state, once on the MuJoCo C loop's traced numbers (with the tracer the engines
give it), and under `jax.jit` (one state, and a block of states as the fused kernel gives them).
A failure is one `LawError` (an InputError) line naming the law, the file and line of its code, and
what to change; `law_errors` reports an exception raised in a law's code during a run the same way.
The built-in laws are not checked."""

from __future__ import annotations

import contextlib
import functools
import inspect
import linecache
import math
import numbers
import os
import re
import sys
import traceback
from typing import Callable, Iterable, Mapping

import numpy as np

from spong_mj.control.laws import BUILTIN_LAWS, PATHS, Law, Nominal, describe_parameters
from spong_mj.control.supervisor import ControllerConfig
from spong_mj.core.errors import InputError
from spong_mj.core.namespace import SUPPORTED, Traced, Vec, import_jax, is_jax_array
from spong_mj.model import analytic
from spong_mj.model.params import PAPER_TABLE1

# ControllerConfig's own keywords: a gain of these names could not be given
CONFIG_KEYWORDS = ("law", *(p.name for p in inspect.signature(ControllerConfig).parameters.values()
                            if p.kind is p.KEYWORD_ONLY))
SAMPLE_STATES = ((-math.pi / 2 + 0.1, 0.0, 0.0, 0.0), (0.3, -0.4, 1.2, -0.7), (1.4, 0.2, -0.5, 2.0))
SAMPLE_NOMINAL = Nominal(K=-np.ones(4), S=np.eye(4), lumped=PAPER_TABLE1.lumped())
CALLED_AS = ("M", "b", "x", "gains", "nominal")
PATH_ENGINES = {"numpy": "the MuJoCo C loop, engine mujoco", "jax": "engines mjx and analytic",
                "fused": "the fused GPU kernel"}
_FOREIGN = re.compile(r"\b(np|numpy|math|jnp|jax\.numpy|scipy(?:\.\w+)*)\.(\w+)\s*\(")


class LawError(InputError):
    """A law refused by its checks (one line: the law, where its code is, what to change)."""


def builtin(law: Law) -> bool:
    return any(law is b for b in BUILTIN_LAWS.values())


def check_law(law: Law, *, reserved: Iterable[str] = (), paths: Iterable[str] | None = None,
              options: Mapping[str, str] | None = None, trace: Callable | None = None) -> Law:
    """law, checked (`LawError` otherwise): no gain, setting or option named like `reserved` (the
    keywords and options of what takes the gains) or ControllerConfig's keywords; its torque
    function's parameters; its torque on `paths` (default: law.paths): 'numpy' a NumPy batch and one
    state, and once on the traced numbers of `trace` (the MuJoCo C loop's tracer,
    `spong_mj.engines._compile.tracer.trace`) where given, 'jax' one state under jax.jit, 'fused' a
    block of states under jax.jit.  options: the law's options (default theirs).  Each path is
    checked once per law and options."""
    if builtin(law):
        return law
    names = (*law.number_names(), *(o.name for o in law.options))
    clash = [n for n in names if n in (*CONFIG_KEYWORDS, *reserved)]
    if clash:
        raise failure(law, f"has a gain named like an option ({clash[0]}=, --{clash[0].replace('_', '-')}):"
                           " rename it")
    try:
        hash(law)  # each check is done once per law
    except TypeError:
        raise failure(law, "has a list where a tuple belongs (gains, settings, options, paths): give tuples") from None
    opts = tuple(sorted(({o.name: o.default for o in law.options} | dict(options or {})).items()))
    for path in law.paths if paths is None else paths:
        if path not in PATHS:
            raise InputError(f"path {path!r} unknown; allowed: {', '.join(PATHS)}")
        if not law.supports(path):
            raise failure(law, f"declares paths={law.paths!r}, without {path!r} ({PATH_ENGINES[path]}): run it on"
                               f" another engine, or add {path!r} to its paths")
        _checked(law, path, opts, trace if path == "numpy" else None)
    return law


@functools.lru_cache(maxsize=256)
def _checked(law: Law, path: str, options: tuple, trace: Callable | None) -> None:
    _check_signature(law, dict(options))
    if path == "numpy":
        _on_numpy(law, dict(options))
        if trace is not None:
            _on_trace(law, dict(options), trace)
    else:
        _on_jax(law, dict(options), () if path == "jax" else (len(SAMPLE_STATES),))


def _check_signature(law: Law, options: dict) -> None:
    try:
        signature = inspect.signature(law.torque)
    except (TypeError, ValueError):  # a callable without a signature to read: its calls will tell
        return
    try:
        signature.bind(*CALLED_AS, **options)
    except TypeError:
        called = ", ".join([*CALLED_AS, *(f"{k}=..." for k in options)])
        raise failure(law, f"takes {signature} but is called as torque({called}): give its torque function"
                           " these parameters") from None


def _on_numpy(law: Law, options: dict) -> None:
    x = np.array(SAMPLE_STATES)
    c = SAMPLE_NOMINAL.lumped
    M, b = analytic.mass_matrix(c, x), analytic.bias(c, x)
    gains = law.values_type()(**{g.name: g.default for g in law.numbers()})
    with np.errstate(all="ignore"):
        for rows, shape, where in ((slice(None), (len(x),), f"for a batch of {len(x)} NumPy states"),
                                   (1, (), "for one NumPy state")):
            out = call_checked(law, where, lambda: law.torque(M[rows], b[rows], x[rows], gains, SAMPLE_NOMINAL,
                                                              **options))
            check_torque(law, out, shape, where, numpy=True)


def _on_trace(law: Law, options: dict, trace: Callable) -> None:
    """The torque once on traced numbers (a Vec of them for x), the gains constants, as the MuJoCo C
    loop's Python programs run it."""
    where = "on the MuJoCo C loop's traced numbers"
    gains = law.values_type()(**{g.name: g.default for g in law.numbers()})

    def run(x):
        c = SAMPLE_NOMINAL.lumped
        out = law.torque(analytic.mass_matrix(c, x), analytic.bias(c, x), x, gains, SAMPLE_NOMINAL, **options)
        check_torque(law, out, (), where)

    call_checked(law, where, lambda: trace(run, [0.0] * 4))


def _on_jax(law: Law, options: dict, shape: tuple) -> None:
    """The torque traced by jax.jit (jax.eval_shape) on a Vec of float32 components of `shape` (one cell
    under vmap, or a block of the fused kernel), the gains and the nominal model traced."""
    jax = import_jax()  # where a law is traced, not before
    jnp = jax.numpy
    where = "under jax.jit" + (f" (a block of {shape[0]} states, as the fused kernel runs it)" if shape else "")
    spec = lambda v: jax.ShapeDtypeStruct(np.shape(v), jnp.float32)  # noqa: E731
    gains = law.values_type()(**{g.name: g.default for g in law.numbers()})
    nominal = jax.tree_util.tree_map(spec, SAMPLE_NOMINAL)

    def run(x, gains, nominal):
        x = Vec(x[..., i] for i in range(4))
        M, b = analytic.mass_matrix(nominal.lumped, x), analytic.bias(nominal.lumped, x)
        out = law.torque(M, b, x, gains, nominal, **options)
        check_torque(law, out, shape, where)
        return out

    state = jax.ShapeDtypeStruct((*shape, 4), jnp.float32)
    try:
        call_checked(law, where, lambda: jax.eval_shape(run, state, jax.tree_util.tree_map(spec, gains), nominal))
    except LawError as error:
        if "with Python `if`" not in str(error):
            raise
        try:  # with the gains as constants it traces: the branch is on a gain
            call_checked(law, where, lambda: jax.eval_shape(lambda x, n: run(x, gains, n), state, nominal))
        except LawError:
            raise error from None
        raise failure(law, f"branches on a gain with Python `if` {where}, which traces the gains: use xp.where"
                           " (or paths=('numpy',) for the MuJoCo C loop only)") from None


def call_checked(law: Law, where: str, call: Callable):
    """call() (the law's torque on sample inputs); what it raises as one LawError line."""
    try:
        return call()
    except LawError:
        raise
    except (Exception, SystemExit) as exc:  # noqa: BLE001  whatever a user's code raises (or a sys.exit that
        raise failure(law, exc=exc, where=where) from None  # would end the command silently), told in one line


def check_torque(law: Law, out, shape: tuple, where: str, numpy: bool = False) -> None:
    """A LawError unless `out` is floating-point torques of `shape` (a traced number: one torque)."""
    if out is None:
        raise failure(law, f"returns None {where}: return the torque (is a `return` missing?)")
    if isinstance(out, Vec):
        raise failure(law, f"returns {len(out)} numbers per state {where}, not one torque: index the vectors"
                           " (b[..., 1], not b)")
    if isinstance(out, Traced):
        got, kind = (), {None: "f", float: "f", int: "i", bool: "b"}[out.kind]
    elif isinstance(out, (numbers.Number, np.ndarray, np.generic)) or is_jax_array(out):
        if numpy and is_jax_array(out):
            raise failure(law, f"returns a JAX array {where} (jax.numpy called directly?): use"
                               " xp = spong_mj.namespace(x, M)")
        got, kind = np.shape(out), np.dtype(getattr(out, "dtype", type(out))).kind
    else:
        raise failure(law, f"returns a {type(out).__name__} {where}, not numbers: return the torque, one"
                           " number per state")
    if got != shape:
        raise failure(law, f"returns shape {got} {where}, not {shape}: return one torque per state (index the"
                           " vectors: b[..., 1], x[..., 0]; 0.0 * x[..., 0] for a constant)")
    if kind != "f":
        raise failure(law, f"returns {'booleans' if kind == 'b' else 'integers'} {where}: return floating-point"
                           " torques (xp.where(c, 1.0, 0.0) for a condition)")


def _jax_errors(*names: str) -> tuple[type, ...]:
    """JAX's exception classes of these names; none where JAX is not imported (then nothing was traced by it)."""
    jax = sys.modules.get("jax")
    return tuple(getattr(jax.errors, name) for name in names) if jax is not None else ()


def failure(law: Law, what: str = "", *, exc: BaseException | None = None, where: str = "") -> LawError:
    """The one-line LawError: 'law NAME (FILE:LINE) what', or what `exc` (raised in the law's code) says."""
    path, line = _source(law, exc)
    head = f"law {law.name!r} ({os.path.basename(path)}:{line})" if path else f"law {law.name!r}"
    if exc is None:
        return LawError(f"{head} {what}")
    text = " ".join(str(exc).split("\n")[0].split()) or type(exc).__name__
    code = linecache.getline(path, line) if path else ""
    foreign = _FOREIGN.search(code)
    if isinstance(exc, InputError):
        what = f": {' '.join(str(exc).split())}"
    elif isinstance(exc, SystemExit):
        what = f" calls sys.exit({exc.code!r}) {where}: a law returns the torque (raise an exception to stop a run)"
    elif isinstance(exc, _jax_errors("TracerBoolConversionError")) or "truth value" in text:
        what = " branches on the state with Python `if` (or and/or/not): use xp.where"
    elif foreign and isinstance(exc, (TypeError, ValueError, *_jax_errors("ConcretizationTypeError"))):
        module, name = foreign.groups()
        fix = f"use xp.{name}" if name in SUPPORTED else "write it with the namespace's functions"
        what = f" calls {module}.{name}, not the namespace's, {where}: {fix} (xp = spong_mj.namespace(x, M))"
    elif isinstance(exc, AttributeError) and isinstance(getattr(exc, "obj", None), law.values_type()):
        what = (f" uses gains.{exc.name}, which it does not declare ({describe_parameters(law)}): add"
                f" Gain({exc.name!r}, DEFAULT) to its gains, or use one of them")
    elif "** or pow()" in text:
        what = f" uses ** {where}, which have no power: multiply (x * x)"
    elif code.lstrip().startswith("raise"):
        what = f" raised {type(exc).__name__}: {' '.join(str(exc).split())}"
    else:
        what = f" fails {where} ({type(exc).__name__}: {text}): use the namespace's operations (spong_mj.namespace)"
    return LawError(head + what)


def _source(law: Law, exc: BaseException | None) -> tuple[str | None, int]:
    """The file of the law's torque function and the line in it where exc was raised (innermost), else
    the function's first line; (None, 0) where no source is known."""
    fn = inspect.unwrap(law.torque)
    fn = getattr(fn, "func", fn)  # functools.partial
    code = getattr(fn, "__code__", None) or getattr(getattr(fn, "__call__", None), "__code__", None)
    if code is None:
        return None, 0
    lines = [n for f, n in traceback.walk_tb(exc.__traceback__) if f.f_code.co_filename == code.co_filename] \
        if exc is not None else []
    return code.co_filename, lines[-1] if lines else code.co_firstlineno


@contextlib.contextmanager
def law_errors(law: Law):
    """While the block runs (a run of the law), an exception raised in the law's code (its torque
    function's file) as one LawError line with the law's own message; other exceptions pass."""
    try:
        yield
    except (Exception, SystemExit) as exc:
        if isinstance(exc, LawError) or builtin(law) or not _raised_in(law, exc):
            raise
        raise failure(law, exc=exc, where="during the run") from None


def _raised_in(law: Law, exc: BaseException) -> bool:
    path, _ = _source(law, None)
    return path is not None and any(f.f_code.co_filename == path for f, _ in traceback.walk_tb(exc.__traceback__))


def arithmetic_fault(law: Law, exc: BaseException, t: float) -> LawError:
    """A division by zero (or int() of nan or inf) at time t of the MuJoCo C loop, as one LawError line."""
    what = "divides by zero" if isinstance(exc, ZeroDivisionError) else "converts a non-finite number to int"
    return failure(law, f"{what} at t = {t:.6g} s on the MuJoCo C loop ({exc}), whose Python floats raise where"
                        " NumPy gives inf or nan: keep divisors away from 0 (xp.where picks a value, yet divides)")
