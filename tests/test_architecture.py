"""The layout is a contract: the layers of pyproject.toml's import-linter contracts, no import circle, no
module at the package root but the API, `python -m spong_mj` and the command shims, no module over 400
lines, ruff clean (its rules in pyproject.toml)."""

import ast
import subprocess
import sys
from pathlib import Path

import grimp
import pytest

ROOT = Path(__file__).parents[1]
PACKAGE = ROOT / "src" / "spong_mj"
SHIMS = {"sweep", "simulate", "validate", "figures", "render", "basin", "robustness", "score", "tune", "explore"}


def test_the_layer_contracts_hold():
    from importlinter.cli import lint_imports

    assert lint_imports(config_filename=str(ROOT / "pyproject.toml")) == 0  # 0: every contract kept


def test_no_import_circles():
    """Strongly connected components of the module graph (imports inside functions count too)."""
    graph = grimp.build_graph("spong_mj")
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles = []

    def visit(v: str) -> None:  # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph.find_modules_directly_imported_by(v):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))
    for module in sorted(graph.modules):
        if module not in index:
            visit(module)
    assert circles == []


def test_the_package_root_holds_only_the_api_and_the_command_shims():
    modules = {p.stem for p in PACKAGE.glob("*.py")}
    assert modules == {"__init__", "__main__"} | SHIMS
    for name in SHIMS:  # each shim runs its command and does nothing when imported
        tree = ast.parse((PACKAGE / f"{name}.py").read_text())
        body = [node for node in tree.body if not isinstance(node, ast.Expr)]  # the docstring aside
        assert len(body) == 1 and isinstance(body[0], ast.If), name
        imports = [n for n in ast.walk(body[0]) if isinstance(n, ast.ImportFrom)]
        assert {n.module for n in imports} == {"spong_mj.cli", f"spong_mj.cli.{name}"}, name


def test_no_module_is_over_400_lines():
    sizes = {str(p.relative_to(PACKAGE)): len(p.read_text().splitlines()) for p in PACKAGE.rglob("*.py")}
    assert {name: n for name, n in sizes.items() if n > 400} == {}


@pytest.mark.slow
def test_ruff_is_clean():
    proc = subprocess.run([sys.executable, "-m", "ruff", "check", "src", "tests", "bench", "examples"], cwd=ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-3000:]


# library messages that still name a flag: keywords whose flag is spelled otherwise (ranges: --range, map_path:
# --map, tune's), and advice about another command (robustness: "run the sweep with --vary")
FLAGS_IN_LIBRARY_MESSAGES = {("studies/tuning/report.py", "--map"), ("studies/tuning/config.py", "--range"),
                             ("studies/robustness.py", "--vary"), ("studies/robustness.py", "--obs-noise")}


def test_library_errors_name_keywords_and_the_commands_show_flags():
    """An InputError of the library names the keyword (`options=` lets the command line write it as a flag,
    InputError.flagged); only the commands (cli/) word messages as flags."""
    import re

    found = set()
    for path in PACKAGE.rglob("*.py"):
        name = str(path.relative_to(PACKAGE))
        if name.startswith("cli/"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "InputError" and node.args:
                texts = [n.value for n in ast.walk(node.args[0]) if isinstance(n, ast.Constant) and isinstance(n.value, str)]
                found |= {(name, flag) for text in texts for flag in re.findall(r"(?<![\w-])--[a-z][\w-]*", text)}
    assert found == FLAGS_IN_LIBRARY_MESSAGES
