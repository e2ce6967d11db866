"""A Generator's state as JSON and back: how methods save their random streams."""

from __future__ import annotations

import json

import numpy as np

__all__ = ["rng_state", "set_rng_state"]


def rng_state(rng: np.random.Generator) -> dict:
    """The Generator's ``bit_generator.state``, a JSON-able dict (a deep copy)."""
    return json.loads(json.dumps(rng.bit_generator.state))


def set_rng_state(rng: np.random.Generator, state: object) -> None:
    """Put a state from :func:`rng_state` back into ``rng``; a bad one is a ValueError."""
    if (
        not isinstance(state, dict)
        or state.get("bit_generator") != type(rng.bit_generator).__name__
    ):
        raise ValueError(
            f"state['rng'] must be the state of a {type(rng.bit_generator).__name__} "
            f"bit generator, got {state!r:.80}"
        )
    try:
        rng.bit_generator.state = state
    except (TypeError, ValueError, KeyError) as exc:
        raise ValueError(f"state['rng'] cannot be restored: {exc}") from None
