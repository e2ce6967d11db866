"""The README's and the docs pages' Python examples run as written (each block in a fresh
interpreter)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BLOCKS = re.findall(r"```python\n(.*?)\n```", (ROOT / "README.md").read_text(), flags=re.S)
PAGES = ("own-problem.md",)  # pages whose blocks stand alone (dask.md continues one session)
DOC_BLOCKS = [
    (page, block)
    for page in PAGES
    for block in re.findall(
        r"```python\n(.*?)\n```", (ROOT / "docs" / page).read_text(), flags=re.S
    )
]


def test_readme_has_python_examples():
    assert len(BLOCKS) >= 3


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_python_block_runs(index, tmp_path):
    # a fresh process, so that no block relies on another's names or on the test session
    run = subprocess.run(
        [sys.executable, "-c", BLOCKS[index]],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env={"MPLBACKEND": "Agg", "PATH": "", "PYTHONHASHSEED": "0"},
        timeout=300,
    )
    assert run.returncode == 0, f"README block {index} failed:\n{BLOCKS[index]}\n{run.stderr}"


@pytest.mark.parametrize("index", range(len(DOC_BLOCKS)))
def test_docs_python_block_runs(index, tmp_path):
    page, block = DOC_BLOCKS[index]
    run = subprocess.run(
        [sys.executable, "-c", block],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env={"MPLBACKEND": "Agg", "PATH": "", "PYTHONHASHSEED": "0", "FEPG_FAST": "1"},
        timeout=300,
    )
    assert run.returncode == 0, f"docs/{page} block {index} failed:\n{block}\n{run.stderr}"
