"""Per-rollout verdicts, computed online (inside the rollout loop) or over a stored trajectory.

One definition serves both: `observe` folds sample k (x, mode, tau) into a
`Tally`; `finish` turns the tally into the verdict.  A rollout is *captured*
when it entered the capture region and stayed balanced: from its last switch
into balance mode to the end, the angle error from upright never exceeded
`hold_tol`, and over the final `window` seconds every sample is in balance mode
within `tol`.  Its capture time is that last switch into balance mode.  A rollout whose state
becomes non-finite (or too fast) stops there as DIVERGED; one whose torque becomes NaN or infinite
(`stop_unless`) stops there with a status of its own, NONFINITE_TORQUE.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from spong_mj.control.supervisor import BALANCE
from spong_mj.core.checks import real_number, real_or_same
from spong_mj.core.errors import InputError
from spong_mj.core.namespace import namespace
from spong_mj.core.options import option
from spong_mj.model.coords import upright_error

COMPLETED, DIVERGED, NONFINITE_TORQUE = 0, 1, 2  # status codes
STATUS_NAMES = {COMPLETED: "completed", DIVERGED: "diverged", NONFINITE_TORQUE: "non-finite torque"}


@dataclasses.dataclass(frozen=True, kw_only=True)
class SuccessRule:
    """When a rollout counts as captured (angle error: max(|q1 - pi/2|, |q2|), wrapped).

    window, tol: every sample of the last `window` s in balance mode with error <= tol.
    hold_tol: the error never exceeded it after the last switch into balance mode.
    max_rate: a rollout whose |dq1| or |dq2| exceeds it (rad/s), or whose state
    becomes non-finite, is stopped there and marked diverged.
    """

    window: float = option(2.0, minimum=0, unit="s", help="captured: balanced over the last WINDOW")
    tol: float = option(0.05, minimum=0, strict=True, unit="rad",
                        help="captured: angle error within TOL over the window")
    hold_tol: float = option(math.pi / 2, minimum=0, strict=True, unit="rad", default_text="pi/2",
                             help="captured: the error never above HOLD_TOL after the last capture")
    max_rate: float = option(1000.0, minimum=0, strict=True, unit="rad/s", cli=False,
                             help="a rollout whose |dq1| or |dq2| exceeds it is stopped and marked diverged")

    def __post_init__(self) -> None:
        for name in ("window", "tol", "hold_tol", "max_rate"):
            v = real_or_same(getattr(self, name))  # a NumPy scalar as a Python number
            if real_number(v) is None or not math.isfinite(v) or v < 0 or (v == 0 and name != "window"):
                raise InputError(f"success rule {name} must be a finite number > 0, got {v!r}")
            object.__setattr__(self, name, v)

    def describe(self) -> str:
        return (f"captured = in balance mode with max(|q1 - pi/2|, |q2|) <= {self.tol:g} rad (wrapped)"
                f" over the last {self.window:g} s, and <= {self.hold_tol:g} rad ever since the last capture")


class Tally(NamedTuple):
    """Running record of a rollout (each field a scalar, batched under vmap).

    Sample k is the state at t = k dt with the mode and torque applied from it;
    indices, not times, are kept so that float32 and float64 runs agree exactly.
    """

    k_capture: object  # sample of the latest switch into balance mode (0 if it starts there, -1: none)
    k_last_bad: object  # latest sample not in balance within tol (-1: none)
    hold_error: object  # max angle error since the latest switch into balance mode
    peak_torque: object  # max |tau|
    peak_energy: object  # max total energy
    n_captures: object  # switches into balance mode
    mode: object  # mode of the latest sample
    x: object  # latest finite state
    diverged: object  # stopped: a runaway state, or a non-finite torque
    bad_torque: object  # stopped by a non-finite torque (`stop_unless`)


class Verdict(NamedTuple):
    captured: object
    t_capture: object  # time of the final capture [s]; nan unless captured
    final_error: object  # max wrapped angle error at the end [rad]
    peak_torque: object  # [N m]
    peak_energy: object  # [J]
    n_captures: object
    status: object  # COMPLETED, DIVERGED or NONFINITE_TORQUE


def start(x0, mode0) -> Tally:
    """A tally before the first sample (x0 fixes the float dtype)."""
    xp = namespace(x0)
    x0 = xp.asarray(x0)
    i32 = lambda v: xp.asarray(v, dtype=xp.int32)  # noqa: E731
    flt = lambda v: xp.asarray(v, dtype=x0.dtype)  # noqa: E731
    return Tally(
        k_capture=i32(xp.asarray(mode0) == BALANCE) - 1, k_last_bad=i32(-1), hold_error=flt(0.0),
        peak_torque=flt(0.0), peak_energy=flt(-math.inf),
        n_captures=i32(0), mode=i32(mode0), x=x0, diverged=xp.asarray(False), bad_torque=xp.asarray(False),
    )


def angle_error(x):
    """max(|q1 - pi/2|, |q2|), angles wrapped: distance from upright in rad."""
    xp = namespace(x)
    e = upright_error(x)
    return xp.maximum(xp.abs(e[..., 0]), xp.abs(e[..., 1]))


def is_runaway(x, rule: SuccessRule):
    """Non-finite state or a rate beyond rule.max_rate."""
    xp = namespace(x)
    finite = xp.isfinite(x[..., 0]) & xp.isfinite(x[..., 1]) & xp.isfinite(x[..., 2]) & xp.isfinite(x[..., 3])
    return ~finite | (xp.maximum(xp.abs(x[..., 2]), xp.abs(x[..., 3])) > rule.max_rate)


def observe(tally: Tally, k, x, mode, tau, energy, rule: SuccessRule) -> Tally:
    """Fold sample k (x, mode, tau, energy) into the tally.  A diverged rollout stays frozen."""
    xp = namespace(x, tally)
    ok = ~tally.diverged & ~is_runaway(x, rule)
    entered = ok & (mode == BALANCE) & (tally.mode != BALANCE)
    error = angle_error(x)
    good = (mode == BALANCE) & (error <= rule.tol)
    hold = xp.where(entered, error, xp.maximum(tally.hold_error, error))
    return Tally(
        k_capture=xp.where(entered, k, tally.k_capture).astype(xp.int32),
        k_last_bad=xp.where(ok & ~good, k, tally.k_last_bad).astype(xp.int32),
        hold_error=xp.where(ok, hold, tally.hold_error),
        peak_torque=xp.where(ok, xp.maximum(tally.peak_torque, xp.abs(tau)), tally.peak_torque),
        peak_energy=xp.where(ok, xp.maximum(tally.peak_energy, energy), tally.peak_energy),
        n_captures=tally.n_captures + entered.astype(xp.int32),
        mode=xp.where(ok, mode, tally.mode).astype(xp.int32),
        x=xp.where(ok, x, tally.x),
        diverged=~ok,
        bad_torque=tally.bad_torque,
    )


def stop_unless(tally: Tally, finite) -> Tally:
    """The tally stopped after its latest sample, as NONFINITE_TORQUE, unless the torques applied from it
    were `finite` (True: none to check): the sample's, and continuous feedback's at the RK4 stages of
    the step from it.  Apart from `observe`, whose numbers it leaves as they were, bit for bit (a
    sample's NaN torque is in peak_torque)."""
    if finite is True:
        return tally
    xp = namespace(tally, finite)
    stop = xp.where(finite, False, ~tally.diverged)
    return tally._replace(diverged=tally.diverged | stop, bad_torque=tally.bad_torque | stop)


def window_samples(rule: SuccessRule, dt: float) -> int:
    return int(round(rule.window / dt))


def finish(tally: Tally, n_steps: int, dt: float, rule: SuccessRule) -> Verdict:
    """The verdict after samples 0..n_steps (duration n_steps dt): captured iff every
    sample after n_steps - round(window / dt) is in balance within tol, and the
    error stayed <= hold_tol since the last capture."""
    xp = namespace(tally)
    captured = (~tally.diverged & (tally.k_last_bad <= n_steps - window_samples(rule, dt))
                & (tally.hold_error <= rule.hold_tol))
    return Verdict(
        captured=captured,
        t_capture=xp.where(captured, tally.k_capture * dt, math.nan),
        final_error=angle_error(tally.x),
        peak_torque=tally.peak_torque,
        peak_energy=tally.peak_energy,
        n_captures=tally.n_captures,
        status=xp.where(tally.diverged, xp.where(tally.bad_torque, NONFINITE_TORQUE, DIVERGED),
                        COMPLETED).astype(xp.int32),
    )


def verdict_of_trajectory(x, mode, tau, energy, dt: float, rule: SuccessRule) -> Verdict:
    """The same verdict from stored samples x (n+1, 4), mode, tau, energy (n+1,), spaced dt."""
    tally = start(np.asarray(x[0]), mode[0])
    for k in range(len(x)):
        tally = stop_unless(observe(tally, np.int32(k), x[k], mode[k], tau[k], energy[k], rule), np.isfinite(tau[k]))
    return finish(tally, len(x) - 1, dt, rule)
