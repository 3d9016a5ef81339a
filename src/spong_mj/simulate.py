"""`python -m spong_mj.simulate`: one closed loop (spong_mj.cli.simulate).

An entry point only: the library function is `spong_mj.simulate(...)`, so do not import this module.
"""

if __name__ == "__main__":
    from spong_mj.cli import run
    from spong_mj.cli.simulate import main

    raise SystemExit(run("spong_mj.simulate", main))
