"""spong_mj: Spong's Acrobot swing-up study (IEEE Control Systems, 1995) on MuJoCo and MJX.

The public API (imported on first use, so `import spong_mj` is cheap and changes no global state):

- the model: `load_model(path=None, overrides={"I1": 0.09})` -> AcrobotModel (parameters read back
  from the compiled MJCF, `.params`: AcrobotParams in SI units); `PAPER_TABLE1`, `PARAM_DOCS`;
- laws (`spong_mj.control.laws`, their declarations in `spong_mj.control.declarations`): `Law`, `Gain`,
  `Option`, `LQRWeights`, `Nominal`, the built-ins `PFL1` (Sigma1,
  eqs. 7-13), `PFL2` (Sigma2, eqs. 29-35), `ENERGY` (energy shaping), `LQR` (eqs. 24-28) and the
  torque building blocks `pfl1_torque`, `collocated_torque`, `energy_torque`, `lqr_torque`,
  `q2_reference`, `lyapunov_value`; `namespace` (NumPy / jax.numpy / Vec / traced-number dispatch for a
  law's code, the names of `spong_mj.core.namespace.SUPPORTED` on each);
- one closed loop: `simulate(controller, kp=..., duration=..., engine="mujoco"|"mjx"|"analytic")`
  -> `Trajectory` (t [s], x = (q1, q2, dq1, dq2) [rad, rad/s], tau [N m], mode, energy [J], verdict);
- gain maps: `gain_map(controller, kp=[...], kd=[...], ...)` -> xarray.Dataset; `sweep_config`,
  `SweepConfig`, `config_from_meta`, `open_map`, `save_map(ds, path)`, `summary`, `verify_map` (->
  VerifyReport), `compare_maps`, `plot_map(ds, path)` (`verify`, `compare`: deprecated names);
- studies: `basin_of_attraction` (the LQR's basin), `rank_robustness`, `validation_report` (keywords: the
  long options of the basin, robustness and validate commands with `_` for `-`);
- leaderboard scores: `score(controller, kp=..., profile="spong")` -> ScoreCard; `score_cards`,
  `score_population` (a population's scores in one batch: `PopulationScores`), `score_trajectory_csv` (a run
  stored as the leaderboard publishes them -> `TrajectoryScore`); disturbances: `Disturbances`, `Pulses`
  (simulate(..., disturbances=...));
- gain tuning: `tune(controller, objective="capture_rate", torque_limit=..., max_evaluations=...)`
  -> TuneResult (CMA-ES, a population per batch, IPOP restarts, resumable `out=` folder);
  `tune_config`, `TuneConfig`, `random_search` (the baseline at equal evaluations);
- the map explorer: `explore(maps)` -> a running `Explorer` (its `url`; a notebook shows the page inline),
  `explore_static(maps, out)` -> one HTML file that opens with no server;
- videos: `render(trajectories, out=None)` -> frames or files; `use_offscreen_gl()`; the paper's figures:
  `paper_figures(out=..., only=...)` -> the PNGs written;
- settings: `ControllerConfig`, `Capture`, `SuccessRule`; errors: `InputError`; `use_compile_cache()`
  (JAX's persistent compilation cache, as the commands and `gain_map` turn it on).
"""

from __future__ import annotations

import importlib
import sys
import types

from spong_mj import core as _core  # noqa: F401  (sets core.LOADED_AT: when the package was loaded)

__version__ = "0.1.0"

_EXPORTS: dict[str, tuple[str, str]] = {
    **{name: ("spong_mj.model.mjcf", name) for name in ("load_model", "AcrobotModel")},
    **{name: ("spong_mj.model.params", name) for name in ("AcrobotParams", "PAPER_TABLE1", "PARAM_DOCS")},
    **{name: ("spong_mj.control.declarations", name) for name in ("Gain", "Option", "LQRWeights")},
    **{name: ("spong_mj.control.laws", name) for name in (
        "Law", "Nominal", "PFL1", "PFL2", "ENERGY", "LQR", "DFKI_PFL", "DFKI_ENERGY", "BUILTIN_LAWS", "resolve_law",
        "pfl1_torque", "collocated_torque", "energy_torque", "lqr_torque", "q2_reference", "lyapunov_value")},
    "namespace": ("spong_mj.core.namespace", "namespace"),
    **{name: ("spong_mj.control.supervisor", name) for name in ("ControllerConfig", "Capture")},
    "SuccessRule": ("spong_mj.control.metrics", "SuccessRule"),
    "simulate": ("spong_mj.engines.simulation", "simulate"),
    "Trajectory": ("spong_mj.engines.trajectory", "Trajectory"),
    "gain_map": ("spong_mj.maps.gain_map", "gain_map"),
    **{name: ("spong_mj.maps.config", name) for name in ("sweep_config", "SweepConfig", "config_from_meta")},
    **{name: ("spong_mj.maps.files", name) for name in ("open_map", "save_map")},
    **{name: ("spong_mj.maps.analysis", name) for name in (
        "summary", "verify_map", "compare_maps", "VerifyReport", "verify", "compare")},
    "plot_map": ("spong_mj.viz.plots", "plot_map"),
    "basin_of_attraction": ("spong_mj.studies.basin_study", "basin_of_attraction"),
    **{name: ("spong_mj.studies.robustness", name) for name in ("rank_robustness", "RankedCandidate")},
    **{name: ("spong_mj.studies.scores.cards", name) for name in ("score", "score_cards", "ScoreCard")},
    **{name: ("spong_mj.studies.scores.scoring", name) for name in ("score_population", "PopulationScores")},
    **{name: ("spong_mj.studies.scores.published", name) for name in ("score_trajectory_csv", "TrajectoryScore")},
    **{name: ("spong_mj.control.disturbances", name) for name in ("Disturbances", "Pulses")},
    **{name: ("spong_mj.studies.tuning.search", name) for name in ("tune", "random_search")},
    "TuneResult": ("spong_mj.studies.tuning.result", "TuneResult"),
    **{name: ("spong_mj.studies.tuning.config", name) for name in ("tune_config", "TuneConfig")},
    **{name: ("spong_mj.studies.validation", name) for name in ("validation_report", "ValidationReport")},
    **{name: ("spong_mj.viz.video", name) for name in ("render", "use_offscreen_gl")},
    "paper_figures": ("spong_mj.viz.paper_figures", "paper_figures"),
    **{name: ("spong_mj.explorer.server", name) for name in ("explore", "Explorer")},
    "explore_static": ("spong_mj.explorer.static", "explore_static"),
    "InputError": ("spong_mj.core.errors", "InputError"),
    "use_compile_cache": ("spong_mj.core.caches", "use_compile_cache"),
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    """The public names of `__all__`, each imported on first use from the module that defines it."""
    if name not in _EXPORTS:
        raise AttributeError(f"module 'spong_mj' has no attribute {name!r}")
    module, attr = _EXPORTS[name]
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


class _Package(types.ModuleType):
    """The package's module: a command shim imported as a submodule (`import spong_mj.simulate`) is not
    bound over the public function of its name, so `spong_mj.simulate` stays the function."""

    def __setattr__(self, name: str, value) -> None:
        if name in _EXPORTS and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
