r"""CMA-ES (Hansen & Ostermeier 2001; Hansen 2016, "The CMA evolution strategy: a tutorial")
on ask/tell, through the ``cma`` package (an optional extra: ``pip install "fepg[family]"``).

A thin adapter of ``cma.CMAEvolutionStrategy(theta0, exploration, options)``: ``ask`` returns
its population as one (K, P) array and ``tell`` passes the costs on. Every setting of
the strategy is ``cma``'s reference default (recombination weights, step-size and
covariance learning rates, the population size λ = 4 + ⌊3 ln P⌋ unless ``n_rollouts``
is given) except these options:

- ``popsize``: ``n_rollouts`` when given;
- ``randn``: the standard normal draws come from the adapter's own Generator (seeded by
  ``seed``), so the same seed gives the same run and the global ``numpy.random`` state
  is neither used nor changed (``seed`` of ``cma`` is then ``nan``, "do nothing");
- ``verbose = -10``, ``verb_log = 0``: no printing, no files written or read.

``stop()`` reports ``cma``'s own termination criteria (``es.stop()``: ``tolfun``,
``tolx``, ``tolflatfitness`` ... with its reference thresholds), which
:func:`fepg.train.optimize` honours, as pycma's ``optimize`` does.

``cma`` saves its strategy only by pickle, which fepg neither writes nor reads. Instead
:meth:`CMAES.state` records what rebuilds the strategy, as ``cma``'s ``feed_for_resume``
does: every population asked and the costs told, with the Generator's state. A
:meth:`~CMAES.load_state` makes a fresh strategy of the same settings, resets its
Generator to its start, and asks and tells it the recorded populations again (no
rollout); each re-asked population must equal the recorded one bit for bit (the run is
deterministic given its seed and the costs), and the Generator must end in the recorded
state, else the state is refused. Rebuilding costs one ask and tell per update so far.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde import SeedLike
from fepg.sde.checks import count, positive
from fepg.tasks import ParameterRollouts

from ._ask_tell import generator, rng_state, set_rng_state, start, told
from ._method import MethodBase

__all__ = ["CMAES"]

_INSTALL = 'CMAES needs the package "cma": pip install "fepg[family]" (or pip install cma)'


class CMAES(MethodBase):
    """CMA-ES of the ``cma`` package on the ask/tell interface (module docstring).

    Parameters
    ----------
    theta0 : array_like, shape (P,)
        The initial mean.
    exploration : float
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
        exploration: float,
        *,
        n_rollouts: int | None = None,
        seed: SeedLike = None,
    ) -> None:
        try:
            import cma
        except ImportError:
            raise ImportError(_INSTALL) from None
        mu, _ = start(theta0, 1.0)
        sigma0 = positive(exploration, "exploration")
        self._rng = generator(seed)
        self._rng_start = rng_state(self._rng)
        self._cma = cma
        self._theta0 = mu
        self._popsize = None if n_rollouts is None else count(n_rollouts, "n_rollouts", minimum=2)
        self.exploration = sigma0
        self._es = self._strategy()
        self.n_rollouts = int(self._es.popsize)
        self.n_params = int(mu.size)
        self._populations: list[NDArray[np.float64]] = []
        self._costs: list[NDArray[np.float64]] = []

    def _strategy(self):
        """A fresh ``cma.CMAEvolutionStrategy`` of these settings drawing from ``_rng``."""
        rng = self._rng

        def randn(*shape: int) -> NDArray[np.float64]:
            return rng.standard_normal(shape)

        # verbose <= -10: quiet, and no options read from a signals file in the cwd
        options = {"seed": np.nan, "randn": randn, "verbose": -10, "verb_log": 0}
        if self._popsize is not None:
            options["popsize"] = self._popsize
        return self._cma.CMAEvolutionStrategy(self._theta0.tolist(), self.exploration, options)

    def __repr__(self) -> str:
        return f"CMAES(n_rollouts={self.n_rollouts}, exploration={self.exploration})"

    @property
    def mean(self) -> NDArray[np.float64]:
        """The distribution mean m, shape (P,) (a copy)."""
        return np.array(self._es.mean, dtype=float)

    def _ask(self) -> ParameterRollouts:
        """The population, K parameter vectors (K, P) to roll out."""
        return ParameterRollouts(np.array(self._es.ask(), dtype=float))

    def _tell(self, request: ParameterRollouts, costs: ArrayLike) -> dict[str, float]:
        """``cma``'s update from the costs of the population of the last ask.

        Returns ``"std"``: σ times the root mean square of the coordinate scales
        (``cma``'s ``sigma * stds``).
        """
        th, c = told(request, costs, self.n_rollouts, self.n_params)
        self._es.tell(list(th), c.tolist())
        self._es.stop()  # cma counts flat-fitness iterations inside stop(): call it per tell
        self._populations.append(th.copy())
        self._costs.append(c.copy())
        return {"std": float(np.sqrt(np.mean(np.asarray(self._es.stds, dtype=float) ** 2)))}

    def stop(self) -> str | None:
        """``cma``'s termination criteria met, e.g. ``"tolfun=1e-11"``; None while none is.

        Returns
        -------
        str or None
        """
        met = self._es.stop(check=False)
        return ", ".join(f"{k}={v}" for k, v in met.items()) or None

    def _state(self) -> dict:
        """What rebuilds the strategy (module docstring), without pickle.

        Returns
        -------
        dict
            ``"populations"`` (U, K, P) and ``"costs"`` (U, K) of every update, and
            ``"rng"``, the Generator's ``bit_generator.state``.
        """
        k, p = self.n_rollouts, self.n_params
        return {
            "populations": np.array(self._populations).reshape(-1, k, p),
            "costs": np.array(self._costs).reshape(-1, k),
            "rng": rng_state(self._rng),
        }

    def _load_state(self, state: dict) -> None:
        """Rebuild the strategy from a :meth:`state` of a CMAES of the same settings.

        Parameters
        ----------
        state : dict
            ``"populations"`` (U, K, P), ``"costs"`` (U, K), ``"rng"``.
        """
        k, p = self.n_rollouts, self.n_params
        pops = np.asarray(state.get("populations"), dtype=float)
        costs = np.asarray(state.get("costs"), dtype=float)
        u = pops.shape[0] if pops.ndim == 3 else -1
        if pops.shape != (u, k, p) or costs.shape != (u, k):
            raise ValueError(
                f"state['populations'] and state['costs'] must have shapes (U, {k}, {p}) and "
                f"(U, {k}), got {pops.shape} and {costs.shape}"
            )
        if not (np.all(np.isfinite(pops)) and np.all(np.isfinite(costs))):
            raise ValueError("state['populations'] and state['costs'] must be finite")
        set_rng_state(self._rng, self._rng_start)
        self._es = self._strategy()
        self._populations, self._costs, self._pending = [], [], None
        for i in range(u):
            asked = np.array(self._es.ask(), dtype=float)
            if asked.shape != pops[i].shape or asked.tobytes() != pops[i].tobytes():
                raise ValueError(
                    f"state['populations'][{i}] is not what this CMAES asks at update {i}: the "
                    "state is of other settings, another seed or was altered"
                )
            self._es.tell(list(asked), costs[i].tolist())
            self._es.stop()
            self._populations.append(asked)
            self._costs.append(costs[i].copy())
        if rng_state(self._rng) != state.get("rng"):
            raise ValueError("state['rng'] is not the Generator's state after the recorded updates")
