"""The README's set-up commands are the ones CI runs; layers stay layered."""

import ast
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
    assert "fepg demo" in commands[0] and "pytest" in commands[1]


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


# DESIGN.md §8: each layer imports only the layers above it
ALLOWED = {
    "sde": set(),
    "primitives": {"sde"},
    "systems": {"sde"},
    "gradients": {"sde", "primitives", "systems"},
    "tasks": {"sde", "primitives", "systems", "gradients"},
    "train": {"sde", "primitives", "systems", "gradients", "tasks"},
    "plot": {"sde", "primitives", "systems", "gradients"},
}


def test_layers_import_only_the_layers_above_them():
    for layer, allowed in ALLOWED.items():
        target = ROOT / "fepg" / layer
        files = list(target.rglob("*.py")) if target.is_dir() else [target.with_suffix(".py")]
        for path in files:
            for module in imported_fepg_modules(path):
                parts = module.split(".")
                if len(parts) < 2 or parts[1] == layer:
                    continue
                assert parts[1] in allowed, f"{path.name} ({layer}) imports {module}"
