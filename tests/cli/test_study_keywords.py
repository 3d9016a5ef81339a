"""The studies' API keywords are their commands' long options (with _ for -), and back: every flag of
`basin`, `robustness` and `validate` is a keyword of its function, and every keyword a flag, but for the
few that take Python objects (named here, with why)."""

import contextlib
import inspect
import io

import pytest

import spong_mj as sm
from spong_mj.cli import Parser, basin, robustness, score, simulate, validate
from spong_mj.studies.scores.scoring import Scorer

# command-line only: --help, the compile cache (a process-wide switch, `spong_mj.use_compile_cache` from Python),
# validate's --json (printing)
COMMAND_ONLY = {"--help", "--no-compile-cache", "--json"}
# Python only: objects with no text form
PYTHON_ONLY = {"rank_robustness": {"--extra", "--plants", "--progress", "--rule", "--log"},
               "basin_of_attraction": {"--log"}}  # log: a callable (the commands print its line on stderr)


def _parser(main) -> Parser:
    """A command's parser, as its main builds it (stopped at parsing)."""
    seen = []
    original = Parser.parse_args

    def capture(self, args=None, namespace=None):
        seen.append(self)
        raise SystemExit(0)

    Parser.parse_args = capture
    try:
        with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()):
            main([])
    finally:
        Parser.parse_args = original
    return seen[0]


def _flags(main) -> set[str]:
    """The long flags of a command's parser."""
    return {max(a.option_strings, key=len) for a in _parser(main)._actions if a.option_strings}


@pytest.mark.parametrize("command, function", [(basin, sm.basin_of_attraction), (robustness, sm.rank_robustness),
                                               (validate, sm.validation_report)])
def test_every_flag_is_a_keyword_and_every_keyword_a_flag(command, function):
    flags = _flags(command.main) - COMMAND_ONLY
    keywords = {"--" + n.replace("_", "-") for n, p in inspect.signature(function).parameters.items()
                if p.kind is not p.VAR_KEYWORD}
    keywords -= PYTHON_ONLY.get(function.__name__, set())
    assert flags == keywords, (sorted(flags - keywords), sorted(keywords - flags))


def _resolved_defaults() -> dict[str, object]:
    """A keyword whose default is None (the library picks) and the value the library picks, which the command
    shows as its flag's default."""
    from spong_mj.control.metrics import SuccessRule
    from spong_mj.control.supervisor import Capture
    from spong_mj.studies.validation import DEFAULT_STATES

    rule = SuccessRule()
    return {"--window": rule.window, "--tol": rule.tol, "--hold-tol": rule.hold_tol, "--capture": Capture().level,
            "--states": DEFAULT_STATES, "--plant-set": []}


# the command writes its result under runs/; from Python nothing is written unless out= is given
WRITES_BY_DEFAULT = {"--out"}


@pytest.mark.parametrize("command, function", [(basin, sm.basin_of_attraction), (robustness, sm.rank_robustness),
                                               (validate, sm.validation_report)])
def test_every_flag_defaults_to_its_keyword_s_default(command, function):
    """Defaults defined once: a flag's default is its keyword's (the commands read them from the signature), or,
    where the keyword's is None (the library picks), None or the value the library picks."""
    from spong_mj.cli.parsing import defaults_of

    keywords, resolved = defaults_of(function), _resolved_defaults()
    checked = 0
    for action in _parser(command.main)._actions:
        flag = max(action.option_strings, key=len, default="")
        if action.dest not in keywords or flag in WRITES_BY_DEFAULT:
            continue
        default = keywords[action.dest]
        if default is None:
            assert action.default is None or (flag in resolved and action.default == resolved[flag]), flag
        else:
            assert action.default == default, (flag, action.default, default)
            checked += 1
    assert checked >= 2  # seed and duration at least (validate)


# simulate: its flags and sm.simulate's keywords.  The gains are the law's flags (--kp ..., --gain); the
# disturbances= keyword is the disturbance group of flags (a Disturbances); switch=False is --no-switch.
SIMULATE_FLAGS_OF = {"--switch": {"--no-switch"}, "--disturbances": {
    "--damping", "--coulomb", "--motor-inertia", "--position-noise", "--velocity-noise", "--torque-noise",
    "--torque-response", "--delay", "--pulses", "--seed"}}
SIMULATE_COMMAND_ONLY = {"--out"}  # the trajectory's file: save it from Python with spong_mj.maps.files.save_trajectory


def test_simulate_has_a_flag_for_every_keyword_and_a_keyword_for_every_flag():
    from spong_mj.cli import simulate
    from spong_mj.control.laws import BUILTIN_LAWS, builtin_numbers

    law_flags = {"--" + n.replace("_", "-") for n in builtin_numbers()} | {"--gain"} | {
        "--" + o.name for law in BUILTIN_LAWS.values() for o in law.options}
    flags = _flags(simulate.main) - COMMAND_ONLY - SIMULATE_COMMAND_ONLY - law_flags
    keywords = {"--" + n.replace("_", "-") for n, p in inspect.signature(sm.simulate).parameters.items()
                if p.kind is not p.VAR_KEYWORD}
    spelled = set().union(*(SIMULATE_FLAGS_OF.get(k, {k}) for k in keywords))
    assert flags == spelled, (sorted(flags - spelled), sorted(spelled - flags))


# score: its flags and sm.score's keywords.  The gains are the law's flags.  Command only: the cards' folder
# (--out, --force), printing (--json), --set (from Python: model=sm.load_model(path, {NAME: value})).
# Python only: progress (a callable) and chunk_cells (runs per compiled batch: a float32 card can differ
# in its last bits with the batch size, so the command keeps the one default).
SCORE_COMMAND_ONLY = {"--out", "--force", "--json", "--set"}
SCORE_PYTHON_ONLY = {"--progress", "--chunk-cells"}


def test_score_has_a_flag_for_every_keyword_and_a_keyword_for_every_flag():
    from spong_mj.cli import score
    from spong_mj.control.laws import BUILTIN_LAWS, builtin_numbers
    from spong_mj.studies.scores.cards import SCORE_KEYWORDS

    law_flags = {"--" + n.replace("_", "-") for n in builtin_numbers()} | {"--gain"} | {
        "--" + o.name for law in BUILTIN_LAWS.values() for o in law.options}
    flags = _flags(score.main) - COMMAND_ONLY - SCORE_COMMAND_ONLY - law_flags
    keywords = {"--" + n.replace("_", "-") for n in ("controller", *SCORE_KEYWORDS)} - SCORE_PYTHON_ONLY
    assert flags == keywords, (sorted(flags - keywords), sorted(keywords - flags))
    assert set(inspect.signature(sm.score).parameters) - {"options"} <= {"controller", *SCORE_KEYWORDS}


def test_render_has_a_flag_for_every_keyword_of_sm_render():
    """render's video flags are sm.render's keywords; the command's others simulate the runs it draws (the
    controller's and simulate's flags) or name their source (--from-sweep, --cell, --compare, --trajectory).
    Command only: --gif (from Python: out=[VIDEO.mp4, VIDEO.gif]) and --no-progress (progress=None).
    Python only: runs (the Trajectory or Run objects) and progress (a callable; the command's bar)."""
    from spong_mj.cli import render

    flags = _flags(render.main)
    keywords = {"--" + n.replace("_", "-") for n in inspect.signature(sm.render).parameters} - {"--runs", "--progress"}
    assert keywords <= flags, sorted(keywords - flags)
    assert {"--gif", "--no-progress", "--from-sweep", "--cell", "--compare", "--trajectory"} <= flags


# the flags a command writes itself: the out files it writes by default (their help names that file)
OWN_HELP = {"--out"}


# simulate's flags declared elsewhere: the law's gains and options (the laws declare them), --controller,
# --no-switch (switch=False), the disturbances (Disturbances declares them)
SIMULATE_DECLARED_ELSEWHERE = {"--controller", "--gain", "--no-switch", "--out", "--pulses", "--seed"}


# score's flags declared elsewhere or its own: the law's (as simulate's), --controller, --label (the card's name),
# --json (printing), --force (the card files)
SCORE_OWN = {"--controller", "--gain", "--label", "--json", "--force"}


@pytest.mark.parametrize("command, function", [(basin, sm.basin_of_attraction), (robustness, sm.rank_robustness),
                                               (validate, sm.validation_report), (simulate, sm.simulate),
                                               (score, Scorer)])
def test_every_flag_s_help_and_choices_are_its_keyword_s_declaration(command, function):
    """One option schema: each flag of a keyword shows the help, unit, choices and default that the function declares
    (spong_mj.core.options.declare); the success rule's flags show SuccessRule's."""
    from spong_mj.cli import disturbance_flags
    from spong_mj.control.laws import BUILTIN_LAWS, builtin_numbers
    from spong_mj.control.metrics import SuccessRule
    from spong_mj.core.options import declared, describe_default
    from spong_mj.model.params import MODEL_OPTION, SET_OPTION

    specs = {"model": (MODEL_OPTION, None), "set": (SET_OPTION, None)}  # as every command declares them
    specs |= {name: (spec, default) for name, spec, default in [*declared(function), *declared(SuccessRule)]}
    elsewhere = COMMAND_ONLY | OWN_HELP
    if command is score:
        elsewhere |= SCORE_OWN | {"--" + n.replace("_", "-") for n in builtin_numbers()} | {
            "--" + o.name for law in BUILTIN_LAWS.values() for o in law.options}
    if command is simulate:
        elsewhere |= SIMULATE_DECLARED_ELSEWHERE | {f[0] for f in disturbance_flags()} | {
            "--" + n.replace("_", "-") for n in builtin_numbers()} | {
            "--" + o.name for law in BUILTIN_LAWS.values() for o in law.options}
    checked = 0
    for action in _parser(command.main)._actions:
        flag = max(action.option_strings, key=len, default="")
        name = flag[2:].replace("-", "_")
        if flag in elsewhere or not flag:
            continue
        spec, default = specs[name]  # a flag with no declaration fails here
        if command is simulate and name == "duration":
            default = action.default  # the command's own duration (render's differs)
        if command is simulate and name == "x0":
            default = action.default  # written as text
        assert action.help.startswith(spec.help), flag
        if spec.unit:
            assert f"[{spec.unit}]" in action.help, flag
        if describe_default(spec, default) and spec.kind != "switch":
            assert f"(default {describe_default(spec, default)})" in action.help, flag
        assert tuple(action.choices or ()) == (spec.choices if spec.kind == "choice" else ()), flag
        checked += 1
    assert checked >= 4  # validate: --model, --set, --states, --seed, --duration


def test_a_declaration_names_only_keywords_of_its_function_and_checks_values_in_one_line():
    from spong_mj.core.errors import InputError
    from spong_mj.core.options import Option, check_keywords, declare

    with pytest.raises(TypeError, match="no keyword 'grid'"):
        declare(grid=Option("points"))(lambda *, grids=3: grids)

    @declare(grid=Option("points", kind="whole", minimum=2))
    def study(*, grid: int = 3):
        return check_keywords(study, "study", grid=grid)["grid"]

    assert study(grid=5) == 5
    with pytest.raises(InputError, match=r"^study: grid must be a whole number >= 2, got 1$") as info:
        study(grid=1)
    assert info.value.flagged() == "--grid must be a whole number >= 2, got 1"


def test_render_s_video_flags_are_render_s_declaration():
    from spong_mj.cli.render import build_parser
    from spong_mj.core.options import declared, describe_default

    actions = {max(a.option_strings, key=len): a for a in build_parser()._actions if a.option_strings}
    for name, spec, default in declared(sm.render):
        action = actions["--" + name]
        assert action.help.startswith(spec.help) and f"(default {describe_default(spec, default)})" in action.help, name
    assert actions["--fps"].default is None  # not given: a PNG refuses a given --fps


def test_tune_s_score_flags_are_the_scores_declarations():
    """tune's --profile and --criteria say what score's say (TuneConfig takes Scorer's declarations)."""
    from spong_mj.cli import tune
    from spong_mj.core.options import option_spec

    helps = {max(a.option_strings, key=len): a for a in _parser(tune.main)._actions if a.option_strings}
    for name in ("profile", "criteria"):
        spec = option_spec(Scorer, name)
        assert helps["--" + name].help.startswith(spec.help) and helps["--" + name].choices == (
            spec.choices if spec.kind == "choice" else None), name
    assert "(default spong)" in helps["--profile"].help and "(default all: model," in helps["--criteria"].help
