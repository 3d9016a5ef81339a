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

from spong_mj.cli import Parser, add_batch_args, add_law_args, add_model_args, load_model_from_args, positive_float
from spong_mj.cli import law_settings, run, use_compile_cache
from spong_mj.errors import InputError


def main(argv: Sequence[str] | None = None) -> int:
    from spong_mj import leaderboard
    from spong_mj.scoring import CRITERIA

    parser = Parser(prog="python -m spong_mj.score", description=__doc__.split("\n\n")[0].split(": ", 1)[1])
    parser.add_argument("--profile", choices=leaderboard.PROFILES, default="spong",
                        help="'spong': constants scaled to Spong's plant (default); 'leaderboard': as published")
    parser.add_argument("--controller", metavar="LAW", default=None,
                        help="score this law (built-in name or MODULE:NAME) with the gains given, instead of the"
                             " default settings")
    add_law_args(parser)
    parser.add_argument("--criteria", default=",".join(CRITERIA),
                        help=f"robustness criteria, comma-separated (default all: {','.join(CRITERIA)})")
    parser.add_argument("--torque-limit", type=positive_float, default=None,
                        help="|tau| limit [N m] (default: the profile's, 6 N m scaled: 62.6 N m on Spong's arm)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the noise and perturbation draws (default 0)")
    parser.add_argument("--out", default="scores", help="folder for the JSON cards and figures (default scores/)")
    parser.add_argument("--json", action="store_true", help="print the cards as JSON instead of the table")
    add_model_args(parser)
    add_batch_args(parser)
    parser.set_defaults(engine="analytic")
    args = parser.parse_args(argv)
    use_compile_cache(not args.no_compile_cache)
    from spong_mj.scorecard import card_table, default_settings, plot_card, score_cards
    from spong_mj.scoring import check_criteria

    criteria = check_criteria([c.strip() for c in args.criteria.split(",") if c.strip()])
    if not 0 <= args.seed < 2**32:
        raise InputError(f"--seed must be a whole number in [0, 2^32), got {args.seed}")
    if args.controller:
        from spong_mj.controllers import ControllerConfig
        from spong_mj.laws import resolve_law

        law = resolve_law(args.controller)
        gains = law_settings(args, law)
        config = ControllerConfig(law, **gains)
        settings = [(f"{law.name} ({', '.join(f'{k} {v:g}' for k, v in dict(config.values).items())})", law, gains)]
    else:
        from spong_mj.cli import law_values

        if law_values(args):
            raise InputError("gains score the --controller's law: give --controller too")
        settings = default_settings()
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} exists and is not a folder")
    import sys
    import time

    model = load_model_from_args(args)
    sys.stderr.write(f"scoring {len(settings)} setting(s), each 1 + the criteria's runs, on the {args.engine} engine"
                     " (one compiled batch per law and disturbance group: a minute or so on a CPU) ...\n")
    t0 = time.perf_counter()
    cards = score_cards(settings, profile=args.profile, criteria=criteria, engine=args.engine, dtype=args.dtype,
                        model=model, seed=args.seed, torque_limit=args.torque_limit)
    written = []
    for card in cards:
        stem = out / f"{args.profile}_{slug(card.label)}"
        written += [card.write_json(stem.with_suffix(".json")), plot_card(card, stem.with_suffix(".png"))]
    if args.json:
        import json

        print(json.dumps([c.as_dict() for c in cards], indent=1))
    else:
        st = cards[0].settings
        print(f"{leaderboard.VERSION}; profile {args.profile}: dt {st['dt']:g} s, {st['duration']:g} s,"
              f" |tau| <= {st['torque_limit']:g} N m, {args.engine} engine, seed {args.seed}")
        print(card_table(cards))
        print(f"wall {time.perf_counter() - t0:.1f} s for {len(cards)} setting(s), {cards[0].run['rollouts']} runs each")
        print(f"wrote {len(written)} files under {out}/")
    return 0


def slug(label: str) -> str:
    """A file-name stem from a card's label."""
    keep = "".join(ch if ch.isalnum() or ch in ".-" else "_" for ch in label)
    return "_".join(part for part in keep.split("_") if part)


if __name__ == "__main__":
    raise SystemExit(run("spong_mj.score", main))
