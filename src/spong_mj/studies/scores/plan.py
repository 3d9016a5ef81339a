"""The plan of a score card: the leaderboard's criteria and levels as the cells of one batch (inputs, the criterion
and level each cell serves, the disturbances of each group) and the scores aggregated from the cells' results.
`spong_mj.studies.scores.scoring` runs a plan."""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping, Sequence

import numpy as np

from spong_mj.control import leaderboard
from spong_mj.control.disturbances import DisturbanceSpec, Pulses
from spong_mj.control.metrics import NONFINITE_TORQUE
from spong_mj.core.errors import InputError

CRITERIA = ("model", "velocity_noise", "torque_noise", "torque_response", "delay", "perturbations")
MODEL_PARAMETERS = ("Ir", "m1r1", "I1", "b1", "cf1", "m2r2", "m2", "I2", "b2", "cf2")
N_LEVELS, REPETITIONS, PROFILES = 21, 10, 50
PLANT_INPUTS = ("lc1", "I1", "m2", "lc2", "I2")
DISTURB_INPUTS = ("b1", "b2", "cf1", "cf2", "Ir", "velocity_noise", "torque_noise", "torque_response", "delay",
                  "pulses")
PERFORMANCE = -1  # the criterion index of the performance run
# runs of each criterion: levels (x repetitions, x parameters for the model)
CRITERION_RUNS = {"model": len(MODEL_PARAMETERS) * N_LEVELS, "velocity_noise": N_LEVELS * REPETITIONS,
                  "torque_noise": N_LEVELS * REPETITIONS, "torque_response": N_LEVELS, "delay": N_LEVELS,
                  "perturbations": PROFILES}


@dataclasses.dataclass(frozen=True)
class Plan:
    """The cells of one score card: per-cell inputs, and which criterion and level each serves."""

    settings: leaderboard.Settings
    inputs: dict[str, np.ndarray]
    criterion: np.ndarray  # index into `criteria`, PERFORMANCE for the performance run
    level: np.ndarray  # level index within the criterion (model: parameter * N_LEVELS + level)
    criteria: tuple[str, ...]
    levels: dict[str, np.ndarray]  # the level values shown (model: (10, 21))
    disturbance: DisturbanceSpec  # every criterion's disturbances (a batch of all cells)
    groups: tuple[tuple[DisturbanceSpec, np.ndarray], ...]  # the cells of each criterion's disturbances

    @property
    def n_cells(self) -> int:
        return len(self.criterion)


def check_criteria(criteria: Sequence[str] | None) -> tuple[str, ...]:
    criteria = tuple(CRITERIA if criteria is None else criteria)  # () : the performance run alone
    bad = [c for c in criteria if c not in CRITERIA]
    if bad or len(set(criteria)) != len(criteria):
        raise InputError(f"criteria {', '.join(bad) or list(criteria)!r}: allowed (each once) {', '.join(CRITERIA)}")
    return criteria


def model_levels(params: Mapping[str, float], st: leaderboard.Settings) -> dict[str, np.ndarray]:
    """The 10 x 21 values of the model criterion, as the leaderboard lists them (scaled for 'spong')."""
    fm, fl, ft, torque = st.factors
    rel = np.linspace(0.75, 1.25, N_LEVELS)
    m1, m2, lc1, lc2 = params["m1"], params["m2"], params["lc1"], params["lc2"]
    i1j, i2j = params["I1"] + m1 * lc1**2, params["I2"] + m2 * lc2**2
    return {"Ir": np.linspace(0.0, 1e-4, N_LEVELS) * fm * fl**2, "m1r1": rel * m1 * lc1, "I1": rel * i1j,
            "b1": np.linspace(-0.1, 0.1, N_LEVELS) * torque * ft, "cf1": np.linspace(-0.2, 0.2, N_LEVELS) * torque,
            "m2r2": rel * m2 * lc2, "m2": rel * m2, "I2": rel * i2j,
            "b2": np.linspace(-0.1, 0.1, N_LEVELS) * torque * ft, "cf2": np.linspace(-0.2, 0.2, N_LEVELS) * torque}


def model_cell(name: str, value: float, params: Mapping[str, float]) -> dict[str, float]:
    """The cell inputs (this package's centre-of-mass inertias) of one model level: the other
    joint-axis inertias and masses kept, as the leaderboard's plant keeps them."""
    m1, m2, lc1, lc2 = params["m1"], params["m2"], params["lc1"], params["lc2"]
    i1j, i2j = params["I1"] + m1 * lc1**2, params["I2"] + m2 * lc2**2
    cell = {"lc1": lc1, "I1": params["I1"], "m2": m2, "lc2": lc2, "I2": params["I2"]}
    if name == "m1r1":
        cell.update(lc1=value / m1, I1=i1j - value**2 / m1)
    elif name == "I1":
        cell.update(I1=value - m1 * lc1**2)
    elif name == "m2r2":
        cell.update(lc2=value / m2, I2=i2j - value**2 / m2)
    elif name == "m2":
        cell.update(m2=value, I2=i2j - value * lc2**2)
    elif name == "I2":
        cell.update(I2=value - m2 * lc2**2)
    else:  # Ir, b, cf: disturbance values
        cell[name] = value
    return cell


def plan(st: leaderboard.Settings, params: Mapping[str, float], criteria: Sequence[str] | None = None,
         seed: int = 0) -> Plan:
    """The cells of a score card: the performance run first, then each criterion's levels x repetitions."""
    criteria = check_criteria(criteria)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**32:
        raise InputError(f"seed must be a whole number in [0, 2^32), got {seed!r}")
    fm, fl, ft, torque = st.factors
    nominal = {"lc1": params["lc1"], "I1": params["I1"], "m2": params["m2"], "lc2": params["lc2"], "I2": params["I2"]}
    rows: list[tuple[int, int, dict]] = [(PERFORMANCE, 0, {})]
    levels: dict[str, np.ndarray] = {}
    for ci, name in enumerate(criteria):
        if name == "model":
            table = model_levels(params, st)
            levels[name] = np.stack([table[p] for p in MODEL_PARAMETERS])
            rows += [(ci, pi * N_LEVELS + li, model_cell(p, float(v), params))
                     for pi, p in enumerate(MODEL_PARAMETERS) for li, v in enumerate(table[p])]
        elif name in ("velocity_noise", "torque_noise"):
            top = 0.5 / ft if name == "velocity_noise" else 1.1 * torque
            levels[name] = np.linspace(0.0, top, N_LEVELS)
            rows += [(ci, li, {name: float(v)}) for li, v in enumerate(levels[name]) for _ in range(REPETITIONS)]
        elif name == "torque_response":
            levels[name] = np.linspace(0.1, 2.0, N_LEVELS)
            rows += [(ci, li, {name: float(v)}) for li, v in enumerate(levels[name])]
        elif name == "delay":
            steps = np.rint(np.linspace(0.0, 0.04, N_LEVELS) * ft / st.dt).astype(int)
            levels[name] = steps * st.dt  # whole steps (exact for the leaderboard's 2 ms; rounded when scaled)
            rows += [(ci, li, {"delay": int(s)}) for li, s in enumerate(steps)]
        else:  # perturbations
            levels[name] = np.arange(PROFILES, dtype=float)
            rows += [(ci, li, {"pulses": 1.0}) for li in range(PROFILES)]
    # each run's seed from its index in the plan of every criterion, so that a subset of the criteria (or
    # another order) draws what the whole card draws for them
    offset = dict(zip(CRITERIA, np.cumsum([1] + [CRITERION_RUNS[c] for c in CRITERIA])))
    first = {ci: next(i for i, r in enumerate(rows) if r[0] == ci) for ci in range(len(criteria))}
    full = np.array([0 if ci == PERFORMANCE else offset[criteria[ci]] + i - first[ci]
                     for i, (ci, _, _) in enumerate(rows)], dtype=np.uint64)
    defaults = {**nominal, **{k: (0 if k == "delay" else 1.0 if k == "torque_response" else 0.0) for k in DISTURB_INPUTS}}
    inputs = {k: np.array([r[2].get(k, v) for r in rows], dtype=int if k == "delay" else float)
              for k, v in defaults.items()}
    inputs["seed"] = ((seed * 1_000_003 + full) % 2**32).astype(np.uint32)
    pulses = Pulses(per_joint=3, gap=1.0 * ft, horizon=st.duration, width=(0.05 * ft, 0.1 * ft),
                    amplitude=(0.5 * torque, 5.0 * torque), joints=(1,))
    own = {"model": DisturbanceSpec(friction=True, motor=True), "velocity_noise": DisturbanceSpec(sensor_noise=True),
           "torque_noise": DisturbanceSpec(actuator=True), "torque_response": DisturbanceSpec(actuator=True),
           "delay": DisturbanceSpec(max_delay=int(inputs["delay"].max())),
           "perturbations": DisturbanceSpec(pulses=pulses)}
    criterion = np.array([r[0] for r in rows])
    specs = [own["model"] if "model" in criteria else DisturbanceSpec()] + [own[c] for c in criteria]
    groups: dict[DisturbanceSpec, list[int]] = {}
    for i, ci in enumerate(criterion):  # the performance run with the model's cells (or alone)
        groups.setdefault(specs[0 if ci == PERFORMANCE else ci + 1], []).append(i)
    union = DisturbanceSpec()
    for spec in groups:
        union = union.union(spec)
    return Plan(settings=st, inputs=inputs, criterion=criterion, level=np.array([r[1] for r in rows]),
                criteria=criteria, levels=levels, disturbance=union,
                groups=tuple((spec, np.asarray(idx)) for spec, idx in groups.items()))


def aggregate(p: Plan, results: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """Scores from the verdicts of a plan's cells; results[name]: (P, n_cells)."""
    costs = {k: results[k][:, 0] for k in leaderboard.COST_NAMES + ("height_success",)}
    out: dict[str, Any] = {"performance": leaderboard.performance_score(costs, p.settings.normalize),
                           "costs": costs, "criteria": {}}
    ok = np.asarray(results["final_success"], bool)
    fractions = []
    for ci, name in enumerate(p.criteria):
        mine = p.criterion == ci
        lv = p.level[mine]
        per_level = np.stack([ok[:, mine][:, lv == i].mean(1) for i in range(lv.max() + 1)], -1)
        frac = (per_level > 0.5).mean(-1)  # noisy criteria: a majority of the repetitions
        out["criteria"][name] = {"fraction": frac, "level_success": per_level}
        fractions.append(frac)
    out["robustness"] = np.mean(fractions, axis=0) if fractions else np.full(len(ok), np.nan)
    out["nonfinite_torque_runs"] = (np.asarray(results["status"]) == NONFINITE_TORQUE).sum(1)
    return out


def cell_run(p: Plan, i: int, params: Mapping[str, float]):
    """Cell i of a plan as one run's inputs: (plant parameter overrides, `Disturbances`), for
    `spong_mj.simulate(..., plant_set=..., disturbances=...)` (e.g. on MuJoCo C)."""
    from spong_mj.control.disturbances import Disturbances

    v = {k: a[i] for k, a in p.inputs.items()}
    plant = {k: float(v[k]) for k in PLANT_INPUTS if float(v[k]) != float(params[k])}
    pulses = p.disturbance.pulses if v["pulses"] else None
    return plant, Disturbances(damping=(float(v["b1"]), float(v["b2"])), coulomb=(float(v["cf1"]), float(v["cf2"])),
                               motor_inertia=float(v["Ir"]), velocity_noise=float(v["velocity_noise"]),
                               torque_noise=float(v["torque_noise"]), torque_response=float(v["torque_response"]),
                               delay=int(v["delay"]) * p.settings.dt, pulses=pulses, seed=int(v["seed"]))
