"""`python -m spong_mj.explore`: explore gain maps in the browser: any variable as a heatmap, hover for a cell's
values, click to run it on MuJoCo C (its angles, torque, energy, mode and video), two maps side by side or their
difference, the view in the URL; `--static OUT.html`: one file that opens with no server."""

from __future__ import annotations

import sys
from typing import Sequence

from spong_mj.cli import Parser, run
from spong_mj.cli.options import add_declared


def build_parser() -> Parser:
    from spong_mj.explorer.server import explore
    from spong_mj.explorer.static import explore_static

    p = Parser(prog="python -m spong_mj.explore", description=__doc__.split("\n\n")[0].split(": ", 1)[1],
               epilog="The server reads only the maps named here and runs only their cells; it listens on 127.0.0.1"
                      " (this machine) unless --host says otherwise.  Ctrl-C stops it.")
    p.add_argument("maps", nargs="+", metavar="MAP", help="gain or score maps (.npz, .nc); two: side by side or"
                                                        " their difference")
    add_declared(p, explore, defaults=True)
    p.add_argument("--no-video", action="store_true", help="no video of a clicked cell (the runs only)")
    p.add_argument("--static", metavar="OUT.html", help="write one self-contained HTML file of the first map instead"
                                                        " of serving")
    add_declared(p.add_argument_group("with --static"), explore_static, defaults=True)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.static:
        from spong_mj.explorer.static import explore_static

        path = explore_static(args.maps, args.static, variable=args.variable, cells=args.cells)
        print(f"wrote {path}")
        return 0
    from spong_mj.explorer.server import serve
    from spong_mj.viz.video import use_offscreen_gl

    use_offscreen_gl()  # before MuJoCo is imported: the clicked cells' videos

    def ready(explorer) -> None:
        names = ", ".join(m.name for m in explorer.maps)
        print(f"spong_mj.explore: serving {names} at {explorer.url} (Ctrl-C to stop)", flush=True)

    try:
        serve(args.maps, host=args.host, port=args.port, video=not args.no_video, ready=ready)
    except KeyboardInterrupt:
        sys.stderr.write("spong_mj.explore: stopped\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(run("spong_mj.explore", main))
