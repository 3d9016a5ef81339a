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
from pathlib import Path
from typing import Sequence

from spong_mj.cli import Parser, add_compile_cache_args, model_file, progress_bar, run, use_compile_cache
from spong_mj.cli.parsing import parse_names
from spong_mj.core.errors import InputError


def main(argv: Sequence[str] | None = None) -> int:
    from spong_mj.viz.paper_figures import FIGURES

    parser = Parser(prog="python -m spong_mj.figures", description=__doc__.split("\n\n")[0].split(": ", 1)[1])
    parser.add_argument("--out", default="runs/figures", metavar="DIR",
                        help="output folder (default runs/figures/; `make figures` writes the committed renders/)")
    parser.add_argument("--only", metavar="NAMES", help=f"comma-separated subset of {', '.join(FIGURES)}")
    parser.add_argument("--model", type=model_file, metavar="PATH", help="MJCF file (default: models/acrobot.xml)")
    add_compile_cache_args(parser)
    args = parser.parse_args(argv)
    use_compile_cache(not args.no_compile_cache)
    names = list(FIGURES) if args.only is None else list(parse_names(args.only, "--only", FIGURES, "figure"))
    out = Path(args.out)
    if out.suffix.lower() in (".png", ".pdf", ".svg", ".jpg", ".jpeg") and not out.is_dir():
        raise InputError(f"--out {out} looks like an image file: --out is the folder the figures are written into"
                         " (each as NAME.png)")
    import jax

    jax.config.update("jax_enable_x64", True)
    from spong_mj.model.mjcf import load_model

    model = load_model(args.model)  # a broken model refused before the folder is made
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create output folder {out}: {exc.strerror}") from None
    for name in names:
        if name == "compare":  # three gain maps, each with its progress bar
            sys.stderr.write("compare: three gain maps (set-up and compile before each map's progress bar) ...\n")
            progress, close = map_bars()
            try:
                written = FIGURES[name](model, out, progress=progress)
            finally:
                close()
        else:
            written = FIGURES[name](model, out)
        for path in written if isinstance(written, list) else [written]:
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
