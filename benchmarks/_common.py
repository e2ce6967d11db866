"""Helpers shared by the benchmark scripts: timing, and what was measured on what."""

from __future__ import annotations

import datetime
import hashlib
import pathlib
import platform
import subprocess
import time
from collections.abc import Callable

import numpy as np

import fepg


def source_fingerprint(*subpackages: str) -> str:
    """sha256 (12 hex digits) of fepg's sources (or the given subpackages) and the newest mtime."""
    root = pathlib.Path(fepg.__file__).parent
    folders = [root / s for s in subpackages] or [root]
    files = sorted(f for folder in folders for f in folder.rglob("*.py"))
    digest = hashlib.sha256()
    for f in files:
        digest.update(f.relative_to(root).as_posix().encode())
        digest.update(f.read_bytes())
    newest = max(f.stat().st_mtime for f in files)
    stamp = datetime.datetime.fromtimestamp(newest).astimezone().isoformat(timespec="seconds")
    return f"{digest.hexdigest()[:12]} (newest file {stamp})"


def cpu_model() -> str:
    """The CPU's model name from lscpu (platform.processor() when lscpu is missing)."""
    cpu = platform.processor() or "?"
    try:
        lscpu = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
    except OSError:
        return cpu
    for line in lscpu.splitlines():
        if line.startswith("Model name:"):
            cpu = line.split(":", 1)[1].strip()
    return cpu


def now() -> str:
    """The local time, ISO format, to the second."""
    return datetime.datetime.now().astimezone().isoformat(timespec="seconds")


def best_of(fn: Callable[[], object], repeats: int, warm_up: bool = True) -> float:
    """Best wall time of ``repeats`` calls (after one untimed warm-up call)."""
    if warm_up:
        fn()
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def best_of_interleaved(cases: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    """Best wall time of each case over ``repeats`` round-robin rounds (after a warm-up).

    Interleaving makes slow phases of a shared or throttled machine hit every
    case alike, so the ratios are steadier than timing one case after another.
    """
    for fn in cases.values():
        fn()
    best = dict.fromkeys(cases, np.inf)
    for _ in range(repeats):
        for name, fn in cases.items():
            t0 = time.perf_counter()
            fn()
            best[name] = min(best[name], time.perf_counter() - t0)
    return best


def t_interval(x: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """Mean and half-width of the t-interval at ``level`` over the first axis (runs)."""
    from scipy import stats

    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    if n < 2:
        return float(x.mean(0)), float("nan")
    half = stats.t.ppf(0.5 + level / 2, n - 1) * x.std(0, ddof=1) / np.sqrt(n)
    return float(x.mean(0)), float(half)


def met(ok: bool) -> str:
    """A target's verdict as printed by the benchmarks."""
    return "MET" if ok else "MISSED"
