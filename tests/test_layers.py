"""The layout shows the architecture: imports point one way, no private names cross modules,
files stay small (docs/design.md, "Layers")."""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "tbmdyn"
LINT_IMPORTS = Path(sys.executable).parent / "lint-imports"
MAX_LINES = 600


def layers() -> list[str]:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["importlinter"]
    (contract,) = [c for c in config["contracts"] if c["type"] == "layers"]
    return [name.strip() for layer in contract["layers"] for name in layer.replace(":", "|").split("|")]


def lint(cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(LINT_IMPORTS), "--no-cache"], cwd=cwd, capture_output=True, text=True, timeout=300,
                          env={"PYTHONPATH": str(cwd / "src"), "PATH": str(LINT_IMPORTS.parent)})


def test_no_module_imports_a_higher_layer():
    """import-linter counts every import, function-local ones included (TYPE_CHECKING ones excepted)."""
    proc = lint(ROOT)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]


def test_every_top_level_module_is_in_a_layer():
    listed = set(layers())
    found = {f"tbmdyn.{p.stem if p.is_file() else p.name}" for p in SRC.iterdir()
             if (p.suffix == ".py" and p.name != "__init__.py") or (p.is_dir() and (p / "__init__.py").exists())}
    assert found <= listed, f"not in any layer of pyproject.toml's contract: {sorted(found - listed)}"


def test_the_layer_check_catches_an_upward_import(tmp_path):
    """The contract can fail: a lower layer importing a higher one inside a function breaks it."""
    pkg = tmp_path / "src" / "demo"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "high.py").write_text("X = 1\n")
    (pkg / "low.py").write_text(textwrap.dedent("""
        def f():
            from demo import high
            return high.X
    """))
    (tmp_path / "pyproject.toml").write_text(textwrap.dedent("""
        [tool.importlinter]
        root_package = "demo"
        [[tool.importlinter.contracts]]
        name = "layers"
        type = "layers"
        layers = ["demo.high", "demo.low"]
    """))
    proc = lint(tmp_path)
    assert proc.returncode != 0 and "demo.low is not allowed to import demo.high" in proc.stdout, proc.stdout


def private_imports(path: Path) -> list[str]:
    """``from tbmdyn.x import _name`` of another module's private name (dunders are public)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    where = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path.name
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("tbmdyn"):
            for alias in node.names:
                if alias.name.startswith("_") and not alias.name.startswith("__"):
                    out.append(f"{where}:{node.lineno}: {node.module}.{alias.name}")
    return out


def test_no_module_imports_another_modules_private_name():
    found = [hit for path in sorted(SRC.rglob("*.py")) for hit in private_imports(path)]
    assert not found, "\n".join(found)


def test_the_private_name_check_can_fail(tmp_path):
    bad = tmp_path / "probe.py"
    bad.write_text("from tbmdyn.machine.loader import _as_input_error, __doc__\n", encoding="utf-8")
    assert private_imports(bad) == ["probe.py:1: tbmdyn.machine.loader._as_input_error"]


def test_no_source_file_is_over_600_lines():
    big = {str(p.relative_to(ROOT)): n for p in SRC.rglob("*.py")
           if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    assert not big, f"files over {MAX_LINES} lines (one concept each): {big}"
