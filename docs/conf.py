"""Sphinx configuration of fepg's documentation site.

Build (what ``.ci/run`` runs, warnings as errors)::

    .venv/bin/sphinx-build -W --keep-going -b html docs docs/_build/html

The API reference is generated from each public package's ``__all__`` (the pages under
``api/`` are written here, at every build, so they cannot fall out of step with the code),
the notebooks in ``notebooks/`` (``docs/notebooks`` is a link to them) and the
getting-started page are executed by myst-nb in fast mode (``FEPG_FAST=1``), and an error
in any of their cells fails the build.
"""

from __future__ import annotations

import importlib
import os
import pkgutil
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))
# the notebooks' fast mode; the kernels myst-nb starts inherit this environment
os.environ["FEPG_FAST"] = "1"

import fepg  # noqa: E402

project = "fepg"
author = "fepg developers"
copyright = "fepg developers, BSD-3-Clause"
release = version = fepg.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_nb",
]

# the public packages and modules of the API reference, in the order of the layers
API_MODULES = {
    "fepg.sde": "Controlled jump diffusions: models, noise, schemes, simulate, Paths.",
    "fepg.sde.checks": "Argument checks shared by every package (actionable messages).",
    "fepg.sde.files": "Versioned .npz files, written atomically, no pickle.",
    "fepg.sde.executors": "Chunks of work on any concurrent.futures executor.",
    "fepg.sde.examples": "Example models with closed forms.",
    "fepg.primitives": "Movement primitives (point and limit-cycle attractors) as SDEs.",
    "fepg.systems": "CasADi systems with exact Jacobians, TV-LQR and iLQR.",
    "fepg.gradients": "Gradient estimators: Girsanov likelihood ratio, free energy, PGSD, ...",
    "fepg.tasks": "The papers' problems and the linear-quadratic problem with closed forms.",
    "fepg.train": "Learning loops and the policy-search family on one ask/tell interface.",
    "fepg.plot": "Figures (matplotlib).",
    "fepg.harness": "The family harness: tuned settings, evaluation seeds, tables and intervals.",
}


def attribute_docs(module) -> dict[str, list[str]]:
    """The docstrings of the constants defined in ``module`` or its (private) submodules.

    A constant's docstring is the string literal after its assignment; ``autodata`` would
    look for it only in the public module and fall back on the docstring of its type.
    """
    from sphinx.pycode import ModuleAnalyzer

    names = [module.__name__]
    if hasattr(module, "__path__"):
        names += [f"{module.__name__}.{m.name}" for m in pkgutil.iter_modules(module.__path__)]
    docs: dict[str, list[str]] = {}
    for name in names:
        for (_, attr), lines in ModuleAnalyzer.for_module(name).find_attr_docs().items():
            docs.setdefault(attr, list(lines))
    return docs


def write_api_pages() -> None:
    """Write ``api/<module>.rst``: an autosummary over the module's ``__all__``."""
    out = DOCS / "api"
    out.mkdir(exist_ok=True)
    for name, summary in API_MODULES.items():
        module = importlib.import_module(name)
        callables = [n for n in module.__all__ if callable(getattr(module, n))]
        data = [n for n in module.__all__ if n not in callables]
        lines = [
            f"``{name}``",
            "=" * (len(name) + 4),
            "",
            f".. automodule:: {name}",
            "   :no-members:",
            "",
            summary,
            "",
            f".. currentmodule:: {name}",
            "",
        ]
        if callables:
            lines += [".. autosummary::", "   :toctree: generated", "   :nosignatures:", ""]
            lines += [f"   {n}" for n in callables] + [""]
        if data:
            lines += ["Constants", "---------", ""]
            docs = attribute_docs(module)
            for n in data:
                lines += [f".. py:data:: {n}", ""]
                lines += [f"   {line}" for line in docs.get(n, [])] + [""]
        text = "\n".join(lines)
        path = out / f"{name}.rst"
        if not path.exists() or path.read_text() != text:
            path.write_text(text)


write_api_pages()

autosummary_generate = True
autosummary_imported_members = True
autodoc_typehints = "none"
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
templates_path = ["_templates"]

# myst: Markdown pages, notebooks and text notebooks executed at every build
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3
nb_execution_mode = "force"
nb_execution_timeout = 900
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}

exclude_patterns = ["_build", "**.ipynb_checkpoints", "api/generated/*.md"]

html_theme = "pydata_sphinx_theme"
html_title = f"fepg {release}"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
}
html_static_path: list[str] = []
