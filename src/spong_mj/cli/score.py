"""`python -m spong_mj.score`: leaderboard score cards (performance and robustness) of controller settings.

The RealAIGym acrobot leaderboard's scores (v2: double_pendulum simulation_v2 and
robustness_v2), computed for every setting at once: each card's 723 runs (1 performance
run; model parameters, velocity noise, torque noise, torque response, delay and
perturbations at the leaderboard's levels) are one batch.  Default settings: the paper's
Sigma1 gains and each law's documented defaults; --controller adds one of your own.
Profile 'spong' (default): the leaderboard's constants carried to Spong's plant by dynamic
similarity; 'leaderboard': as published (sized for its 0.2 m / 0.3 m, 6 N m arm).
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from spong_mj.cli import (
    Parser,
    add_batch_args,
    add_law_args,
    add_model_args,
    law_settings,
    load_model_from_args,
    run,
    use_compile_cache,
)
from spong_mj.cli.options import add_declared
from spong_mj.cli.parsing import defaults_of, parse_names
from spong_mj.core.errors import InputError


def main(argv: Sequence[str] | None = None) -> int:
    from spong_mj.control import leaderboard
    from spong_mj.studies.scores.scoring import CRITERIA, Scorer

    parser = Parser(prog="python -m spong_mj.score", description=__doc__.split("\n\n")[0].split(": ", 1)[1])
    # the scores' flags as Scorer declares its keywords (help, type, range, default)
    add_declared(parser, Scorer, only=("profile",), defaults=True)
    parser.add_argument("--controller", metavar="LAW", default=None,
                        help="score this law (built-in name or MODULE:NAME) with the gains given, instead of the"
                             " default settings")
    add_law_args(parser)
    parser.add_argument("--label", default=None,
                        help="with --controller: the card's label and file name (default: the law and its gains)")
    add_declared(parser, Scorer, only=("criteria", "torque_limit", "capture", "release", "seed"), defaults=True)
    parser.add_argument("--out", default="runs/scores",
                        help="folder for the JSON cards and figures (default runs/scores/; `make scores` writes the"
                             " committed scores/)")
    parser.add_argument("--force", action="store_true",
                        help="overwrite cards in --out that hold another configuration")
    parser.add_argument("--json", action="store_true", help="print the cards as JSON instead of the table")
    add_model_args(parser)
    add_batch_args(parser, engine=defaults_of(Scorer)["engine"])  # the analytic engine: the leaderboard's arithmetic
    args = parser.parse_args(argv)
    use_compile_cache(not args.no_compile_cache)
    from spong_mj.studies.scores.cards import (
        SCORE_KEYWORDS,
        card_paths,
        card_table,
        default_settings,
        nonfinite_note,
        plot_card,
        score_cards,
    )

    criteria = None if args.criteria is None else parse_names(args.criteria, "--criteria", CRITERIA, "criterion")
    if args.controller is not None:
        from spong_mj.control.laws import resolve_law
        from spong_mj.control.supervisor import ControllerConfig
        from spong_mj.engines.simulation import check_law_for
        from spong_mj.studies.scores.scoring import check_swing_up

        law = resolve_law(args.controller)
        check_swing_up(law)
        gains = law_settings(args, law)
        config = ControllerConfig(law, **gains)
        check_law_for(law, (args.engine,), reserved=SCORE_KEYWORDS, options=dict(config.options))  # before the work
        if args.label is not None and not any(ch.isalnum() for ch in args.label):
            raise InputError(f"--label {args.label!r}: a card's label must hold a letter or digit (it names the card's"
                             " file)")
        label = args.label or f"{law.name} ({', '.join(f'{k} {v:g}' for k, v in dict(config.values).items())})"
        settings = [(label, law, gains)]
    else:
        from spong_mj.cli import law_values

        if law_values(args):
            raise InputError("gains score the --controller's law: give --controller too")
        if args.label is not None:
            raise InputError("--label names the --controller's card: give --controller too")
        settings = default_settings()
    out = Path(args.out)
    import sys
    import time

    model = load_model_from_args(args)
    supervisor = {"capture": args.capture, "release": args.release}  # None: the profile's
    paths = card_paths(settings, out, force=args.force, profile=args.profile, criteria=criteria, engine=args.engine,
                       dtype=args.dtype, seed=args.seed, torque_limit=args.torque_limit, model=model, **supervisor)
    sys.stderr.write(f"scoring {len(settings)} setting(s), each 1 + the criteria's runs, on the {args.engine} engine"
                     " (one compiled batch per law and disturbance group: a minute or so on a CPU) ...\n")
    t0 = time.perf_counter()
    cards = score_cards(settings, profile=args.profile, criteria=criteria, engine=args.engine, dtype=args.dtype,
                        model=model, seed=args.seed, torque_limit=args.torque_limit, **supervisor)
    written = []
    for card, (path, _) in zip(cards, paths):
        written += [card.write_json(path), plot_card(card, path.with_name(path.stem + ".png"))]
    if args.json:
        import json

        print(json.dumps([c.as_dict() for c in cards], indent=1))
    else:
        st = cards[0].settings
        print(f"{leaderboard.VERSION}; profile {args.profile}: dt {st['dt']:g} s, {st['duration']:g} s,"
              f" |tau| <= {st['torque_limit']:g} N m, {args.engine} engine, seed {args.seed};"
              f" supervisor {cards[0].run['supervisor']['describe']}"
              + (f"; the law's LQR: Q = diag({', '.join(f'{q:g}' for q in lqr['Q_diagonal'])}), R = {lqr['R']:g}"
                 if (lqr := cards[0].run.get("lqr")) else ""))
        print(card_table(cards))
        for note in filter(None, map(nonfinite_note, cards)):
            print(note)
        print(f"wall {time.perf_counter() - t0:.1f} s for {len(cards)} setting(s), {cards[0].run['rollouts']} runs each")
        print(f"wrote {len(written)} files under {out}/")
    return 0


# --- sweep --score: score maps (spong_mj.cli.sweep parses their options) ---------------------------

SCORE_KEYS = ("score", "profile", "criteria", "seed")
# what the leaderboard fixes: refused with --score
NOT_WITH_SCORE = ("duration", "dt", "x0", "feedback", "window", "tol", "hold_tol", "vary", "obs_noise", "delay",
                  "noise_samples", "plant_set", "rho")


def run_score_map(args, given: dict, config, out: Path, verify_n: int, *, progress: bool, force: bool) -> int:
    """`sweep --score`: the leaderboard score of every gain cell, its heatmap and best cell (analytic engine
    unless --engine)."""


    from spong_mj.cli import progress_bar
    from spong_mj.core.files import check_writable
    from spong_mj.maps.files import save_map
    from spong_mj.studies.scores.maps import plot_score_map, score_map, score_map_summary

    if not args.score:
        given_keys = [k for k in SCORE_KEYS if getattr(args, k) is not None]
        raise InputError(f"--{given_keys[0]} goes with --score performance|robustness")
    clash = [k for k in NOT_WITH_SCORE if k in given] + (["verify"] if verify_n else [])
    if clash:
        raise InputError(f"--{clash[0].replace('_', '-')} does not apply to a score map: the leaderboard fixes dt,"
                         " duration, start state, zoh feedback and its success rule")
    if args.criteria is not None and args.score != "robustness":
        raise InputError("--criteria goes with --score robustness")
    if args.distributed or args.coordinator:
        raise InputError("score maps run in one process (on all its devices); drop the distributed options")
    out = check_writable(out, (".npz", ".nc"))
    if out.exists() and not force:
        raise InputError(f"--out {out} exists: choose another --out, or give --force to overwrite it")
    use_compile_cache(not args.no_compile_cache)
    from spong_mj.studies.scores.scoring import CRITERIA

    criteria = None if args.criteria is None else list(parse_names(args.criteria, "--criteria", CRITERIA, "criterion"))
    bar, close = progress_bar(f"{config.law.name} {args.score} map", progress, unit="setting")
    try:
        ds = score_map(config, score=args.score, profile=args.profile or "spong", criteria=criteria,
                       engine=given.get("engine"), seed=args.seed or 0, torque_limit=given.get("torque_limit"),
                       checkpoint=Path(str(out) + ".partial"), progress=lambda d, n: bar(d, n), log=print)
    finally:
        close()
    save_map(ds, out)
    png = plot_score_map(ds, out.with_suffix(".png"))
    print(score_map_summary(ds))
    print(f"wrote {out} and {png}")
    return 0



if __name__ == "__main__":
    raise SystemExit(run("spong_mj.score", main))
