"""spong_mj: Spong's Acrobot swing-up study (IEEE Control Systems, 1995) on MuJoCo and MJX.

The public API (imported on first use, so `import spong_mj` is cheap and changes no global state):

- the model: `load_model(path=None, overrides={"I1": 0.09})` -> AcrobotModel (parameters read back
  from the compiled MJCF, `.params`: AcrobotParams in SI units); `PAPER_TABLE1`, `PARAM_DOCS`;
- laws (`spong_mj.laws`): `Law`, `Gain`, `Option`, `Nominal`, the built-ins `PFL1` (Sigma1,
  eqs. 7-13), `PFL2` (Sigma2, eqs. 29-35), `ENERGY` (energy shaping), `LQR` (eqs. 24-28) and the
  torque building blocks `pfl1_torque`, `collocated_torque`, `energy_torque`, `lqr_torque`,
  `q2_reference`, `lyapunov_value`; `namespace` (NumPy / jax.numpy / Vec dispatch for a law's code);
- one closed loop: `simulate(controller, kp=..., duration=..., engine="mujoco"|"mjx"|"analytic")`
  -> `Trajectory` (t [s], x = (q1, q2, dq1, dq2) [rad, rad/s], tau [N m], mode, energy [J], verdict);
- gain maps: `gain_map(controller, kp=[...], kd=[...], ...)` -> xarray.Dataset; `sweep_config`,
  `SweepConfig`, `config_from_meta`, `open_map`, `save_map`, `summary`, `verify`, `compare`, `plot_map`;
- studies: `basin_of_attraction` (the LQR's basin), `rank_robustness`, `validation_report`;
- leaderboard scores: `score(controller, kp=..., profile="spong")` -> ScoreCard; `score_cards`,
  `score_population` (a population's scores in one batch); disturbances: `Disturbances`, `Pulses`
  (simulate(..., disturbances=...));
- gain tuning: `tune(controller, objective="capture_rate", torque_limit=..., max_evaluations=...)`
  -> TuneResult (CMA-ES, a population per batch, IPOP restarts, resumable `out=` folder);
  `tune_config`, `TuneConfig`, `random_search` (the baseline at equal evaluations);
- videos: `render(trajectories, out=None)` -> frames or files; `use_offscreen_gl()`;
- settings: `ControllerConfig`, `Capture`, `SuccessRule`; errors: `InputError`.
"""

from __future__ import annotations

import importlib
import time

__version__ = "0.1.0"
LOADED_AT = time.time()  # a source file changed after this is not the code that runs (spong_mj.programs)

_EXPORTS: dict[str, tuple[str, str]] = {
    **{name: ("spong_mj.model", name) for name in ("load_model", "AcrobotModel")},
    **{name: ("spong_mj.params", name) for name in ("AcrobotParams", "PAPER_TABLE1", "PARAM_DOCS")},
    **{name: ("spong_mj.laws", name) for name in (
        "Law", "Gain", "Option", "Nominal", "PFL1", "PFL2", "ENERGY", "LQR", "BUILTIN_LAWS", "resolve_law",
        "pfl1_torque", "collocated_torque", "energy_torque", "lqr_torque", "q2_reference", "lyapunov_value")},
    "namespace": ("spong_mj.xp", "namespace"),
    **{name: ("spong_mj.controllers", name) for name in ("ControllerConfig", "Capture")},
    "SuccessRule": ("spong_mj.metrics", "SuccessRule"),
    "simulate": ("spong_mj.simulation", "simulate"),
    "Trajectory": ("spong_mj.rollout", "Trajectory"),
    "gain_map": ("spong_mj.gainmap", "gain_map"),
    **{name: ("spong_mj.mapconfig", name) for name in ("sweep_config", "SweepConfig", "config_from_meta")},
    **{name: ("spong_mj.results", name) for name in ("open_map", "save_map")},
    **{name: ("spong_mj.analysis", name) for name in ("summary", "verify", "compare")},
    "plot_map": ("spong_mj.plots", "plot_map"),
    "basin_of_attraction": ("spong_mj.basin", "compute_basin"),
    "rank_robustness": ("spong_mj.robustness", "rank"),
    **{name: ("spong_mj.scorecard", name) for name in ("score", "score_cards", "ScoreCard")},
    "score_population": ("spong_mj.scoring", "evaluate"),
    **{name: ("spong_mj.disturb", name) for name in ("Disturbances", "Pulses")},
    **{name: ("spong_mj.tuning", name) for name in ("tune", "TuneResult", "random_search")},
    **{name: ("spong_mj.tuneconfig", name) for name in ("tune_config", "TuneConfig")},
    "validation_report": ("spong_mj.validate", "report"),
    **{name: ("spong_mj.video", name) for name in ("render", "use_offscreen_gl")},
    "InputError": ("spong_mj.errors", "InputError"),
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    """The public names on first use; other attributes: the package's modules (spong_mj.gainmap, ...)."""
    if name not in _EXPORTS:
        try:
            return importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise
            raise AttributeError(f"module 'spong_mj' has no attribute {name!r}") from None
    module, attr = _EXPORTS[name]
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
