r"""CMA-ES (Hansen & Ostermeier 2001; Hansen 2016, "The CMA evolution strategy: a tutorial")
on ask/tell, through the ``cma`` package (an optional extra: ``pip install "fepg[family]"``).

A thin adapter of ``cma.CMAEvolutionStrategy(theta0, std0, options)``: ``ask`` returns
its population as one (K, P) array and ``tell`` passes the costs on. Every setting of
the strategy is ``cma``'s reference default (recombination weights, step-size and
covariance learning rates, the population size λ = 4 + ⌊3 ln P⌋ unless ``n_rollouts``
is given) except these options:

- ``popsize``: ``n_rollouts`` when given;
- ``randn``: the standard normal draws come from the adapter's own Generator (seeded by
  ``seed``), so the same seed gives the same run and the global ``numpy.random`` state
  is neither used nor changed (``seed`` of ``cma`` is then ``nan``, "do nothing");
- ``verbose = -9``: no printing and no files (output only).

``cma``'s own termination criteria (``es.stop()``) are not applied: the loop stops at
its rollout budget.

``CMAES`` has no ``state()`` or ``load_state(state)``: ``cma`` saves its strategy only by
pickle, which fepg neither writes nor reads. :func:`fepg.train.optimize` checkpoints it
by *replay* instead: the checkpoint records every population asked and the costs told,
and a resumed run re-asks a new ``CMAES`` of the same settings and seed and tells it the
recorded costs, without a rollout (the run is deterministic given its seed and the
costs); an ask that is not the recorded one bit for bit is refused.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde import SeedLike
from fepg.sde.checks import count, positive

from ._ask_tell import generator, start, told

__all__ = ["CMAES"]

_INSTALL = 'CMAES needs the package "cma": pip install "fepg[family]" (or pip install cma)'


class CMAES:
    """CMA-ES of the ``cma`` package on the ask/tell interface (module docstring).

    Parameters
    ----------
    theta0 : array_like, shape (P,)
        The initial mean.
    std0 : float
        The initial step size σ₀ > 0 (``cma``'s ``sigma0``).
    n_rollouts : int, optional
        λ >= 2, the population (rollouts) per update; ``cma``'s default 4 + ⌊3 ln P⌋
        when omitted.
    seed : int, Generator, SeedSequence or None
        Seed of the adapter's own Generator, which makes every draw of ``cma``.

    Raises
    ------
    ImportError
        If ``cma`` is not installed, saying how to install it.
    """

    def __init__(
        self,
        theta0: ArrayLike,
        std0: float,
        *,
        n_rollouts: int | None = None,
        seed: SeedLike = None,
    ) -> None:
        try:
            import cma
        except ImportError:
            raise ImportError(_INSTALL) from None
        mu, _ = start(theta0, 1.0)
        sigma0 = positive(std0, "std0")
        rng = generator(seed)

        def randn(*shape: int) -> NDArray[np.float64]:
            return rng.standard_normal(shape)

        options = {"seed": np.nan, "randn": randn, "verbose": -9}
        if n_rollouts is not None:
            options["popsize"] = count(n_rollouts, "n_rollouts", minimum=2)
        self._es = cma.CMAEvolutionStrategy(mu.tolist(), sigma0, options)
        self.n_rollouts = int(self._es.popsize)
        self.n_params = int(mu.size)
        self.std0 = sigma0

    def __repr__(self) -> str:
        return f"CMAES(n_rollouts={self.n_rollouts}, std0={self.std0})"

    @property
    def mean(self) -> NDArray[np.float64]:
        """The distribution mean m, shape (P,) (a copy)."""
        return np.array(self._es.mean, dtype=float)

    def ask(self) -> NDArray[np.float64]:
        """The population.

        Returns
        -------
        ndarray, shape (K, P)
            K parameter vectors to roll out.
        """
        return np.array(self._es.ask(), dtype=float)

    def tell(self, thetas: ArrayLike, costs: ArrayLike) -> dict[str, float]:
        """``cma``'s update from the costs of the population of the last :meth:`ask`.

        Parameters
        ----------
        thetas : array_like, shape (K, P)
            The population evaluated.
        costs : array_like, shape (K,)
            Their rollouts' total costs.

        Returns
        -------
        dict of str to float
            ``"std"``: σ times the root mean square of the coordinate scales (``cma``'s
            ``sigma * stds``).
        """
        th, c = told(thetas, costs, self.n_rollouts, self.n_params)
        self._es.tell(list(th), c.tolist())
        return {"std": float(np.sqrt(np.mean(np.asarray(self._es.stds, dtype=float) ** 2)))}
