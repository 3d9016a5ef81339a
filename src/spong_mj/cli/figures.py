"""`python -m spong_mj.figures`: the paper's Figs. 2-7 reproduced on the MuJoCo model, as PNGs.

fig2: phase portrait of the zero dynamics, eq. (23).  fig3, fig4: Sigma1 responses
for (kp, kd) = (16, 8) and (20, 8) without the LQR.  fig3_4_orbits: which
zero-dynamics orbit Sigma1 settles on, against kp.  fig5: Sigma1 swing-up and LQR
capture.  fig6: Sigma2 swing-up and LQR capture.  fig7: total energy during the
Sigma2 swing-up.  energy: the energy-shaping swing-up.  compare: Sigma1, Sigma2 and
energy shaping side by side (gain maps on the analytic JAX engine; their files,
compare_*.npz, go beside the figure).  Single closed loops run on MuJoCo C (RK4, dt = 1 ms).
"""

from __future__ import annotations

import sys
from typing import Sequence

from spong_mj.cli import Parser, add_compile_cache_args, progress_bar, run, use_compile_cache
from spong_mj.cli.options import add_declared
from spong_mj.cli.parsing import parse_names


def main(argv: Sequence[str] | None = None) -> int:
    from spong_mj.viz.paper_figures import FIGURES, paper_figures

    parser = Parser(prog="python -m spong_mj.figures", description=__doc__.split("\n\n")[0].split(": ", 1)[1])
    parser.add_argument("--out", default="runs/figures", metavar="DIR",
                        help="output folder (default runs/figures/; `make figures` writes the committed renders/)")
    add_declared(parser, paper_figures, only=("only", "model"), defaults=True)  # as spong_mj.paper_figures declares
    add_compile_cache_args(parser)
    args = parser.parse_args(argv)
    use_compile_cache(not args.no_compile_cache)
    names = None if args.only is None else parse_names(args.only, "--only", FIGURES, "figure")
    progress, close = map_bars()  # the comparison's three gain maps, each with its progress bar
    try:
        written = paper_figures(out=args.out, only=names, model=args.model, progress=progress,
                                log=lambda text: print(text, file=sys.stderr, flush=True))
    finally:
        close()
    for path in written:
        print(f"wrote {path}")
    return 0


def map_bars():
    """A progress(law, cells_done, n_cells) callback drawing one tqdm bar per map on stderr, and its closer."""
    bars = {}

    def close() -> None:
        for _, close_bar in bars.values():
            close_bar()

    def progress(law: str, done: int, total: int) -> None:
        if law not in bars:
            close()
            bars[law] = progress_bar(f"compare: {law} map", True)
        bars[law][0](done, total)

    return progress, close


if __name__ == "__main__":
    raise SystemExit(run("spong_mj.figures", main))
