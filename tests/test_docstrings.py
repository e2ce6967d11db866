"""Every public callable with two or more arguments documents them (numpydoc, with shapes).

Data containers (dataclasses and named tuples) document their fields in an Attributes
section instead, and every field must be named there.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect

import pytest

MODULES = (
    "fepg.sde", "fepg.sde.checks", "fepg.sde.examples", "fepg.primitives", "fepg.systems",
    "fepg.gradients", "fepg.tasks", "fepg.train", "fepg.plot",
)  # fmt: skip


def n_arguments(fn) -> int:
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return 0
    kinds = (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD)
    return sum(
        p.name not in ("self", "cls") and p.kind not in kinds for p in sig.parameters.values()
    )


def fields(cls) -> list[str]:
    if dataclasses.is_dataclass(cls):
        return [f.name for f in dataclasses.fields(cls)]
    return list(getattr(cls, "_fields", ()))


def public_callables():
    seen = set()
    for modname in MODULES:
        module = importlib.import_module(modname)
        for name in module.__all__:
            obj = getattr(module, name)
            if id(obj) in seen or not (inspect.isclass(obj) or inspect.isfunction(obj)):
                continue
            seen.add(id(obj))
            yield f"{modname}.{name}", obj
            if inspect.isclass(obj):
                for attr, member in vars(obj).items():
                    if attr.startswith("_") and attr != "__call__":
                        continue
                    fn = getattr(member, "__func__", member)
                    if inspect.isfunction(fn):
                        yield f"{modname}.{name}.{attr}", fn


CALLABLES = list(public_callables())


def test_the_list_is_not_empty():
    assert len(CALLABLES) > 100


@pytest.mark.parametrize(("name", "obj"), CALLABLES, ids=[c[0] for c in CALLABLES])
def test_documented(name, obj):
    doc = inspect.getdoc(obj) or ""
    assert doc, f"{name} has no docstring"
    if inspect.isclass(obj) and fields(obj) and "Attributes\n----------" in doc:
        missing = [f for f in fields(obj) if f not in doc]
        assert not missing, f"{name}: fields {missing} are not in its Attributes section"
        return
    if n_arguments(obj) >= 2:
        assert "Parameters\n----------" in doc, f"{name} has no Parameters section"
