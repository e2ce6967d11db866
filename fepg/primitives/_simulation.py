"""Rolling a primitive out: the linear filter where the model declares it applies,
``fepg.sde.simulate`` step by step elsewhere, and one θ per path in one batch."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde import JumpDiffusion, Noise, Paths, SeedLike, simulate
from fepg.sde.checks import count, finite_array, time_grid

from ._rollout import deterministic_rollouts, filter_rollout

__all__ = ["PrimitiveSimulation"]

_SIMULATE_KEYWORDS = frozenset(
    {"policy", "accumulate", "chunk_size", "noise", "save_at", "record_noise", "on_nonfinite"}
)


class _OneThetaPerPath(JumpDiffusion):
    """The primitive with θ in the state: (s, θ), dθ = 0, so each path carries its own θ.

    Deterministic (no Brownian motion): ``simulate`` of K such paths is K noise-free
    rollouts of K parameter vectors in one batch, however it splits the paths.
    """

    def __init__(self, prim) -> None:
        self._prim, n, p = prim, prim.n_states, prim.n_params
        self._n = n
        super().__init__(self._augmented_drift, np.zeros((n + p, 0)), noise="additive",
                         name=f"{prim.name} (one θ per path)")  # fmt: skip

    def _augmented_drift(self, t: float, xa: NDArray[np.float64]) -> NDArray[np.float64]:
        out = np.zeros_like(xa)
        out[:, : self._n] = self._prim.drift_given(xa[:, : self._n], xa[:, self._n :])
        return out


class PrimitiveSimulation:
    """Rollouts of a :class:`MovementPrimitive`: filter or ``simulate``, as the model declares."""

    def canonical_trajectory(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """Euler trajectory of the canonical system on the grid t, shape (N+1, c).

        The canonical system is autonomous and noise-free, so this does not depend
        on θ, the goal or the transformation system. It is the canonical part of the
        Euler step of :func:`fepg.sde.simulate` (``canonical_matrix`` when declared,
        else ``canonical_drift``), so nonlinear canonical systems (the Hopf
        oscillator of :class:`LimitCycle`) are computed here, once per grid and
        setting, step by step.

        Parameters
        ----------
        t : ndarray, shape (N+1,)
            Checked time grid.

        Returns
        -------
        ndarray, shape (N+1, c)
            The canonical states on the grid.
        """
        out = np.empty((t.size, self.n_canonical))
        out[0] = self.canonical_initial_state()
        dt = np.diff(t)
        canon = self.canonical_matrix()
        canon_t = None if canon is None else np.ascontiguousarray(canon.T)
        for k in range(dt.size):  # c is small; this runs once per grid and setting
            xc = out[k : k + 1]
            drift = self.canonical_drift(xc) if canon_t is None else xc @ canon_t
            out[k + 1] = out[k] + drift[0] * dt[k]
        return out

    def why_not_filter(self, method: str = "euler", **kwargs) -> str:
        """Why :meth:`rollout` would not use the linear filter ("" when it would).

        The filter gives the Euler scheme's paths of the linear transformation
        system, the whole batch at once. It does not apply to another scheme, a
        primitive with coupling terms (:attr:`linear_given_phase` is False), a
        ``policy`` (state feedback: the control depends on the path),
        ``accumulate`` functions (user callables of every step) or ``chunk_size``
        (simulate bounds the memory by chunks; the filter holds the whole batch).
        ``noise``, ``save_at``, ``record_noise`` and ``on_nonfinite`` are supported.

        Parameters
        ----------
        method : str
            Scheme name, as for :func:`fepg.sde.simulate`.
        **kwargs
            The other keywords that would be passed to :func:`fepg.sde.simulate`.

        Returns
        -------
        str
            The reason, or "" when the filter applies.
        """
        if not self.linear_given_phase:
            return (
                f"{self.name} has coupling terms {list(self.coupling)} (its transformation "
                "system is not linear given the phase)"
            )
        if method != "euler":
            return f"method={method!r}: the filter is the Euler recursion"
        if kwargs.get("policy") is not None:
            return "a policy (state feedback) makes the input depend on the path"
        if kwargs.get("accumulate"):
            return "accumulate= evaluates user callables on every step"
        if kwargs.get("chunk_size") is not None:
            return "chunk_size= bounds the memory by simulating chunks of paths"
        unknown = set(kwargs) - _SIMULATE_KEYWORDS
        if unknown:
            return f"unknown keywords {sorted(unknown)} (simulate reports them)"
        return ""

    def deterministic_states(self, t: ArrayLike) -> NDArray[np.float64]:
        """The noise-free Euler rollout from :meth:`reset` on the grid t, shape (N+1, n).

        The states of ``simulate(self, self.reset(), t, 1)`` with exploration off (to
        round-off): one product of cached filter responses, so that line searches and
        learning curves are cheap. A primitive with coupling terms is simulated step by
        step, with zero noise.

        Parameters
        ----------
        t : array_like, shape (N+1,)
            Strictly increasing time grid.

        Returns
        -------
        ndarray, shape (N+1, n)
            The states on the grid.
        """
        if not self.linear_given_phase:
            grid = time_grid(t, "t")
            m = 0 if self._chol is None else self.n_params
            n = grid.size - 1
            quiet = Noise(t=grid, dW=np.zeros((1, n, m)), dN=np.zeros((1, n, 0), dtype=np.int64))
            return simulate(self, self.reset(), grid, 1, noise=quiet).x[0]
        return deterministic_rollouts(self, t, self._theta.reshape(1, -1))[0]

    def deterministic_states_batch(self, t: ArrayLike, thetas: ArrayLike) -> NDArray[np.float64]:
        """Noise-free Euler rollouts from :meth:`reset`, one per θ_i, shape (K, N+1, n).

        Row i is :meth:`deterministic_states` with θ = θ_i (equal up to round-off), all
        K at once. Given the phase the transformation system

            z_{k+1} = z_k + (Δt_k/τ) (α_z β_z (g − y_k) − α_z z_k + a Φ_kᵀθ_i),
            y_{k+1} = y_k + (Δt_k/τ) z_k

        is linear, so its states are a fixed combination of the cached responses to
        the goal, the start and each basis input, weighted by θ_i: one product for
        all K. With coupling terms the K rollouts are one ``simulate`` call of K paths,
        each carrying its own θ_i. θ of the primitive is left unchanged.

        Parameters
        ----------
        t : array_like, shape (N+1,)
            Strictly increasing time grid.
        thetas : array_like, shape (K, P)
            One flat θ per rollout (DOF-major, as :meth:`get_params`), K >= 1.

        Returns
        -------
        ndarray, shape (K, N+1, n)
        """
        th = finite_array(thetas, "thetas")
        if th.ndim != 2 or th.shape[0] < 1 or th.shape[1] != self.n_params:
            raise ValueError(
                f"thetas must have shape (K, {self.n_params}) (one θ per row, K >= 1), "
                f"got shape {th.shape}"
            )
        if self.linear_given_phase:
            return deterministic_rollouts(self, t, th)
        grid = time_grid(t, "t")
        x0 = np.concatenate([np.broadcast_to(self.reset(), (th.shape[0], self.n_states)), th], 1)
        paths = simulate(_OneThetaPerPath(self), x0, grid, th.shape[0], record_noise=False)
        return paths.x[:, :, : self.n_states]

    def rollout(
        self,
        t: ArrayLike,
        n_paths: int = 1,
        *,
        seed: SeedLike = None,
        method: str = "euler",
        use_filter: bool | None = None,
        **kwargs,
    ) -> Paths:
        """K rollouts from :meth:`reset`: ``simulate(self, self.reset(), t, n_paths, ...)``.

        Where it applies (:meth:`why_not_filter` is ""), the Euler rollouts are computed
        by the linear filter of the transformation system, the whole batch and every
        step at once; the result is the :class:`~fepg.sde.Paths` that ``simulate``
        returns (the same recorded increments for the same seed, the states to
        round-off). Elsewhere, and whenever ``simulate`` would raise or flag something,
        ``simulate`` runs step by step.

        Parameters
        ----------
        t : array_like, shape (N+1,)
            Time grid.
        n_paths : int
            Number of rollouts K.
        seed : int, Generator, SeedSequence or None
            Exploration noise (irrelevant without exploration).
        method : str
            Integration scheme of :func:`fepg.sde.simulate`.
        use_filter : bool, optional
            None (default) chooses the filter where it applies; False always runs
            ``simulate`` step by step (the reference); True requires the filter and
            raises ValueError, giving the reason, where it does not apply.
        **kwargs
            Passed on to :func:`fepg.sde.simulate`.

        Returns
        -------
        Paths
            ``x`` of shape (K, S, n), ``noise.dW`` of shape (K, N, P) (m = 0 without
            exploration).
        """
        if use_filter is not None and not isinstance(use_filter, bool):
            raise TypeError(f"use_filter must be None, True or False, got {use_filter!r}")
        if use_filter is not False:
            reason = self.why_not_filter(method, **kwargs)
            if reason and use_filter:
                raise ValueError(f"use_filter=True, but the filter does not apply: {reason}")
            if not reason:
                n_paths = count(n_paths, "n_paths")
                paths = filter_rollout(self, t, n_paths, seed, **kwargs)
                if paths is not None:
                    return paths
        return simulate(self, self.reset(), t, n_paths, seed=seed, method=method, **kwargs)

    def _paths_x(self, paths: Paths) -> NDArray[np.float64]:
        x = getattr(paths, "x", None)
        if np.ndim(x) != 3 or np.shape(x)[2] != self.n_states:
            raise ValueError(
                f"paths must hold states of {self.name} (K, S, {self.n_states}), got paths.x of "
                f"shape {np.shape(x)}"
            )
        return x

    def positions(self, paths: Paths) -> NDArray[np.float64]:
        """y of every path.

        Parameters
        ----------
        paths : Paths
            Simulated paths of this primitive.

        Returns
        -------
        ndarray, shape (K, S, D)
            Positions at the saved grid times.
        """
        return self._paths_x(paths)[:, :, self.y_index]

    def velocities(self, paths: Paths) -> NDArray[np.float64]:
        """ẏ = z / τ of every path.

        Parameters
        ----------
        paths : Paths
            Simulated paths of this primitive.

        Returns
        -------
        ndarray, shape (K, S, D)
            Velocities at the saved grid times.
        """
        return self._paths_x(paths)[:, :, self.z_index] / self._tau
