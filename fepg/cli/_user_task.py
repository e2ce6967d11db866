"""A user's own task on the command line: ``module:function`` or ``path/to/file.py:function``.

The function (a *task factory*) takes no required argument and returns a task: any object
that declares the requests it answers (``requests``, see :func:`fepg.tasks.answered_requests`)
and its number of parameters ``n_params``; ``theta0`` (shape (P,)) is the start when it has
one, zeros otherwise.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ._common import UsageError

__all__ = ["is_task_spec", "load_task_factory", "user_task", "user_theta0"]


def is_task_spec(text: str) -> bool:
    """Whether a TASK argument names a user factory (``a:b`` or a ``.py`` file) rather than a
    shipped task.

    Parameters
    ----------
    text : str

    Returns
    -------
    bool
    """
    return ":" in text or text.endswith(".py")


def load_task_factory(spec: str) -> Callable[[], Any]:
    """The task factory that ``spec`` names.

    Parameters
    ----------
    spec : str
        ``package.module:function``, ``path/to/file.py:function`` or ``path/to/file.py``
        (its function ``task``). A file is imported under a name derived from its path, so
        two files with the same name do not collide.

    Returns
    -------
    callable
        The factory, called with no argument.

    Raises
    ------
    UsageError
        The module or file cannot be imported, has no such function, or it is not
        callable without arguments.
    """
    if not isinstance(spec, str) or not spec:
        raise UsageError(
            f"task factory must be 'module:function' or 'file.py:function', got {spec!r}"
        )
    module_part, sep, attr = spec.rpartition(":") if ":" in spec else (spec, "", "task")
    if sep and not attr:
        raise UsageError(f"task factory {spec!r}: no function named after ':'")
    if module_part.endswith(".py") or "/" in module_part or "\\" in module_part:
        module = _import_file(Path(module_part), spec)
    else:
        try:
            module = importlib.import_module(module_part)
        except ImportError as exc:
            raise UsageError(
                f"task factory {spec!r}: cannot import {module_part!r} ({exc})"
            ) from exc
    factory = getattr(module, attr, None)
    if factory is None:
        raise UsageError(f"task factory {spec!r}: {module_part} has no attribute {attr!r}")
    if not callable(factory):
        raise UsageError(
            f"task factory {spec!r}: {attr} is a {type(factory).__name__}, not callable"
        )
    try:
        inspect.signature(factory).bind()
    except TypeError as exc:
        raise UsageError(
            f"task factory {spec!r} must be callable with no argument: {exc}"
        ) from None
    except ValueError:  # no signature to inspect (a builtin): calling it will tell
        pass
    return factory


def _import_file(path: Path, spec: str):
    if not path.is_file():
        raise UsageError(f"task factory {spec!r}: {path} is not a file")
    resolved = path.resolve()
    name = "fepg_user_task_" + "_".join(
        p for p in resolved.with_suffix("").parts if p.isidentifier()
    )
    if name in sys.modules:
        return sys.modules[name]
    loader_spec = importlib.util.spec_from_file_location(name, resolved)
    if loader_spec is None or loader_spec.loader is None:
        raise UsageError(f"task factory {spec!r}: {path} cannot be imported as Python")
    module = importlib.util.module_from_spec(loader_spec)
    sys.modules[name] = module  # before executing it: dataclasses and pickling look it up
    try:
        loader_spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[name]
        raise UsageError(f"task factory {spec!r}: importing {path} failed: {exc!r}") from exc
    return module


def user_task(spec: str) -> Any:
    """The task built by the factory ``spec`` names, checked to declare what it answers.

    Parameters
    ----------
    spec : str
        As :func:`load_task_factory`.

    Returns
    -------
    object
        The task.

    Raises
    ------
    UsageError
        The factory fails, or its result is not a task (no ``requests`` it answers, no
        integer ``n_params``).
    """
    from fepg.tasks import answered_requests

    factory = load_task_factory(spec)
    task = factory()
    try:
        answered_requests(task)
    except TypeError as exc:
        raise UsageError(f"task factory {spec!r} returned a {type(task).__name__}: {exc}") from None
    n = getattr(task, "n_params", None)
    if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 1:
        raise UsageError(
            f"task factory {spec!r} returned a {type(task).__name__} without an integer "
            f"n_params >= 1 (got {n!r})"
        )
    return task


def user_theta0(task: Any, spec: str) -> np.ndarray:
    """The start of a user task: its ``theta0`` (P,) if it has one, else zeros.

    Parameters
    ----------
    task : object
        A task from :func:`user_task`.
    spec : str
        Its factory, for the message.

    Returns
    -------
    ndarray, shape (P,)
    """
    p = int(task.n_params)
    theta0 = getattr(task, "theta0", None)
    if theta0 is None:
        return np.zeros(p)
    arr = np.asarray(theta0, dtype=float)
    if arr.shape != (p,) or not np.all(np.isfinite(arr)):
        raise UsageError(
            f"task factory {spec!r}: theta0 must be finite with shape ({p},), got shape {arr.shape}"
        )
    return arr.copy()
