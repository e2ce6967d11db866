r"""A scalar, discounted, finite-horizon linear-quadratic problem with closed forms.

The test bed of the policy-search family: every estimator of
:mod:`fepg.gradients` can be checked against the exact cost, gradient, Fisher
information and Gaussian-smoothed cost below.

Problem (states ``s``, as every discrete task; N = ``n_steps`` time steps)::

    s_{t+1} = a s_t + b u_t + s_w ξ_t,        ξ_t ~ N(0, 1)   (s_w = 0 allowed)
    u_t     = k s_t + σ ε_t,                  ε_t ~ N(0, 1)   (the Gaussian policy π_k)
    s_0     = μ₀ + s₀ z,                      z ~ N(0, 1)     (s₀ = 0: a fixed start)
    J(k)    = E[ Σ_{t=0}^{N−1} γ^t (q s_t² + r u_t²) + γ^N q_N s_N² ]

Closed forms. With m_t = E[s_t²] and c = a + b k, independence of s_t, ε_t, ξ_t gives::

    m_0 = μ₀² + s₀²,          m_{t+1} = c² m_t + b² σ² + s_w²
    E[u_t²] = k² m_t + σ²
    J(k) = Σ_{t<N} γ^t ((q + r k²) m_t + r σ²) + γ^N q_N m_N

and, differentiating the recursion (m′_0 = 0)::

    m′_{t+1} = 2 b c m_t + c² m′_t
    J′(k)    = Σ_{t<N} γ^t (2 r k m_t + (q + r k²) m′_t) + γ^N q_N m′_N

m_t is a polynomial of degree 2t in k, so J is a polynomial of degree 2N: the
Gaussian-smoothed cost E_ε[J(μ + σ_θ ε)] of parameter-space exploration (PGPE) and
its derivatives are *exact* by Gauss–Hermite quadrature with N + 1 nodes or more
(:meth:`LinearQuadraticTask.smoothed_cost` uses N + 2).

Free energy (risk seeking, as in the free-energy paper). Every s_t, u_t is affine in the
standard normal draws x = (z, ε, ξ), so the total cost is L = xᵀAx + gᵀx + L₀ with A ⪰ 0,
and the Gaussian integral gives ξ(k) = −(1/ρ) log E[e^{−ρL}] = L₀ + log det(I + 2ρA)/(2ρ)
− (ρ/2) gᵀ(I + 2ρA)⁻¹g (:meth:`LinearQuadraticTask.free_energy`); ρ → 0 gives
L₀ + tr A = J.

The per-step policy score is ∂ log π_k(u_t | s_t)/∂k = (u_t − k s_t) s_t / σ² =
ε_t s_t / σ. Scores of different steps are uncorrelated (E[score_t | past] = 0), so
the (undiscounted) Fisher information of the trajectory distribution is
F(k) = E[(Σ_t ε_t s_t/σ)²] = Σ_{t<N} m_t / σ².

Minimiser. With r > 0, J(k) ≥ r k² Σ_{t<N} γ^t m_t ≥ r k² ℓ, where
ℓ = m_0 + Σ_{1≤t<N} γ^t (b²σ² + s_w²) bounds Σ γ^t m_t below for every k; so every
minimiser lies in |k| ≤ B = √(J(0) / (r ℓ)). :meth:`~LinearQuadraticTask.optimal_gain`
evaluates the closed-form J on 4001 points of [−B, B], takes the best, and refines it
between its grid neighbours: the root of the closed-form J′ by ``scipy.optimize.brentq``
(xtol 1e-14) where J′ changes sign there (the usual case), else
``scipy.optimize.minimize_scalar`` (bounded Brent) on J. J may have more than one local
minimum; the grid picks the global one's basin unless another local minimum's value is
within the grid's error (about J″·(2B/4000)²) of it.

The system noise, exploration and start are drawn before anything else and
independently of k (:class:`LinearQuadraticNoise`), so the same seed — or the same
recorded ``noise`` — gives common random numbers across gains (PEGASUS).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.polynomial.hermite_e import hermegauss
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq, minimize_scalar

from fepg.sde import SeedLike, root_seed
from fepg.sde.checks import count, finite, finite_array, nonnegative, positive

from ._linear_quadratic_data import LinearQuadraticNoise, LinearQuadraticRollouts
from ._optimum import Optimum
from ._primitive_task import Batch
from ._requests import NoiselessCosts, NoisyRollouts, ParameterRollouts, StepCosts, StepRollouts

__all__ = ["LinearQuadraticTask", "linear_quadratic_task"]

_GRID_POINTS = 4001


@dataclass(frozen=True)
class LinearQuadraticTask:
    """The scalar LQ problem of the module docstring, with its closed forms.

    Parameters
    ----------
    a, b : float
        The system s_{t+1} = a s_t + b u_t + s_w ξ_t (finite; any sign).
    q : float
        State weight q >= 0 of the step cost.
    r : float
        Control weight r > 0 (it makes J coercive, so a minimiser k* exists).
    q_final : float, optional
        Terminal weight q_N >= 0 of γ^N q_N s_N²; ``q`` when omitted.
    discount : float
        γ in (0, 1].
    n_steps : int
        N >= 1 time steps: controls u_0 .. u_{N−1}.
    exploration : float
        Exploration σ >= 0 of the Gaussian policy (σ = 0: deterministic, no scores).
    noise_std : float
        s_w >= 0 of the system noise.
    start_mean : float
        μ₀ of the start.
    start_std : float
        s₀ >= 0 of the start (0: a fixed start μ₀).
    """

    requests = (NoisyRollouts, ParameterRollouts, StepRollouts, NoiselessCosts)

    a: float
    b: float
    q: float
    r: float
    q_final: float | None = None
    discount: float = 1.0
    n_steps: int = 20
    exploration: float = 0.3
    noise_std: float = 0.0
    start_mean: float = 1.0
    start_std: float = 0.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "a", finite(self.a, "a"))
        set_(self, "b", finite(self.b, "b"))
        set_(self, "q", nonnegative(self.q, "q"))
        set_(self, "r", positive(self.r, "r"))
        qf = self.q if self.q_final is None else nonnegative(self.q_final, "q_final")
        set_(self, "q_final", qf)
        gamma = positive(self.discount, "discount")
        if gamma > 1:
            raise ValueError(f"discount must be in (0, 1], got {self.discount!r}")
        set_(self, "discount", gamma)
        set_(self, "n_steps", count(self.n_steps, "n_steps"))
        set_(self, "exploration", nonnegative(self.exploration, "exploration"))
        set_(self, "noise_std", nonnegative(self.noise_std, "noise_std"))
        set_(self, "start_mean", finite(self.start_mean, "start_mean"))
        set_(self, "start_std", nonnegative(self.start_std, "start_std"))

    # -- closed forms -------------------------------------------------------------------

    def _gains(self, k: ArrayLike) -> NDArray[np.float64]:
        return finite_array(k, "k")

    def _moments(self, k: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
        """m_t and m′_t, shape (N+1, *k.shape)."""
        n = self.n_steps
        c = self.a + self.b * k
        drive = self.b**2 * self.exploration**2 + self.noise_std**2
        m = np.empty((n + 1, *k.shape))
        dm = np.empty_like(m)
        m[0] = self.start_mean**2 + self.start_std**2
        dm[0] = 0.0
        for t in range(n):
            m[t + 1] = c**2 * m[t] + drive
            dm[t + 1] = 2 * self.b * c * m[t] + c**2 * dm[t]
        return m, dm

    def _discounts(self, ndim: int) -> NDArray[np.float64]:
        g = self.discount ** np.arange(self.n_steps + 1, dtype=float)
        return g.reshape((-1,) + (1,) * ndim)

    def second_moments(self, k: ArrayLike) -> NDArray[np.float64]:
        """m_t = E[s_t²] under the gain k, t = 0 .. N.

        Parameters
        ----------
        k : float or array_like, shape (G,)
            Gain(s).

        Returns
        -------
        ndarray, shape (N+1,) or (N+1, G)
        """
        return self._moments(self._gains(k))[0]

    def cost(self, k: ArrayLike) -> float | NDArray[np.float64]:
        """The exact J(k) (module docstring).

        Parameters
        ----------
        k : float or array_like, shape (G,)
            Gain(s).

        Returns
        -------
        float or ndarray, shape (G,)
        """
        kk = self._gains(k)
        m, _ = self._moments(kk)
        g = self._discounts(kk.ndim)
        n = self.n_steps
        run = (g[:n] * ((self.q + self.r * kk**2) * m[:n] + self.r * self.exploration**2)).sum(0)
        out = run + g[n] * self.q_final * m[n]
        return float(out) if out.ndim == 0 else out

    def gradient(self, k: ArrayLike) -> float | NDArray[np.float64]:
        """The exact dJ/dk (module docstring).

        Parameters
        ----------
        k : float or array_like, shape (G,)
            Gain(s).

        Returns
        -------
        float or ndarray, shape (G,)
        """
        kk = self._gains(k)
        m, dm = self._moments(kk)
        g = self._discounts(kk.ndim)
        n = self.n_steps
        run = (g[:n] * (2 * self.r * kk * m[:n] + (self.q + self.r * kk**2) * dm[:n])).sum(0)
        out = run + g[n] * self.q_final * dm[n]
        return float(out) if out.ndim == 0 else out

    def fisher(self, k: ArrayLike) -> float | NDArray[np.float64]:
        """Fisher information of the trajectory distribution, F(k) = Σ_{t<N} m_t / σ².

        Parameters
        ----------
        k : float or array_like, shape (G,)
            Gain(s).

        Returns
        -------
        float or ndarray, shape (G,)
            E[(Σ_t ε_t s_t / σ)²] (undiscounted: the score of the whole trajectory).
        """
        if self.exploration == 0:
            raise ValueError("the Fisher information needs exploration > 0, got exploration = 0")
        m, _ = self._moments(self._gains(k))
        out = m[: self.n_steps].sum(0) / self.exploration**2
        return float(out) if out.ndim == 0 else out

    def smoothed_cost(self, mean: float, std: float) -> tuple[float, float, float]:
        """E_ε[J(mean + std·ε)], ε ~ N(0, 1), and its derivatives in mean and std (exact).

        J is a polynomial of degree 2N in k, so Gauss–Hermite quadrature with N + 2
        nodes is exact (up to rounding) for it and for J′·ε.

        Parameters
        ----------
        mean : float
            μ of the gain distribution N(μ, std²).
        std : float
            Its standard deviation, >= 0.

        Returns
        -------
        value : float
            E_ε[J(mean + std·ε)].
        d_mean : float
            Its derivative in ``mean``.
        d_std : float
            Its derivative in ``std``.
            E[J(μ + std ε)], E[J′(μ + std ε)], E[J′(μ + std ε) ε].
        """
        mu = finite(mean, "mean")
        sd = nonnegative(std, "std")
        nodes, weights = hermegauss(self.n_steps + 2)
        weights = weights / np.sqrt(2 * np.pi)
        ks = mu + sd * nodes
        grad = self.gradient(ks)
        return (
            float(weights @ self.cost(ks)),
            float(weights @ grad),
            float(weights @ (grad * nodes)),
        )

    def free_energy(self, k: float, rho: float) -> float:
        """The exact free energy ξ(k) = −(1/ρ) log E[exp(−ρ L)] of the total cost L.

        Every s_t and u_t is affine in the standard normal draws x = (z, ε, ξ) (2N + 1
        of them), so L = xᵀAx + gᵀx + L₀ and (module docstring)
        ξ = L₀ + log det(I + 2ρA) / (2ρ) − (ρ/2) gᵀ(I + 2ρA)⁻¹g, which tends to J as ρ → 0;
        log det is Σ log1p(2ρλ) over the eigenvalues λ of A, accurate at small ρ.

        Parameters
        ----------
        k : float
            The gain.
        rho : float
            Risk sensitivity ρ > 0 (risk seeking, as :class:`fepg.gradients.FreeEnergy`).

        Returns
        -------
        float
        """
        kk = finite(k, "k")
        rho = positive(rho, "rho")
        n = self.n_steps
        dim = 2 * n + 1  # x = (z, ε_0..ε_{N−1}, ξ_0..ξ_{N−1})
        c_loop = self.a + self.b * kk
        mean, vec = self.start_mean, np.zeros(dim)
        vec[0] = self.start_std
        quad = np.zeros((dim, dim))
        lin = np.zeros(dim)
        const = 0.0

        def add(weight: float, alpha: float, beta: NDArray[np.float64]) -> None:
            nonlocal const, lin, quad
            const += weight * alpha**2
            lin = lin + 2 * weight * alpha * beta
            quad = quad + weight * np.outer(beta, beta)

        for t in range(n):
            w_t = self.discount**t
            u_vec = kk * vec
            u_vec[1 + t] += self.exploration
            add(w_t * self.q, mean, vec)
            add(w_t * self.r, kk * mean, u_vec)
            vec = c_loop * vec
            vec[1 + t] += self.b * self.exploration
            vec[1 + n + t] += self.noise_std
            mean = c_loop * mean
        add(self.discount**n * self.q_final, mean, vec)
        # A = V diag(λ) Vᵀ ⪰ 0: log det(I + 2ρA) = Σ log1p(2ρλ), accurate as ρ → 0
        lam, vecs = np.linalg.eigh(quad)
        lam = np.maximum(lam, 0.0)
        proj = vecs.T @ lin
        logdet = np.log1p(2 * rho * lam).sum()
        return float(const + logdet / (2 * rho) - rho / 2 * (proj**2 / (1 + 2 * rho * lam)).sum())

    def optimal_gain(self) -> float:
        """k*, the minimiser of the closed-form J (grid search, then bounded Brent).

        See the module docstring for the search interval ``|k| <= B`` and the grid.

        Returns
        -------
        float

        Raises
        ------
        ValueError
            If J does not depend on k (ℓ = 0: no noise reaches s_1 .. s_{N−1} and
            s_0 = 0, or N = 1 with s_0 = 0).
        """
        m0 = self.start_mean**2 + self.start_std**2
        drive = self.b**2 * self.exploration**2 + self.noise_std**2
        ell = m0 + drive * sum(self.discount**t for t in range(1, self.n_steps))
        if ell <= 0:
            raise ValueError("J(k) does not depend on k for this task, so k* is not defined")
        bound = float(np.sqrt(self.cost(0.0) / (self.r * ell)))
        grid = np.linspace(-bound, bound, _GRID_POINTS)
        i = int(np.argmin(self.cost(grid)))
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, _GRID_POINTS - 1)]
        if self.gradient(lo) < 0 < self.gradient(hi):
            return float(brentq(self.gradient, lo, hi, xtol=1e-14, rtol=4 * np.finfo(float).eps))
        res = minimize_scalar(
            self.cost, bounds=(lo, hi), method="bounded", options={"xatol": 1e-12}
        )
        return float(res.x)

    def optimum(self) -> Optimum:
        """θ* = (k*,) and J* = J(k*): the closed-form optimum (:meth:`optimal_gain`).

        Returns
        -------
        Optimum
            ``theta`` (1,), ``cost`` J*, ``metric`` J* (the task's metric is its cost).
        """
        k = self.optimal_gain()
        cost = float(self.cost(k))
        return Optimum(theta=np.array([k]), cost=cost, metric=cost,
                       how="exact: the minimiser of the closed-form J(k)")  # fmt: skip

    # -- rollouts -------------------------------------------------------------------------

    def draw_noise(self, n_rollouts: int, seed: SeedLike = None) -> LinearQuadraticNoise:
        """The standard normal draws of K rollouts (start, then exploration, then system).

        Parameters
        ----------
        n_rollouts : int
            K >= 1.
        seed : int, Generator, SeedSequence or None
            The same seed gives the same draws, whatever the gain.

        Returns
        -------
        LinearQuadraticNoise
        """
        kk = count(n_rollouts, "n_rollouts")
        rng = np.random.default_rng(root_seed(seed))
        z = rng.standard_normal(kk)
        eps = rng.standard_normal((kk, self.n_steps))
        xi = rng.standard_normal((kk, self.n_steps))
        return LinearQuadraticNoise(eps, xi, z)

    def simulate(
        self,
        k: ArrayLike,
        n_rollouts: int,
        seed: SeedLike = None,
        *,
        noise: LinearQuadraticNoise | None = None,
    ) -> LinearQuadraticRollouts:
        """K rollouts of the policy u_t = k s_t + σ ε_t, all at once (a loop over t only).

        Parameters
        ----------
        k : float or array_like, shape (K,) or (K, N)
            The gain, one gain per rollout (parameter-space exploration, PGPE), or one
            gain k_{i,t} per rollout and step (u_t = k_{i,t} s_t + σ ε_t; PI2).
        n_rollouts : int
            K >= 1.
        seed : int, Generator, SeedSequence or None
            Seed of :meth:`draw_noise`; must be None when ``noise`` is given.
        noise : LinearQuadraticNoise, optional
            Recorded draws (``rollouts.noise`` of an earlier call, K rows) to replay:
            common random numbers across gains.

        Returns
        -------
        LinearQuadraticRollouts
        """
        kk = count(n_rollouts, "n_rollouts")
        if noise is None:
            noise = self.draw_noise(kk, seed)
        else:
            if not isinstance(noise, LinearQuadraticNoise):
                raise ValueError(
                    f"noise must be a LinearQuadraticNoise, got {type(noise).__name__}"
                )
            if seed is not None:
                raise ValueError("give either seed or noise, not both (noise fixes the draws)")
            if noise.n_rollouts != kk or noise.n_steps != self.n_steps:
                raise ValueError(
                    f"noise must hold ({kk}, {self.n_steps}) draws (n_rollouts, n_steps), "
                    f"got ({noise.n_rollouts}, {noise.n_steps})"
                )
        gains = finite_array(k, "k")
        if gains.ndim == 0:
            gains = np.full(kk, float(gains))
        elif gains.shape not in ((kk,), (kk, self.n_steps)):
            raise ValueError(
                f"k must be a number or have shape ({kk},) or ({kk}, {self.n_steps}), "
                f"got shape {gains.shape}"
            )
        n = self.n_steps
        step_gains = np.ascontiguousarray(gains.T) if gains.ndim == 2 else None
        # time-major inside the loop (contiguous rows), (K, ·) outside
        explore = self.exploration * noise.eps.T
        disturb = self.noise_std * noise.system.T
        states = np.empty((n + 1, kk))
        controls = np.empty((n, kk))
        states[0] = self.start_mean + self.start_std * noise.start
        for t in range(n):
            np.multiply(gains if step_gains is None else step_gains[t], states[t], out=controls[t])
            controls[t] += explore[t]
            states[t + 1] = self.a * states[t] + self.b * controls[t] + disturb[t]
        g = self.discount ** np.arange(n + 1, dtype=float)
        step_costs = g[:n, None] * (self.q * states[:n] ** 2 + self.r * controls**2)
        step_costs[-1] += g[n] * self.q_final * states[n] ** 2
        return LinearQuadraticRollouts(
            gains,
            self.exploration,
            np.ascontiguousarray(states.T),
            np.ascontiguousarray(controls.T),
            np.ascontiguousarray(step_costs.T),
            np.ascontiguousarray(disturb.T),
            noise,
        )

    # -- the ask/tell interface (fepg.train.optimize) -----------------------------------

    def fingerprint(self) -> dict:
        """The settings that define the task (for checkpoints): every field, as a dict.

        Returns
        -------
        dict
            ``{"kind": "LinearQuadraticTask", "settings": {field: value}}``.
        """
        settings = {f.name: getattr(self, f.name) for f in fields(self)}
        return {"kind": "LinearQuadraticTask", "settings": settings}

    def rollouts(self, theta: ArrayLike, seed: SeedLike, n_rollouts: int | None = None) -> Batch:
        """K noisy rollouts at θ = (k,) with their scores: the action-space gradients' batch.

        Parameters
        ----------
        theta : array_like, shape (1,)
            The gain.
        seed : int, Generator, SeedSequence or None
            Seed of :meth:`draw_noise`.
        n_rollouts : int
            K >= 1 (no default: the task has no K of its own).

        Returns
        -------
        Batch
            ``cost`` (K,) the discounted total costs, ``score`` (K, 1) Σ_t ε_t s_t / σ,
            ``cost_grad`` (K, 1) zeros, ``paths`` the :class:`LinearQuadraticRollouts`.
        """
        if n_rollouts is None:
            raise ValueError("n_rollouts must be given: the LQ task has no default K")
        th = finite_array(theta, "theta")
        if th.shape != (1,):
            raise ValueError(f"theta must have shape (1,) (the gain), got shape {th.shape}")
        r = self.simulate(th[0], n_rollouts, seed)
        return Batch(r.cost, r.score, np.zeros_like(r.score), r)

    def costs(self, thetas: ArrayLike, seed: SeedLike = None) -> NDArray[np.float64]:
        """The total cost of one noisy rollout per gain (``simulate(k, K, seed).cost``).

        Parameters
        ----------
        thetas : array_like, shape (K, 1)
            One gain k per rollout (P = 1).
        seed : int, Generator, SeedSequence or None
            Seed of :meth:`draw_noise`: every rollout its own draws.

        Returns
        -------
        ndarray, shape (K,)
        """
        th = finite_array(thetas, "thetas")
        if th.ndim != 2 or th.shape[0] < 1 or th.shape[1] != 1:
            raise ValueError(f"thetas must have shape (K, 1) (one gain per row), got {th.shape}")
        return self.simulate(th[:, 0], th.shape[0], seed).cost

    def step_rollouts(self, thetas: ArrayLike, seed: SeedLike = None) -> StepCosts:
        """Per-step costs of one rollout per row of per-step gains (step-based methods, PI2).

        Parameters
        ----------
        thetas : array_like, shape (K, N, 1)
            The gain k_{i,t} of rollout i at step t (P = 1): u_t = k_{i,t} s_t + σ ε_t.
        seed : int, Generator, SeedSequence or None
            Seed of :meth:`draw_noise`: every rollout its own draws.

        Returns
        -------
        StepCosts
            ``costs`` (K, N): the discounted step costs (``simulate(...).step_costs``: the
            terminal cost in the last column), so a row's sum is the rollout's total cost;
            ``basis`` None (one gain acting through the state: PI2's projection is 1).
        """
        th = finite_array(thetas, "thetas")
        if th.ndim != 3 or th.shape[0] < 1 or th.shape[1:] != (self.n_steps, 1):
            raise ValueError(
                f"thetas must have shape (K, {self.n_steps}, 1) (one gain per rollout and "
                f"step), got shape {th.shape}"
            )
        return StepCosts(self.simulate(th[:, :, 0], th.shape[0], seed).step_costs)

    def noiseless_cost(self, theta: ArrayLike) -> float:
        """The exact expected cost J(k) of θ = (k,): the closed form, without sampling noise.

        Parameters
        ----------
        theta : array_like, shape (1,)
            The gain.

        Returns
        -------
        float
        """
        th = finite_array(theta, "theta")
        if th.shape != (1,):
            raise ValueError(f"theta must have shape (1,) (the gain), got shape {th.shape}")
        return float(self.cost(th[0]))


def linear_quadratic_task(**settings: Any) -> LinearQuadraticTask:
    """The LQ test problem with defaults: a stable optimum well inside the search range.

    Defaults a = 1 (open loop marginally stable), b = 0.5, q = 1, r = 0.1, q_N = q,
    γ = 0.95, N = 20, σ = 0.3, s_w = 0.1, μ₀ = 1, s₀ = 0.5. Their k* ≈ −1.51 gives a
    closed loop a + b k* ≈ 0.24.

    Parameters
    ----------
    **settings
        Any field of :class:`LinearQuadraticTask` (``a``, ``b``, ``q``, ``r``,
        ``q_final``, ``discount``, ``n_steps``, ``exploration``, ``noise_std``,
        ``start_mean``, ``start_std``) to override; another name is an error.

    Returns
    -------
    LinearQuadraticTask
    """
    defaults: dict[str, Any] = {
        "a": 1.0,
        "b": 0.5,
        "q": 1.0,
        "r": 0.1,
        "q_final": None,
        "discount": 0.95,
        "n_steps": 20,
        "exploration": 0.3,
        "noise_std": 0.1,
        "start_mean": 1.0,
        "start_std": 0.5,
    }
    unknown = sorted(set(settings) - set(defaults))
    if unknown:
        raise ValueError(f"unknown settings {unknown}; known: {sorted(defaults)}")
    defaults.update(settings)
    return LinearQuadraticTask(**defaults)
