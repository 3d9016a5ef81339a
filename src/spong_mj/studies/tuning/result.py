"""What a tuning run returns (`TuneResult`), its JSON form and the precision it runs at."""

from __future__ import annotations

import contextlib
import dataclasses
import math

import numpy as np

from spong_mj.studies.tuning.config import TuneConfig


@dataclasses.dataclass(frozen=True, kw_only=True)
class TuneResult:
    """A tuning (or random search) run: the best gains (tuned and fixed) and their figures, the history.

    value: the objective's value of the best candidate (capture_rate a share, time [s], scores in
    [0, 1]); feasible: it meets min_capture_rate.  history: one record per generation (batch):
    restart, population size, evaluations so far, the candidates' gains, values and losses, best /
    median of the generation and best so far.  runs: CMA-ES runs (the first and its restarts).  stop:
    why the run ended ('budget', 'restarts', 'generations').  wall_s: time in generations (compile
    included), summed over the sessions of a resumed run.  verification: `verify_winner`'s dict.
    files: what was written (name -> path).  nonfinite_torque_evaluations: evaluated settings with a run
    stopped on a NaN or infinite torque of the law (in the JSON only where > 0).
    """

    method: str
    config: TuneConfig
    gains: dict[str, float]
    value: float
    feasible: bool
    capture_rate: float
    mean_time: float
    peak_torque: float
    evaluations: int
    generations: int
    runs: int
    stop: str
    wall_s: float
    history: list[dict]
    verification: dict | None = None
    files: dict[str, str] = dataclasses.field(default_factory=dict)
    nonfinite_torque_evaluations: int = 0

    def as_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in ("config", "history")}
        if not self.nonfinite_torque_evaluations:  # said only where it happened (committed results unchanged)
            del d["nonfinite_torque_evaluations"]
        return plain({**d, "config": self.config.as_dict(), "objective": self.config.objective})


def plain(obj):
    """JSON-ready: NumPy to Python, NaN and inf to None."""
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [plain(v) for v in obj]
    if isinstance(obj, (np.generic, float)):
        v = obj.item() if isinstance(obj, np.generic) else obj
        return None if isinstance(v, float) and not math.isfinite(v) else v
    return obj


@contextlib.contextmanager
def precision(dtype: str):
    """float64 under jax.enable_x64 (the global flag unchanged) and matrix products at full precision,
    as `gain_map` runs (MJX in float32 on GPUs: no TF32)."""
    import jax

    with jax.enable_x64(True) if dtype == "float64" else contextlib.nullcontext(), \
            jax.default_matmul_precision("highest"):
        yield
