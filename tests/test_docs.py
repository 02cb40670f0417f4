"""The documentation: a strict build with every tutorial executed, a reference that covers every
public name and command, a theory page whose equations name real functions and tests, and one
version everywhere.

The fast tests need only the package; the build (marked slow) needs the ``docs`` extra
(``pip install -e ".[docs]"``) and is skipped with that message without it.
"""

from __future__ import annotations

import ast
import importlib
import importlib.metadata
import importlib.util
import inspect
import json
import os
import pkgutil
import re
import subprocess
import sys
import time
import zlib
from pathlib import Path

import pytest

import shapeflow

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
THEORY = DOCS / "theory.md"

#: Longest a single executed page may take in the build, and the whole build [s] (CI: 2 cores).
PAGE_BUDGET_S = 300.0
BUILD_BUDGET_S = 1200.0


def docs_extension():
    """docs/_ext/shapeflow_docs.py, imported by path (it needs no Sphinx at import time)."""
    spec = importlib.util.spec_from_file_location("shapeflow_docs", DOCS / "_ext" / "shapeflow_docs.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("shapeflow_docs", module)
    spec.loader.exec_module(module)
    return module


# ----------------------------------------------------------------------------
# What the reference must cover, found independently of the docs' own generator
# ----------------------------------------------------------------------------


def public_modules() -> list[str]:
    names = [shapeflow.__name__]
    for info in pkgutil.walk_packages(shapeflow.__path__, "shapeflow."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return names


def public_callables(modname: str) -> dict[str, str]:
    """name -> "class" / "exception" / "function" for the public classes and functions a module
    defines (numba-compiled functions included; re-exports of other modules' names excluded)."""
    module = importlib.import_module(modname)
    out = {}
    for name, obj in vars(module).items():
        if name.startswith("_") or getattr(obj, "__module__", None) != modname:
            continue
        if inspect.isclass(obj):
            out[name] = "exception" if issubclass(obj, BaseException) else "class"
        elif inspect.isfunction(obj) or hasattr(obj, "py_func"):
            out[name] = "function"
    return out


def cli_command_names() -> list[str]:
    """Every command and group of the ``shapeflow`` app, walked from the typer app itself."""
    import typer

    from shapeflow.cli.main import app

    names = []

    def walk(command, name: str) -> None:
        names.append(name)
        for sub_name, sub in getattr(command, "commands", {}).items():
            if not getattr(sub, "hidden", False):
                walk(sub, f"{name} {sub_name}")

    walk(typer.main.get_command(app), "shapeflow")
    return names


# ----------------------------------------------------------------------------
# Fast checks (no Sphinx needed)
# ----------------------------------------------------------------------------


def test_every_public_function_and_class_has_an_entry_in_the_api_pages():
    ext = docs_extension()
    assert set(ext.module_names()) == set(public_modules()), "every public module gets a page"
    missing = []
    for modname in public_modules()[1:]:
        page = ext.module_page(modname)
        for name, kind in public_callables(modname).items():
            directive = {"function": "autofunction", "class": "autoclass", "exception": "autoexception"}[kind]
            if not re.search(rf"^\.\. {directive}:: {re.escape(modname)}\.{re.escape(name)}$", page, re.MULTILINE):
                missing.append(f"{modname}.{name} ({kind})")
    assert not missing, f"public names without an API entry: {missing}"


def test_every_cli_command_has_a_section_in_the_cli_reference():
    text = docs_extension().cli_rst()
    for name in cli_command_names():
        label = "cli-" + name.replace(" ", "-")
        assert f".. _{label}:" in text and f".. program:: {name}" in text, f"{name!r} missing from the CLI reference"


_ROLE = re.compile(r"\{py:(?:func|class|meth|data|attr|mod|obj|exc)\}`~?([^`<]+?)(?:\s*<([^>]+)>)?`")
_TEST = re.compile(r"\{test\}`([^`]+)`")


def _resolve(target: str):
    """Import ``target`` (a dotted name: module, then attributes)."""
    parts = target.lstrip("~").split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(target)


def _test_names(path: Path) -> set[str]:
    names = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name.startswith("test"):
            names.add(node.name)
        elif isinstance(node, ast.ClassDef):
            names |= {f"{node.name}::{m.name}" for m in node.body if isinstance(m, ast.FunctionDef)}
    return names


def theory_sections() -> dict[str, str]:
    """Level-2 sections of docs/theory.md (title -> body) that display an equation."""
    parts = re.split(r"^## (.+)$", THEORY.read_text(), flags=re.MULTILINE)
    sections = dict(zip(parts[1::2], parts[2::2]))
    return {title: body for title, body in sections.items() if "$$" in body or "```{math}" in body}


def test_every_import_in_the_pages_code_blocks_works():
    """The imports of every Python code block of the pages and the README run (the cluster how-to
    imported ``SweepSettings`` from ``shapeflow.sweep``, which has none, and ``phase_plots`` from ``shapeflow``)."""
    pages = [ROOT / "README.md", *sorted(DOCS.glob("*.md")), *sorted(DOCS.glob("*/*.md"))]
    blocks = [(page, block) for page in pages for block in re.findall(r"```python\n(.*?)```", page.read_text(), re.S)]
    assert len(blocks) >= 5  # the pattern finds the blocks
    for page, block in blocks:
        tree = ast.parse(block)
        imports = [node for node in ast.walk(tree) if isinstance(node, (ast.Import, ast.ImportFrom))]
        names: dict[str, object] = {}
        for node in imports:
            exec(compile(ast.Module(body=[node], type_ignores=[]), str(page), "exec"), names)  # the import only
        for node in ast.walk(tree):  # attributes of imported modules that the block uses
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and inspect.ismodule(names.get(node.value.id)):
                assert hasattr(names[node.value.id], node.attr), (page.name, f"{node.value.id}.{node.attr}")


def test_every_option_in_the_pages_command_lines_exists():
    """Every ``shapeflow ...`` line of the bash blocks of the pages and the README names a command
    that exists and only options it has (a renamed or removed flag would leave a recipe that fails)."""
    import shlex

    import typer

    from shapeflow.cli.main import app

    root = typer.main.get_command(app)
    pages = [ROOT / "README.md", *sorted(DOCS.glob("*.md")), *sorted(DOCS.glob("*/*.md"))]
    lines = [(page.name, line) for page in pages for block in re.findall(r"```bash\n(.*?)```", page.read_text(), re.S)
             for line in block.splitlines()]  # fmt: skip
    checked = 0
    for page, line in lines:
        for part in line.split(";"):
            words = shlex.split(re.sub(r"\[(--[^\]]*)\]", r"\1", part.split(" #")[0]))
            if len(words) < 2 or not words[0].endswith("shapeflow"):
                continue
            command, rest = root, words[1:]
            while rest and getattr(command, "commands", None) and rest[0] in command.commands:
                command, rest = command.commands[rest[0]], rest[1:]
            assert not getattr(command, "commands", None) or not rest or rest[0].startswith("--"), (page, part)
            known = {opt for param in command.params for opt in (*param.opts, *param.secondary_opts)} | {"--help"}
            unknown = [w.split("=")[0] for w in rest if w.startswith("--") and w.split("=")[0] not in known]
            assert not unknown, (page, part, unknown)
            checked += 1
    assert checked >= 20  # the pattern finds the command lines


def test_theory_page_has_the_required_equation_sections():
    titles = " | ".join(theory_sections()).lower()
    for topic in ("shape-space system", "boundary conditions", "reconstruction", "slow-manifold operator",
                  "weakly nonlinear", "phase-diagram rule", "units", "sign conventions"):
        assert topic in titles, f"no equation section on {topic!r} in docs/theory.md"


@pytest.mark.parametrize("title", list(theory_sections()))
def test_every_equation_section_of_the_theory_page_names_an_existing_function_and_test(title):
    body = theory_sections()[title]
    targets = [explicit or text for text, explicit in _ROLE.findall(body)]
    tests = _TEST.findall(body)
    assert targets, f"section {title!r} names no function"
    assert tests, f"section {title!r} names no test"
    for target in targets:
        obj = _resolve(target.strip())
        assert obj is not None, target
    assert any(callable(_resolve(t.strip())) for t in targets), f"section {title!r} names no callable"
    for node_id in tests:
        path, _, name = node_id.partition("::")
        assert (ROOT / path).is_file(), f"{node_id}: no file {path}"
        assert name in _test_names(ROOT / path), f"{node_id}: no such test function"


def test_version_is_the_same_everywhere():
    """One version: the package's __version__, the installed metadata, ``shapeflow --version``,
    pyproject.toml (while it still states it statically) and the newest CHANGELOG release."""
    from typer.testing import CliRunner

    from shapeflow.cli.main import app

    version = shapeflow.__version__
    assert re.fullmatch(r"\d+\.\d+\.\d+(?:[.-]?(?:a|b|rc|dev|post)\d*)*", version), version
    assert importlib.metadata.version("shapeflow") == version
    result = CliRunner().invoke(app, ["--version"])
    assert result.exit_code == 0 and result.output.strip() == f"shapeflow {version}"
    static = re.search(r'^version\s*=\s*"([^"]+)"', (ROOT / "pyproject.toml").read_text(), re.MULTILINE)
    if static:
        assert static.group(1) == version, "pyproject.toml and shapeflow.__version__ disagree"
    released = re.findall(r"^## \[(\d[^\]]*)\]", (ROOT / "CHANGELOG.md").read_text(), re.MULTILINE)
    assert released and released[0] == version, f"the newest CHANGELOG release is {released[:1]}, the package is {version}"


def test_benchmark_tables_render_every_result_file(tmp_path):
    ext = docs_extension()
    (tmp_path / "demo.json").write_text(json.dumps({"machine": {"cpus": 2}, "cases": {"a": {"wall_s": 0.5, "n": 3}, "b": {"wall_s": 1.5, "n": 4}}}))
    text = ext.benchmark_rst(tmp_path)
    assert "demo" in text and ".. list-table::" in text and "1.5" in text
    for file in (ROOT / "benchmarks" / "results").glob("*.json"):
        assert file.stem in ext.benchmark_rst()


# ----------------------------------------------------------------------------
# The build (slow): strict, every tutorial executed, from fresh build folders
# ----------------------------------------------------------------------------


def _read_inventory(path: Path) -> dict[str, set[str]]:
    """objects.inv -> {"py:function": {names}, ...} (Sphinx inventory version 2)."""
    raw = path.read_bytes()
    header_end = 0
    for _ in range(4):
        header_end = raw.index(b"\n", header_end) + 1
    out: dict[str, set[str]] = {}
    for line in zlib.decompress(raw[header_end:]).decode().splitlines():
        match = re.match(r"(.+?)\s+(\S+:\S+)\s+-?\d+\s", line)
        if match:
            out.setdefault(match.group(2), set()).add(match.group(1))
    return out


@pytest.fixture(scope="session")
def built_docs(tmp_path_factory):
    """Build the docs as ``make docs`` does (warnings, broken references and raising notebooks
    fail it) into fresh folders, so nothing of an earlier build is reused."""
    missing = [m for m in ("sphinx", "myst_nb", "jupytext", "furo", "ipykernel", "sphinx_copybutton") if importlib.util.find_spec(m) is None]
    if missing:
        pytest.skip(f"the docs extra is not installed (missing {', '.join(missing)}): pip install -e '.[docs]'")
    out = tmp_path_factory.mktemp("docs")
    env = os.environ | {"SHAPEFLOW_DOCS_EXECUTE": "cache", "PYTHONWARNINGS": ""}
    command = [sys.executable, "-m", "sphinx", "-b", "html", "-W", "--keep-going", "-n", "-q",
               "-d", str(out / "doctrees"), str(DOCS), str(out / "html")]  # fmt: skip
    start = time.perf_counter()
    done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=3 * BUILD_BUDGET_S, check=False)
    elapsed = time.perf_counter() - start
    return out / "html", done, elapsed


def _execution_times(html: Path) -> dict[str, tuple[str, float]]:
    """Page -> (status, seconds) from the run-time table myst-nb writes into tutorials/index.html."""
    text = (html / "tutorials" / "index.html").read_text()
    table = text[text.index('id="tutorial-run-times"'):]
    rows = re.findall(r"<tr[^>]*>(.*?)</tr>", table, re.DOTALL)
    out = {}
    for row in rows:
        cells = [re.sub(r"<[^>]+>", "", c).strip() for c in re.findall(r"<td[^>]*>(.*?)</td>", row, re.DOTALL)]
        if len(cells) >= 4:
            seconds = re.search(r"[\d.]+", cells[3])
            out[cells[0]] = (cells[-1], float(seconds.group()) if seconds else float("nan"))
    return out


@pytest.mark.slow
def test_docs_build_without_warnings_with_every_tutorial_executed(built_docs):
    html, done, elapsed = built_docs
    assert done.returncode == 0, f"the docs build failed ({elapsed:.0f} s):\n{done.stdout[-3000:]}\n{done.stderr[-6000:]}"
    assert (html / "index.html").is_file()
    assert (html / "_static" / "mathjax" / "tex-svg.js").is_file(), "MathJax must be served locally (offline)"
    times = _execution_times(html)
    executed = {Path(p).stem for p in times}
    for page in [*(DOCS / "tutorials").glob("*.py"), *(DOCS / "howto").glob("*.py")]:
        assert page.stem in executed, f"{page.relative_to(ROOT)} was not executed"
    report = "\n".join(f"  {name:<32} {seconds:7.1f} s  {status}" for name, (status, seconds) in sorted(times.items()))
    print(f"docs build {elapsed:.0f} s; executed pages:\n{report}")
    slow = {name: s for name, (_, s) in times.items() if s > PAGE_BUDGET_S}
    assert not slow, f"pages over {PAGE_BUDGET_S:.0f} s: {slow}"
    assert elapsed < BUILD_BUDGET_S, f"the docs build took {elapsed:.0f} s (budget {BUILD_BUDGET_S:.0f} s)"


@pytest.mark.slow
def test_built_reference_holds_every_public_name_and_command(built_docs):
    html, done, _ = built_docs
    if done.returncode != 0:
        pytest.skip("the build failed (see the build test)")
    inventory = _read_inventory(html / "objects.inv")
    documented = {role: names for role, names in inventory.items()}
    missing = []
    for modname in public_modules()[1:]:
        assert modname in documented.get("py:module", set()), f"no page for {modname}"
        for name, kind in public_callables(modname).items():
            if f"{modname}.{name}" not in documented.get(f"py:{kind}", set()):
                missing.append(f"{modname}.{name}")
    assert not missing, f"public names missing from the built reference: {missing}"
    labels = documented.get("std:label", set())
    for name in cli_command_names():
        assert "cli-" + name.replace(" ", "-") in labels, f"command {name!r} missing from the built CLI reference"
