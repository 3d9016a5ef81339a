"""`spong-mj COMMAND [options]` and `python -m spong_mj COMMAND [options]`: the same commands as
`python -m spong_mj.COMMAND`; without a command, the list of commands."""

from __future__ import annotations

import importlib
import sys
from typing import Sequence

COMMANDS = {
    "validate": "the model against eqs. (1)-(2) and the paper's printed numbers",
    "simulate": "one closed loop on MuJoCo C (or MJX, analytic)",
    "figures": "the paper's Figs. 2-7 and a comparison of the swing-up laws",
    "sweep": "gain maps (the main job)",
    "render": "off-screen MP4/GIF videos",
    "basin": "the LQR's basin of attraction",
    "robustness": "gain sets ranked by the share of perturbed plants they capture",
    "score": "leaderboard score cards (performance, robustness) of controller settings",
    "tune": "CMA-ES tuning of a law's gains, a whole population per batch (resumable)",
    "explore": "gain maps in the browser: heatmaps, a click runs a cell (its plots and video)",
}


def usage() -> str:
    width = max(map(len, COMMANDS))
    lines = ["usage: spong-mj COMMAND [options]   (or python -m spong_mj COMMAND; spong-mj COMMAND --help for its"
             " options; spong-mj --version)", "", "commands:"]
    return "\n".join(lines + [f"  {name.ljust(width)}  {doc}" for name, doc in COMMANDS.items()])


def main(argv: Sequence[str] | None = None) -> int:
    from spong_mj.cli import run

    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(usage())
        return 0
    if args[0] == "--version":
        from spong_mj import __version__

        print(f"spong_mj {__version__}")
        return 0
    command, rest = args[0], args[1:]
    if command not in COMMANDS:
        sys.stderr.write(f"spong-mj: error: unknown command {command!r}; allowed: {', '.join(COMMANDS)}\n")
        return 2
    module = importlib.import_module(f"spong_mj.cli.{command}")
    return run(f"spong_mj.{command}", module.main, rest)


if __name__ == "__main__":
    raise SystemExit(main())
