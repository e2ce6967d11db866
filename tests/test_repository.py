"""The README's set-up commands are the ones CI runs; layers stay layered."""

import ast
import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def readme_commands():
    text = (ROOT / "README.md").read_text()
    quick = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```bash\n(.*?)\n```", quick, flags=re.S)


def test_readme_has_exactly_two_one_line_setup_commands():
    commands = readme_commands()
    assert len(commands) == 2
    assert all("\n" not in c for c in commands)
    assert "fepg run via-point" in commands[0] and "pytest" in commands[1]


def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text()
    assert readme_commands()[1] in ci.splitlines()


def imported_fepg_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:  # relative import stays inside its own package
                continue
            names.add(node.module or "")
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return {n for n in names if n.startswith("fepg")}


def test_sde_layer_imports_no_other_fepg_layer():
    for path in (ROOT / "fepg" / "sde").rglob("*.py"):
        others = {m for m in imported_fepg_modules(path) if not m.startswith("fepg.sde")}
        assert not others, f"{path} imports {others}"


def test_no_library_module_imports_the_cli():
    for path in (ROOT / "fepg").rglob("*.py"):
        if path.name in ("cli.py", "__main__.py"):
            continue
        assert "fepg.cli" not in imported_fepg_modules(path), path


# DESIGN.md §8: sde ← {primitives, systems, gradients} ← tasks ← train ← plot ← harness ← cli
ALLOWED = {
    "sde": set(),
    "primitives": {"sde"},
    "systems": {"sde"},
    "gradients": {"sde"},
    "tasks": {"sde", "primitives", "systems", "gradients"},
    "train": {"sde", "primitives", "systems", "gradients", "tasks"},
    "plot": {"sde", "primitives", "systems", "gradients", "tasks", "train"},
    "harness": {"sde", "primitives", "systems", "gradients", "tasks", "train", "plot"},
    "cli": {"sde", "primitives", "systems", "gradients", "tasks", "train", "plot", "harness"},
}


def layer_files(layer: str) -> list[Path]:
    target = ROOT / "fepg" / layer
    return sorted(target.rglob("*.py")) if target.is_dir() else [target.with_suffix(".py")]


def test_every_layer_is_listed():
    found = {p.name for p in (ROOT / "fepg").iterdir() if p.is_dir() and p.name != "__pycache__"}
    found |= {p.stem for p in (ROOT / "fepg").glob("*.py")} - {"__init__", "__main__"}
    assert found == set(ALLOWED), f"layers on disk {sorted(found)}, in ALLOWED {sorted(ALLOWED)}"


def test_layers_import_only_the_layers_below_them():
    for layer, allowed in ALLOWED.items():
        for path in layer_files(layer):
            for module in imported_fepg_modules(path):
                parts = module.split(".")
                if len(parts) < 2 or parts[1] == layer:
                    continue
                assert parts[1] in allowed, f"{path.name} ({layer}) imports {module}"


def private_imports(path: Path, own: str | None) -> list[str]:
    """Imports of a ``_private`` module or name of a fepg package other than ``own``."""
    tree = ast.parse(path.read_text())
    bad = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and not node.level and node.module:
            parts = node.module.split(".")
            if parts[0] != "fepg" or (len(parts) > 1 and parts[1] == own):
                continue
            if any(p.startswith("_") for p in parts[1:]):
                bad.append(node.module)
            bad += [f"{node.module}.{a.name}" for a in node.names if a.name.startswith("_")]
        elif isinstance(node, ast.Import):
            for a in node.names:
                parts = a.name.split(".")
                if parts[0] == "fepg" and any(p.startswith("_") for p in parts[1:]):
                    if len(parts) < 2 or parts[1] != own:
                        bad.append(a.name)
    return bad


def test_no_package_imports_another_packages_private_names():
    for layer in ALLOWED:
        for path in layer_files(layer):
            assert not private_imports(path, layer), f"{path}: {private_imports(path, layer)}"


def test_tests_benchmarks_and_notebooks_use_the_public_api_only():
    paths = [*(ROOT / "tests").glob("*.py"), *(ROOT / "benchmarks").glob("*.py")]
    for path in paths:
        assert not private_imports(path, None), f"{path}: {private_imports(path, None)}"
    for nb in (ROOT / "notebooks").glob("*.ipynb"):
        cells = json.loads(nb.read_text())["cells"]
        code = "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")
        hits = re.findall(r"from fepg[.\w]*\._\w+|from fepg[.\w]* import .*\b_\w+", code)
        assert not hits, f"{nb.name}: {hits}"


def test_every_module_declares_all():
    for path in (ROOT / "fepg").rglob("*.py"):
        rel = path.relative_to(ROOT / "fepg")
        if path.name == "__main__.py":
            continue
        tree = ast.parse(path.read_text())
        names = {t.id for n in tree.body if isinstance(n, ast.Assign) for t in n.targets
                 if isinstance(t, ast.Name)}  # fmt: skip
        assert "__all__" in names, f"{rel} has no __all__"


CITATION = re.compile(r"DESIGN\.md|[Ii]ssue[ -]?[0-9]+")
"""A citation of the design file (which users do not have) or of an issue number."""


def shipped_text_files() -> list[Path]:
    """Every text file of fepg/, notebooks/, docs/ (but docs/_build), README.md, CONTRIBUTING.md,
    and the benchmarks' README (included in the docs) and scripts."""
    skip = {"__pycache__", ".ipynb_checkpoints"}
    paths = [ROOT / "README.md", ROOT / "CONTRIBUTING.md", ROOT / "benchmarks" / "README.md"]
    paths += sorted((ROOT / "benchmarks").glob("*.py"))  # the docs include their README
    for top in ("fepg", "notebooks", "docs"):
        for path in sorted((ROOT / top).rglob("*")):
            rel = path.relative_to(ROOT).parts
            if path.is_file() and not skip & set(rel) and rel[:2] != ("docs", "_build"):
                paths.append(path)
    return paths


def test_shipped_files_cite_neither_the_design_file_nor_issue_numbers():
    paths = shipped_text_files()
    assert any(p.suffix == ".ipynb" for p in paths) and any(p.suffix == ".py" for p in paths)
    hits = []
    for path in paths:
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:  # a binary file cites nothing
            continue
        for number, line in enumerate(text.splitlines(), 1):
            if CITATION.search(line):
                hits.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()[:80]}")
    assert not hits, "say what is meant (paper and equation, or a docs page):\n" + "\n".join(hits)


PRIVATE = re.compile(r"fepg(\.[a-z]+)*\._[a-z]")
"""A reference to a private module (``fepg.sde._noise``), which the API reference lacks."""

PUBLIC_PACKAGES = (
    "fepg.sde", "fepg.sde.checks", "fepg.sde.executors", "fepg.sde.files", "fepg.sde.examples",
    "fepg.primitives", "fepg.systems", "fepg.gradients", "fepg.tasks", "fepg.train",
    "fepg.harness", "fepg.plot",
)  # fmt: skip


def test_public_docstrings_point_at_public_names_only():
    import importlib
    import inspect

    hits = []
    for package in PUBLIC_PACKAGES:
        module = importlib.import_module(package)
        objects = [(package, module)] + [
            (f"{package}.{n}", getattr(module, n)) for n in module.__all__
        ]
        for name, obj in objects:
            docs = [(name, inspect.getdoc(obj) or "")]
            if inspect.isclass(obj):
                members = [(a, v) for a, v in vars(obj).items() if not a.startswith("_")]
                docs += [(f"{name}.{a}", inspect.getdoc(v) or "") for a, v in members
                         if inspect.isfunction(v) or isinstance(v, property)]  # fmt: skip
            hits += [f"{n}: {m.group(0)}" for n, d in docs for m in PRIVATE.finditer(d)]
    assert len(objects) > 1 and not hits, "public docstrings name private modules:\n" + "\n".join(
        hits
    )
