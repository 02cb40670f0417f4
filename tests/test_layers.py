"""The import layers of the package (see shapeflow/model/__init__.py), checked with import-linter (contract in
pyproject.toml), and no import circles between modules, at module level or inside functions."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import grimp

ROOT = Path(__file__).resolve().parents[1]
LINT = [sys.executable, "-c", "import sys; from importlinter.cli import lint_imports_command; sys.exit(lint_imports_command())"]


def _lint(package_parent: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(package_parent)}
    config = ROOT / "pyproject.toml"
    return subprocess.run([*LINT, "--config", str(config), "--no-cache"], cwd=package_parent, env=env,
                          capture_output=True, text=True, timeout=120)


def test_layers_contract_is_kept():
    done = _lint(ROOT / "src")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "1 kept, 0 broken" in done.stdout


def test_contract_catches_a_lower_layer_importing_a_higher_one(tmp_path):
    shutil.copytree(ROOT / "src" / "shapeflow", tmp_path / "shapeflow", ignore=shutil.ignore_patterns("__pycache__"))
    grid = tmp_path / "shapeflow" / "model" / "grid.py"
    grid.write_text(grid.read_text() + "\n\ndef _bad():\n    from shapeflow.viz import plot  # noqa: F401\n")
    done = _lint(tmp_path)
    assert done.returncode != 0
    assert "shapeflow.model.grid -> shapeflow.viz.plot" in done.stdout


def test_no_import_circles():
    graph = grimp.build_graph("shapeflow")
    circles = []
    for importer in sorted(graph.modules):
        for imported in sorted(graph.find_modules_directly_imported_by(importer)):
            if imported != "shapeflow" and graph.find_shortest_chain(imported, importer):
                circles.append((importer, imported))
    # the package root re-exports the public API and is imported by nothing inside it
    assert circles == []


def test_the_steppers_know_nothing_of_rods():
    """numerics/rodas.py and linalg.py import no model module but the model interface."""
    graph = grimp.build_graph("shapeflow")
    for module in ("shapeflow.numerics.rodas", "shapeflow.numerics.linalg"):
        model_imports = {m for m in graph.find_modules_directly_imported_by(module) if m.startswith("shapeflow.model")}
        assert model_imports <= {"shapeflow.model.interface"}, (module, model_imports)
