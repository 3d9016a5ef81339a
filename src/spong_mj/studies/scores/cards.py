"""Score cards: the leaderboard scores of controller settings, as JSON, a table and a figure.

`score(controller, kp=..., ...)` -> ScoreCard of one setting; `score_cards(settings)` runs
several (each law's settings in one batch, `spong_mj.studies.scores.scoring.score_population`).  The command line
is `python -m spong_mj.score` (spong_mj.cli.score).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from spong_mj.control import leaderboard
from spong_mj.control.declarations import LQRWeights
from spong_mj.core.errors import InputError
from spong_mj.engines.simulation import check_law_for
from spong_mj.studies.scores.scoring import (
    CRITERIA,
    MODEL_PARAMETERS,
    PopulationScores,
    card_supervisor,
    score_population,
    supervisor_record,
)

LEVEL_LABELS = {"velocity_noise": "velocity noise σ [rad/s]", "torque_noise": "torque noise σ [N m]",
                "torque_response": "torque response factor k [-]", "delay": "measurement delay [s]",
                "perturbations": "pulse profile [index]"}


@dataclasses.dataclass(frozen=True)
class ScoreCard:
    """One setting's scores.  costs: the performance run's five costs; terms: tanh(pi c / n) of each;
    criteria: name -> share of levels passed; level_success: name -> success share per level;
    run: engine, dtype, seed, runs, and batch_wall_s (the batch of all its law's settings)."""

    label: str
    law: str
    gains: dict[str, float]
    performance: float
    swung_up: bool
    costs: dict[str, float]
    terms: dict[str, float]
    robustness: float
    criteria: dict[str, float]
    level_success: dict[str, list]
    levels: dict[str, list]
    settings: dict[str, Any]
    run: dict[str, Any]

    def as_dict(self) -> dict[str, Any]:
        return {"version": leaderboard.VERSION, **dataclasses.asdict(self)}

    @classmethod
    def from_dict(cls, data: dict) -> "ScoreCard":
        """A card read back from its JSON (`as_dict`)."""
        return cls(**{f.name: data[f.name] for f in dataclasses.fields(cls)})

    def write_json(self, path: str | Path) -> Path:
        from spong_mj.core.files import atomic_path, check_writable

        path = check_writable(path, (".json",))
        with atomic_path(path) as tmp:
            tmp.write_text(json.dumps(self.as_dict(), indent=1))
        return path


def cards_from(scores: "PopulationScores", labels: Sequence[str]) -> list[ScoreCard]:
    """One ScoreCard per setting of a `score_population` result."""
    st, p, config = scores.settings, scores.plan, scores.config
    settings = {"profile": st.profile, "dt": st.dt, "duration": st.duration, "torque_limit": scores.torque_limit,
                "x0": list(st.x0), "normalize": st.normalize, "similarity_factors": dict(zip(
                    ("mass", "length", "time", "torque"), st.factors)), "criteria": list(p.criteria)}
    run = {"engine": scores.engine, "dtype": scores.dtype, "seed": scores.seed, "feedback": "zoh",
           "integrator": "RK4", "rollouts": p.n_cells, "batch_wall_s": scores.timing["wall_s"],
           "supervisor": supervisor_record(config.capture)}
    if lqr := own_lqr(config.law):  # said only where a law carries its own (the committed cards stay as they are)
        run["lqr"] = lqr
    levels = {k: np.asarray(v).tolist() for k, v in p.levels.items()}
    cards = []
    for i, label in enumerate(labels):
        costs = {k: float(scores.costs[k][i]) for k in leaderboard.COST_NAMES}
        gains = dict(config.values)
        gains.update({k: float(v[i]) for k, v in scores.gains.items()})
        cards.append(ScoreCard(
            label=label, law=config.law.name, gains=gains, performance=float(scores.performance[i]),
            swung_up=bool(scores.costs["height_success"][i]), costs=costs,
            terms={k: float(np.tanh(np.pi * costs[k] / st.normalize[k])) for k in leaderboard.COST_NAMES},
            robustness=float(scores.robustness[i]),
            criteria={k: float(v["fraction"][i]) for k, v in scores.criteria.items()},
            level_success={k: np.asarray(v["level_success"][i]).tolist() for k, v in scores.criteria.items()},
            levels=levels, settings=settings, run=run))
        bad = int(scores.nonfinite_torque_runs[i])
        if bad:  # said only where it happened (the committed cards stay as they are)
            cards[-1] = dataclasses.replace(cards[-1], run={**run, "nonfinite_torque_runs": bad})
    return cards


def own_lqr(law) -> dict | None:
    """A card's record of the weights of the LQR a law carries (Q's diagonal and R); None for the package's
    default weights (so the cards and digests of the package's LQR stay as they were)."""
    w = law.lqr
    return None if w == LQRWeights() else {"Q_diagonal": list(w.q), "R": w.r}


def nonfinite_note(card: "ScoreCard") -> str:
    """A line saying how many of a card's runs stopped on a NaN or infinite torque ('' where none did)."""
    bad = card.run.get("nonfinite_torque_runs", 0)
    return (f"{card.label}: {bad} of {card.run['rollouts']} runs stopped on a NON-FINITE TORQUE (NaN or inf) of"
            " the law; they count as failures") if bad else ""


def check_settings(settings) -> list[tuple[str, Any, dict]]:
    """Refuse settings that are not a non-empty list of (label, law, gains) triples (label: text, gains: a
    mapping NAME -> value)."""
    if isinstance(settings, (str, bytes)) or not isinstance(settings, Sequence):
        raise InputError(f"settings must be a list of (label, law, gains) triples, got {settings!r:.60}")
    settings = list(settings)
    if not settings:
        raise InputError("settings is empty: give at least one (label, law, gains) triple, or None for the defaults")
    for item in settings:
        if not (isinstance(item, (tuple, list)) and len(item) == 3 and isinstance(item[0], str) and item[0]
                and isinstance(item[2], Mapping)):
            raise InputError(f"settings: {item!r:.60} is not a (label, law, gains) triple (label a non-empty text,"
                             " gains a mapping NAME -> value)")
    return [tuple(item) for item in settings]


def check_card_criteria(criteria) -> None:
    """A card's robustness is the mean over its criteria: refuse an empty list (None: all of them)."""
    if criteria is not None and hasattr(criteria, "__len__") and len(criteria) == 0:
        raise InputError(f"criteria is empty: a card's robustness needs at least one of {', '.join(CRITERIA)}"
                         " (None: all)", options=("criteria",))


def default_settings() -> list[tuple[str, str, dict]]:
    """(label, law, gains): the paper's Sigma1 gains and each law's documented defaults."""
    from spong_mj.studies.robustness import candidates

    return candidates(None)


def score_cards(settings: Sequence[tuple[str, str, dict]] | None = None, **options) -> list[ScoreCard]:
    """Score cards of (label, law, gains) settings (default: `default_settings()`), in their order;
    options: those of `spong_mj.studies.scores.scoring.score_population` (profile, criteria, engine, model, seed, dtype, torque_limit)."""
    from spong_mj.control.supervisor import ControllerConfig

    settings = default_settings() if settings is None else check_settings(settings)
    check_card_criteria(options.get("criteria"))
    cards: dict[int, ScoreCard] = {}
    for law in dict.fromkeys(s[1] for s in settings):  # one batch per law
        mine = [i for i, s in enumerate(settings) if s[1] == law]
        names = sorted({k for i in mine for k in settings[i][2]})
        base = ControllerConfig(law)
        defaults = dict(base.values)
        gains = {k: [settings[i][2].get(k, defaults[k]) for i in mine]
                 for k in names}
        scores = score_population(base, gains or None, **options)
        for i, card in zip(mine, cards_from(scores, [settings[i][0] for i in mine] if gains else
                                            [settings[mine[0]][0]])):
            cards[i] = card
        if not gains:  # the same setting listed more than once
            for i in mine[1:]:
                cards[i] = dataclasses.replace(cards[mine[0]], label=settings[i][0])
    return [_with_digest(cards[i], settings[i][1], settings[i][2], options) for i in range(len(settings))]


DIGEST_OPTIONS = ("profile", "criteria", "engine", "dtype", "seed", "torque_limit", "model", "capture", "release")


def _with_digest(card: ScoreCard, law: Any, gains: dict, options: dict) -> ScoreCard:
    """The card with its configuration's `card_digest` in run['config_sha256']."""
    digest = card_digest(law, gains, **{k: options[k] for k in DIGEST_OPTIONS if k in options})
    return dataclasses.replace(card, run={**card.run, "config_sha256": digest})


SCORE_KEYWORDS = ("label", "profile", "criteria", "engine", "model", "seed", "dtype", "torque_limit", "capture",
                  "release", "chunk_cells", "progress")  # score()'s own keywords: no gain may be named so


def score(controller: Any = "pfl1", *, label: str | None = None, profile: str = "spong", **options) -> ScoreCard:
    """The score card of one setting: controller (a law name, 'module:NAME', a Law or a ControllerConfig)
    with its gains as keywords (defaults: the law's documented values); profile 'spong' or 'leaderboard';
    other options: `spong_mj.studies.scores.scoring.score_population`'s (criteria, engine, model, seed, dtype, torque_limit,
    capture, release: the supervisor, the profile's by default)."""
    from spong_mj.control.supervisor import Capture, ControllerConfig

    keys = set(SCORE_KEYWORDS) - {"label", "profile"}
    run_options = {k: options.pop(k) for k in list(options) if k in keys}
    check_card_criteria(run_options.get("criteria"))
    config = controller if isinstance(controller, ControllerConfig) else ControllerConfig(controller, **options)
    check_law_for(config.law, (run_options.get("engine", "analytic"),), reserved=SCORE_KEYWORDS,
                  options=dict(config.options))
    if isinstance(controller, ControllerConfig) and options:
        raise InputError(f"score: give a ControllerConfig or gains, not both ({', '.join(options)})")
    name = config.law.name
    scores = score_population(config, None, profile=profile, **run_options)
    values = dict(config.values)
    card = cards_from(scores, [label or f"{name} ({', '.join(f'{k} {v:g}' for k, v in values.items())})"])[0]
    own = {} if config.capture == Capture() else {"capture": config.capture}  # a config's own supervisor
    return _with_digest(card, config.law, values, {"profile": profile, **own, **run_options})


def card_digest(law: Any, gains: dict, *, profile: str = "spong", criteria: Sequence[str] | None = None,
                engine: str = "analytic", dtype: str = "float32", seed: int = 0, torque_limit: float | None = None,
                model=None, capture=None, release: float | None = None) -> str:
    """What decides a card's numbers, hashed: the law and all its gains, the profile, the criteria, the seed,
    the torque limit given (None: the profile's), the engine, the dtype, the model's physics and the
    supervisor (`card_supervisor`; where it is the package's default, latched at 30, the digest is the one of
    the cards written before cards recorded it).  A card file that records another digest holds another
    result."""
    import hashlib

    from spong_mj.control.supervisor import Capture, ControllerConfig
    from spong_mj.model.mjcf import AcrobotModel, load_model
    from spong_mj.studies.scores.scoring import check_criteria

    config = ControllerConfig(law, **gains)
    model = model if isinstance(model, AcrobotModel) else load_model(model)
    key = {"law": config.law.name, "gains": {k: float(v) if not isinstance(v, str) else v
                                             for k, v in dict(config.values).items()},
           "profile": profile, "criteria": list(check_criteria(criteria)), "engine": engine, "dtype": dtype,
           "seed": int(seed), "torque_limit": None if torque_limit is None else float(torque_limit),
           "physics_sha256": model.physics_sha256}
    supervisor = card_supervisor(profile, config.capture, capture, release, switch=config.switch)
    if supervisor != Capture():
        key["supervisor"] = supervisor_record(supervisor)
    if lqr := own_lqr(config.law):
        key["lqr"] = lqr
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()


def card_stem(profile: str, label: str) -> str:
    """A card's file name without its extension: the profile and the label, every digit kept."""
    keep = "".join(ch if ch.isalnum() or ch in ".-" else "_" for ch in f"{profile}_{label}")
    return "_".join(part for part in keep.split("_") if part)


def card_paths(settings: Sequence[tuple[str, Any, dict]], folder: str | Path, *, force: bool = False,
               **options) -> list[tuple[Path, str]]:
    """(path of the JSON, digest) of each setting's card in `folder`, checked before any work: two settings
    never share a file, and an existing card of another configuration (another digest, or none: written
    before cards recorded it) is kept unless force.  options: `card_digest`'s."""
    from spong_mj.core.files import check_writable

    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"out {folder} exists and is not a folder", options=("out",))
    check_writable(folder / "card.json", (".json",))  # an unwritable folder refused before the work
    out: list[tuple[Path, str]] = []
    for label, law, gains in settings:
        path = folder / f"{card_stem(options.get('profile', 'spong'), label)}.json"
        if any(path == p for p, _ in out):
            raise InputError(f"two settings would write {path}: give them different labels")
        digest = card_digest(law, gains, **options)
        if path.exists() and not force:
            try:
                old = json.loads(path.read_text()).get("run", {}).get("config_sha256")
            except (OSError, ValueError, AttributeError):
                old = None
            if old != digest:
                raise InputError(f"{path} holds a score card of another configuration: choose another out,"
                                 " or give force=True to overwrite it", options=("out", "force"))
        out.append((path, digest))
    return out


def card_table(cards: Sequence[ScoreCard]) -> str:
    from spong_mj.core.text import table

    crit = [c for c in CRITERIA if c in cards[0].criteria] if cards else []
    rows = [[c.label, round(c.performance, 3), round(c.robustness, 3),
             *[round(100 * c.criteria[k], 1) for k in crit]] for c in cards]
    return table(["setting", "performance", "robustness", *[f"{k} [%]" for k in crit]], rows)


def plot_card(card: ScoreCard, path: str | Path) -> Path:
    """One panel per criterion, each with a legend: the success share against the level (the model: one
    row per parameter, green where the run succeeds)."""
    from matplotlib import ticker
    from matplotlib.patches import Patch

    from spong_mj.core.files import check_writable
    from spong_mj.viz.plots import Figure, colormap, pretty, save

    path = check_writable(path, (".png",))
    names = list(card.criteria)
    cols = min(3, max(1, len(names)))
    rows = -(-len(names) // cols)
    fig = Figure(figsize=(4.6 * cols, 3.9 * rows + 0.4), layout="constrained")
    for i, name in enumerate(names):
        ax = fig.add_subplot(rows, cols, i + 1)
        success = np.asarray(card.level_success[name], float)
        if name == "model":
            cmap = colormap("RdYlGn")
            ax.imshow(success.reshape(len(MODEL_PARAMETERS), -1), aspect="auto", cmap=cmap, vmin=0, vmax=1,
                      extent=(0.75 - 0.0125, 1.25 + 0.0125, len(MODEL_PARAMETERS) - 0.5, -0.5))
            ax.set_yticks(range(len(MODEL_PARAMETERS)), MODEL_PARAMETERS)
            ax.set_xlabel("level [× nominal] (Ir, b, cf: across their ranges)")
            ax.set_ylabel("parameter changed")
            ax.legend(handles=[Patch(fc=cmap(1.0), label="succeeds"), Patch(fc=cmap(0.0), label="fails")],
                      loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, fontsize=7, frameon=False)
        else:
            x = np.asarray(card.levels[name], float)
            ax.plot(x, success, "o" if name == "perturbations" else "o-", ms=3, label="success share of the level")
            ax.axhline(0.5, color="grey", lw=0.8, ls=":", label="a level passes above this")
            ax.set_ylim(-0.05, 1.3)
            ax.set_yticks(np.linspace(0, 1, 6))
            ax.set_ylabel("success share [-]")
            ax.set_xlabel(LEVEL_LABELS[name])
            ax.xaxis.set_major_locator(ticker.MaxNLocator(5))
            ax.legend(loc="upper center", ncol=2, fontsize=7, frameon=False)
        ax.set_title(f"{name.replace('_', ' ')}: {100 * card.criteria[name]:.0f} % of the levels pass", fontsize=10)
    fig.suptitle(pretty(f"{card.label}: performance {card.performance:.3f}, robustness {card.robustness:.3f}"
                        f" ({card.settings['profile']} profile, {leaderboard.VERSION.split(' (')[0]})"), fontsize=10)
    return save(fig, path)
