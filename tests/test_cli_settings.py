"""A tuned setting recorded for ``fepg run`` is honoured or refused, never ignored."""

from __future__ import annotations

import pytest

from fepg.cli._problems import problem
from fepg.cli._tasks import RECIPES


@pytest.mark.parametrize("k", [3, 20])
def test_a_recorded_batch_size_reaches_the_gradient_method(k):
    recipe = RECIPES["via-point"]["free-energy-fixed"]
    tuned = type(recipe)(**{**recipe.__dict__, "settings": {**recipe.settings, "n_rollouts": k}})
    run = problem("via-point", "free-energy-fixed", tuned, 100, 0)
    assert run.runner.n_rollouts == k and run.min_budget == k


def test_an_unknown_recorded_setting_is_refused():
    recipe = RECIPES["via-point"]["free-energy-fixed"]
    odd = type(recipe)(**{**recipe.__dict__, "settings": {**recipe.settings, "momentum": 0.9}})
    with pytest.raises(ValueError, match="momentum"):
        problem("via-point", "free-energy-fixed", odd, 100, 0)
