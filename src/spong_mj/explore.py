"""`python -m spong_mj.explore`: the map explorer in the browser (spong_mj.cli.explore); the library is
spong_mj.explorer."""

if __name__ == "__main__":
    from spong_mj.cli import run
    from spong_mj.cli.explore import main

    raise SystemExit(run("spong_mj.explore", main))
