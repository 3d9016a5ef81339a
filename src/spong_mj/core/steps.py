"""The fixed-step time grid every engine runs on: `steps_for(duration, dt)`, bounded by MAX_STEPS."""

from __future__ import annotations

import math

from spong_mj.core.checks import real_number
from spong_mj.core.errors import InputError

MAX_STEPS = 10**8  # per rollout: 20 s at dt 0.2 us; at a CPU's ~1e7 steps/s, about 10 s for one cell


def steps_for(duration: float, dt: float) -> int:
    """The number of steps of dt in duration (a whole number, at most MAX_STEPS)."""
    given_duration, given_dt = duration, dt
    duration, dt = real_number(duration), real_number(dt)  # NumPy scalars and 0-d arrays too
    if not (duration is not None and math.isfinite(duration) and duration > 0):
        raise InputError(f"duration must be a finite number > 0 s, got {given_duration!r}")
    if not (dt is not None and math.isfinite(dt) and dt > 0):
        raise InputError(f"dt must be a finite number > 0 s, got {given_dt!r}")
    n = int(round(duration / dt))
    if n < 1 or abs(n * dt - duration) > 1e-9 * max(1.0, duration):
        raise InputError(f"duration {duration:g} s must be a whole multiple of dt {dt:g} s")
    if n > MAX_STEPS:
        raise InputError(f"duration {duration:g} s at dt {dt:g} s is {n:.3g} steps per rollout:"
                         f" at most {MAX_STEPS:,} (a larger dt or a shorter duration)", options=("duration", "dt"))
    return n
