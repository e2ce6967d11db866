"""A user's own task on the command line: ``module:function`` or ``path/to/file.py:function``.

The function (a *task factory*) takes no required argument and returns a task: any object
that declares the requests it answers (``requests``, see :func:`fepg.tasks.answered_requests`)
and its number of parameters ``n_params``; ``theta0`` (shape (P,)) is the start when it has
one, zeros otherwise.

A module is imported with the current folder on the import path (as ``python -m`` does), a
file with its own folder there (as ``python file.py`` does), so either may import its
neighbours. That the spec does not lead to a factory (no such module, file or function, a
function that needs arguments) or the factory's result is not a task are usage errors;
an exception raised while the user's module is imported or the factory runs is the
user's code failing and is raised as a :class:`RuntimeError` naming the factory, with the
original exception as its cause.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
import inspect
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from ._common import UsageError

__all__ = ["factory_name", "is_task_spec", "load_task_factory", "user_task", "user_theta0"]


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


def _split(spec: str) -> tuple[str, str, bool]:
    """``(module or file, function, is a file)`` of a spec (a path ending in ``.py`` is a
    file and its function ``task``: a drive letter's ``:`` is not a separator)."""
    if not isinstance(spec, str) or not spec:
        raise UsageError(
            f"task factory must be 'module:function' or 'file.py:function', got {spec!r}"
        )
    if spec.endswith(".py"):
        return spec, "task", True
    module_part, _, attr = spec.rpartition(":")
    if not module_part:
        raise UsageError(f"task factory {spec!r}: no module or file before ':'")
    if not attr:
        raise UsageError(f"task factory {spec!r}: no function named after ':'")
    is_file = module_part.endswith(".py") or "/" in module_part or "\\" in module_part
    return module_part, attr, is_file


def factory_name(spec: str) -> str:
    """The factory a spec names, spelled the same however it was given: ``module:function``,
    or the file's absolute path and ``:function`` (``task`` for a bare file).

    Parameters
    ----------
    spec : str
        As :func:`load_task_factory`.

    Returns
    -------
    str
    """
    module_part, attr, is_file = _split(spec)
    if is_file:
        module_part = str(Path(module_part).resolve())
    return f"{module_part}:{attr}"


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
        The module or file cannot be found, has no such function, or it is not
        callable without arguments.
    RuntimeError
        Importing the module or file raised (its exception is the cause).
    """
    module_part, attr, is_file = _split(spec)
    module = _import_file(Path(module_part), spec) if is_file else _import(module_part, spec)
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


@contextlib.contextmanager
def _on_path(folder: str) -> Iterator[None]:
    """``folder`` first on ``sys.path`` while the block runs (where it was not already)."""
    if folder in sys.path:
        yield
        return
    sys.path.insert(0, folder)
    try:
        yield
    finally:
        with contextlib.suppress(ValueError):
            sys.path.remove(folder)


def _import(name: str, spec: str) -> ModuleType:
    with _on_path(os.getcwd()):
        try:
            return importlib.import_module(name)
        except ModuleNotFoundError as exc:
            missing = exc.name or ""
            if missing and (name == missing or name.startswith(missing + ".")):
                raise UsageError(
                    f"task factory {spec!r}: no module named {missing!r} (on the import path "
                    f"or in {os.getcwd()})"
                ) from None
            raise RuntimeError(f"task factory {spec!r}: importing {name} failed: {exc}") from exc
        except Exception as exc:
            raise RuntimeError(
                f"task factory {spec!r}: importing {name} failed: {type(exc).__name__}: {exc}"
            ) from exc


def _import_file(path: Path, spec: str) -> ModuleType:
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
        with _on_path(str(resolved.parent)):
            loader_spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[name]
        raise RuntimeError(
            f"task factory {spec!r}: importing {path} failed: {type(exc).__name__}: {exc}"
        ) from exc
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
        No factory (:func:`load_task_factory`), or its result is not a task (no
        ``requests`` it answers, no integer ``n_params``).
    RuntimeError
        The import or the factory raised (its exception is the cause).
    """
    from fepg.tasks import answered_requests

    factory = load_task_factory(spec)
    try:
        task = factory()
    except Exception as exc:
        raise RuntimeError(f"task factory {spec!r} raised {type(exc).__name__}: {exc}") from exc
    try:
        answered_requests(task)
    except TypeError as exc:
        raise UsageError(f"task factory {spec!r} did not return a task: {exc}") from None
    n = getattr(task, "n_params", None)
    if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 1:
        raise UsageError(
            f"task factory {spec!r} did not return a task: {type(task).__name__} has no "
            f"integer n_params >= 1 (the number of parameters; got {n!r})"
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

    Raises
    ------
    UsageError
        ``theta0`` is not P finite numbers.
    """
    p = int(task.n_params)
    theta0 = getattr(task, "theta0", None)
    if theta0 is None:
        return np.zeros(p)
    try:
        arr = np.asarray(theta0, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (p,) or not np.all(np.isfinite(arr)):
        got = "not numbers" if arr is None else f"shape {arr.shape}"
        raise UsageError(
            f"task factory {spec!r}: its task's theta0 must be {p} finite numbers (shape "
            f"({p},)), got {got}"
            + (" with NaN or inf" if arr is not None and arr.shape == (p,) else "")
        )
    return arr.copy()
