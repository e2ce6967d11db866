"""Shared machinery of movement primitives: the transformation system as a controlled SDE.

For D degrees of freedom sharing one canonical system with c states, the state is

    s = (canonical (c), z_1 .. z_D, y_1 .. y_D),   n = c + 2 D,

and every primitive is the controlled SDE, linear in θ,

    ds = F(s) dt + G(s) (θ dt + L dW),     τ ż_d = α_z (β_z (g_d − y_d) − z_d) + f_d,
                                            τ ẏ_d = z_d,
    f_d = a_d Φ(s)ᵀ θ_d,

with Φ the normalised basis features of the canonical state, a_d a per-DOF
forcing scale and L L^T = Σ the covariance (per unit time) of the parameter-space
exploration ε: ``θ + ε`` enters through the same channel as θ, so the Girsanov
score of the gradient estimators exists.
"""

from __future__ import annotations

import warnings
from abc import abstractmethod
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde import JumpDiffusion, Noise, Paths, SeedLike, simulate
from fepg.sde.checks import count, positive, time_grid

from ._rollout import deterministic_rollouts, filter_rollout

__all__ = ["MovementPrimitive"]

_SIMULATE_KEYWORDS = frozenset(
    {"policy", "accumulate", "chunk_size", "noise", "save_at", "record_noise", "on_nonfinite"}
)


class MovementPrimitive(JumpDiffusion):
    """Base of :class:`PointAttractor` and :class:`LimitCycle`.

    Subclasses define the canonical system (``n_canonical`` states, its drift and
    initial state), the features Φ and the forcing scale ``a``.

    Parameters
    ----------
    n_dofs : int
        Degrees of freedom D sharing the canonical system (>= 1).
    n_basis : int
        Basis functions per DOF; θ has shape (D, n_basis), P = D · n_basis.
    tau : float
        Time constant τ > 0.
    goal, start : float or array_like, shape (D,)
        Goal (or anchor) g and start position y₀; a scalar is used for every DOF.
    alpha_z : float
        Spring-damper gain α_z > 0.
    beta_z : float or None
        Spring-damper gain β_z > 0; None gives α_z / 4 (critically damped).
    exploration : float or array_like, shape (P, P), or None
        Standard deviation σ (Σ = σ² I) or covariance Σ per unit time of the
        parameter noise ε; None or 0 gives a deterministic model (m = 0).
        With exploration the noise is ``"general"`` with C = G L, shape (K, n, P).
    """

    n_canonical: ClassVar[int]

    def __init__(
        self,
        n_dofs: int,
        n_basis: int,
        tau: float,
        goal: ArrayLike,
        start: ArrayLike,
        alpha_z: float,
        beta_z: float | None,
        exploration: float | ArrayLike | None,
    ) -> None:
        self.n_dofs = count(n_dofs, "n_dofs")
        self.n_basis = int(n_basis)
        self._tau = positive(tau, "tau")
        self.alpha_z = positive(alpha_z, "alpha_z")
        self.beta_z = self.alpha_z / 4.0 if beta_z is None else positive(beta_z, "beta_z")
        self._goal = self._dof_vector(goal, "goal")
        self._goal_version, self._linear_key = 0, None  # cache key of the affine drift
        self._start = self._dof_vector(start, "start")
        self._theta = np.zeros((self.n_dofs, self.n_basis))
        self.start_velocity = np.zeros(self.n_dofs)  # ẏ₀ used by reset(); fit sets it
        c, d = self.n_canonical, self.n_dofs
        self.z_index = slice(c, c + d)
        self.y_index = slice(c + d, c + 2 * d)
        super().__init__(
            self._drift, np.zeros((self.n_state, 0)), noise="additive", name=type(self).__name__
        )
        self.exploration = exploration

    # -- sizes and parameters ----------------------------------------------------
    @property
    def n_state(self) -> int:
        """State dimension n = n_canonical + 2 D."""
        return self.n_canonical + 2 * self.n_dofs

    @property
    def n_params(self) -> int:
        """Number of parameters P = D · n_basis."""
        return self.n_dofs * self.n_basis

    def get_params(self) -> NDArray[np.float64]:
        """θ as a flat vector, DOF-major (θ_1, then θ_2, ...).

        Returns
        -------
        ndarray, shape (P,)
            A copy of θ.
        """
        return self._theta.ravel().copy()

    def set_params(self, theta: ArrayLike) -> None:
        """Set θ from a flat vector (or an array of shape (D, n_basis)).

        Parameters
        ----------
        theta : array_like, shape (P,) or (D, n_basis)
            The new parameters, DOF-major.
        """
        arr = np.asarray(theta, dtype=float)
        shapes = ((self.n_params,), (self.n_dofs, self.n_basis))
        if arr.shape not in shapes:
            raise ValueError(
                f"theta must have shape ({self.n_params},) or (n_dofs, n_basis) = "
                f"({self.n_dofs}, {self.n_basis}), got shape {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError("theta contains NaN or inf")
        self._theta = arr.reshape(self.n_dofs, self.n_basis).copy()

    theta = property(get_params, set_params, doc="θ, flat, shape (P,).")

    # -- runtime settings ----------------------------------------------------------
    def _dof_vector(self, value: ArrayLike, name: str) -> NDArray[np.float64]:
        arr = (
            np.broadcast_to(np.asarray(value, dtype=float), (self.n_dofs,))
            if np.ndim(value) == 0
            else np.asarray(value, dtype=float)
        )
        if arr.shape != (self.n_dofs,):
            raise ValueError(
                f"{name} must be a scalar or have shape ({self.n_dofs},) (one per DOF), "
                f"got shape {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contains NaN or inf")
        return arr.copy()

    @property
    def goal(self) -> NDArray[np.float64]:
        """Goal (point attractor) or anchor (limit cycle) g, shape (D,)."""
        return self._goal.copy()

    @goal.setter
    def goal(self, value: ArrayLike) -> None:
        self._set_goal(self._dof_vector(value, "goal"))
        self._check_scale()

    def _set_goal(self, goal: NDArray[np.float64]) -> None:
        self._goal = goal
        self._goal_version += 1

    @property
    def start(self) -> NDArray[np.float64]:
        """Start position y₀, shape (D,)."""
        return self._start.copy()

    @start.setter
    def start(self, value: ArrayLike) -> None:
        self._start = self._dof_vector(value, "start")
        self._check_scale()

    @property
    def tau(self) -> float:
        """Time constant τ > 0 (temporal scaling: the movement takes time ∝ τ)."""
        return self._tau

    @tau.setter
    def tau(self, value: float) -> None:
        self._tau = positive(value, "tau")

    @property
    def exploration(self) -> NDArray[np.float64] | None:
        """Covariance Σ (P, P) per unit time of the parameter noise ε, or None."""
        return None if self._chol is None else self._chol @ self._chol.T

    @exploration.setter
    def exploration(self, value: float | ArrayLike | None) -> None:
        p = self.n_params
        zero = np.ndim(value) == 0 and not isinstance(value, (bool, str, np.bool_)) and value == 0
        if value is None or zero:
            self._chol = None
        elif np.ndim(value) == 0:
            self._chol = np.eye(p) * positive(value, "exploration")
        else:
            cov = np.asarray(value, dtype=float)
            if cov.shape != (p, p):
                raise ValueError(
                    f"exploration must be a std (scalar) or a covariance of shape ({p}, {p}), "
                    f"got shape {cov.shape}"
                )
            if not np.allclose(cov, cov.T) or np.linalg.eigvalsh(cov).min() < -1e-12:
                raise ValueError("exploration covariance must be symmetric positive semi-definite")
            lam, vec = np.linalg.eigh(cov)
            self._chol = vec * np.sqrt(np.clip(lam, 0.0, None))
        if self._chol is None:  # deterministic: no Brownian motion at all (m = 0)
            self.noise, self.diffusion = "additive", np.zeros((self.n_state, 0))
            self.constant_diffusion = self.diffusion
            self._constant_diffusion_t = np.ascontiguousarray(self.diffusion.T)
        else:
            self.noise, self.diffusion, self.constant_diffusion = "general", self._diffusion, None

    # -- subclass interface ---------------------------------------------------------
    @abstractmethod
    def canonical_drift(self, xc: NDArray[np.float64]) -> NDArray[np.float64]:
        """d(canonical)/dt for canonical states.

        Parameters
        ----------
        xc : ndarray, shape (K, c)
            Canonical states.

        Returns
        -------
        ndarray, shape (K, c)
            Their time derivatives.
        """

    @abstractmethod
    def features(self, xc: NDArray[np.float64]) -> NDArray[np.float64]:
        """Φ of the canonical states.

        Parameters
        ----------
        xc : ndarray, shape (K, c)
            Canonical states.

        Returns
        -------
        ndarray, shape (K, n_basis)
            The features.
        """

    @abstractmethod
    def forcing_scale(self) -> NDArray[np.float64]:
        """Per-DOF scale a of the forcing term, shape (D,)."""

    @abstractmethod
    def canonical_initial_state(self) -> NDArray[np.float64]:
        """Initial canonical state, shape (c,)."""

    def _check_scale(self) -> None:
        zero = np.flatnonzero(self.forcing_scale() == 0)
        if zero.size:
            warnings.warn(
                f"{self.name}: the forcing scale of DOF(s) {zero.tolist()} is 0, so θ has no "
                "effect there (with scaling='goal' this happens when goal == start); "
                "use scaling='none' or a fixed amplitude to shape a movement that returns to "
                "its start",
                stacklevel=3,
            )

    # -- the SDE --------------------------------------------------------------------
    def canonical_matrix(self) -> NDArray[np.float64] | None:
        """M with d(canonical)/dt = canonical @ M.T when the canonical system is linear."""
        return None

    def _linear_part(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(Aᵀ, b) with the affine part of F: x @ Aᵀ + b (cached on τ, gains and goal)."""
        key = (self.alpha_z, self.beta_z, self._goal_version, self._canonical_key())
        if self._linear_key != key:
            c, d, n = self.n_canonical, self.n_dofs, self.n_state
            a = np.zeros((n, n))
            canon = self.canonical_matrix()
            if canon is not None:
                a[:c, :c] = canon
            zi, yi = np.arange(c, c + d), np.arange(c + d, c + 2 * d)
            a[zi, zi] = -self.alpha_z / self._tau
            a[zi, yi] = -self.alpha_z * self.beta_z / self._tau
            a[yi, zi] = 1.0 / self._tau
            b = np.zeros(n)
            b[zi] = self.alpha_z * self.beta_z * self._goal / self._tau
            self._linear_key = key
            self._linear = (np.ascontiguousarray(a.T), b, canon is not None)
        return self._linear

    def _states(self, x: NDArray[np.float64], name: str = "x") -> NDArray[np.float64]:
        """x checked in O(1) to be a batch of this primitive's states (K, n)."""
        if not isinstance(x, np.ndarray) or x.ndim != 2 or x.shape[1] != self.n_state:
            raise ValueError(
                f"{name} must be a batch of {self.name} states of shape (K, {self.n_state}), "
                f"got shape {np.shape(x)}"
            )
        return x

    def F(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Passive drift (θ = 0).

        Parameters
        ----------
        x : ndarray, shape (K, n)
            States.

        Returns
        -------
        ndarray, shape (K, n)
            F(x).
        """
        return self._affine_drift(self._states(x), None)

    def _affine_drift(self, x, extra_bias) -> NDArray[np.float64]:
        """x Aᵀ + b (+ extra_bias), with the canonical rows filled in when nonlinear."""
        a_t, b, canonical_linear = self._linear_part()
        out = x @ a_t
        out += b if extra_bias is None else b + extra_bias
        if not canonical_linear:
            c = self.n_canonical
            out[:, :c] = self.canonical_drift(x[:, :c])
        return out

    def G(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """∂drift/∂θ: row z_d holds a_d Φ / τ in the columns of θ_d.

        Parameters
        ----------
        x : ndarray, shape (K, n)
            States.

        Returns
        -------
        ndarray, shape (K, n, P)
            G(x).
        """
        if x.__class__ is not np.ndarray or x.ndim != 2 or x.shape[1] != self.n_state:
            self._states(x)  # raises, naming the shapes
        k = x.shape[0]
        phi = self.features(x[:, : self.n_canonical]) / self._tau
        out = np.zeros((k, self.n_state, self.n_dofs, self.n_basis))
        scale = self.forcing_scale()
        for d in range(self.n_dofs):  # D is small (a few DOFs); paths stay batched
            out[:, self.n_canonical + d, d, :] = scale[d] * phi
        return out.reshape(k, self.n_state, self.n_params)

    def theta_jacobian(
        self, t: float, x: NDArray[np.float64], u: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        """J_θF = G(x), shape (K, n, P): the declared linear structure, for estimators.

        The signature ``(t, x, u)`` is the one the gradient estimators call; the
        drift is linear in θ, so the Jacobian depends on the state only.

        Parameters
        ----------
        t : float
            Time (unused).
        x : ndarray, shape (K, n)
            States.
        u : ndarray, optional
            Controls (unused: a primitive's drift takes no control).

        Returns
        -------
        ndarray, shape (K, n, P)
            ∂F/∂θ: row z_d holds a_d Φ / τ in the columns of θ_d, zeros elsewhere.
        """
        return self.G(x)

    def noise_matrix(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """C = G L, the diffusion of the exploration noise.

        Parameters
        ----------
        x : ndarray, shape (K, n)
            States.

        Returns
        -------
        ndarray, shape (K, n, P), or (n, 0)
            C(x); shape (n, 0) (no noise) without exploration.
        """
        if self._chol is None:
            self._states(x)
            return np.zeros((self.n_state, 0))
        return self.G(x) @ self._chol

    def forcing(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """f_d = a_d Φᵀ θ_d of every DOF.

        Parameters
        ----------
        x : ndarray, shape (K, >= c)
            States (or canonical states).

        Returns
        -------
        ndarray, shape (K, D)
            The forcing terms.
        """
        if np.ndim(x) != 2 or np.shape(x)[1] < self.n_canonical:
            raise ValueError(
                f"x must have shape (K, >= {self.n_canonical}) (states or canonical states), "
                f"got shape {np.shape(x)}"
            )
        phi = self.features(x[:, : self.n_canonical])
        return (phi @ self._theta.T) * self.forcing_scale()

    def _forcing_one(self, xc: NDArray[np.float64]) -> NDArray[np.float64]:
        """The forcing (D,) for a single canonical state xc (c,); subclasses may speed it up."""
        return self.forcing(xc[None, :])[0]

    def _drift(self, t: float, x: NDArray[np.float64]) -> NDArray[np.float64]:
        xc = x[:, : self.n_canonical]
        first = xc[0]
        if x.shape[0] > 1 and (xc == first).all():
            # every path shares the (noise-free) canonical state: the forcing is one row
            a_t, b, canonical_linear = self._linear_part()
            bias = b.copy()
            bias[self.z_index] += self._forcing_one(first) / self._tau
            if canonical_linear:
                out = x @ a_t
                out += bias
                return out
            return self._affine_drift(x, bias - b)
        out = self._affine_drift(x, None)
        out[:, self.z_index] += self.forcing(xc) / self._tau
        return out

    def _diffusion(self, t: float, x: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.noise_matrix(x)

    # -- rollouts without a loop over time steps ----------------------------------------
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

    _LINEAR_NAMES = (
        "_drift", "_diffusion", "_affine_drift", "_linear_part", "F", "G", "noise_matrix",
        "theta_jacobian", "forcing",
    )  # fmt: skip

    @property
    def linear_given_phase(self) -> bool:
        """Whether, given the phase, the transformation system is the linear one of §5.

        True when neither the class nor the instance redefines the drift, the
        diffusion or the declared linear structure (``_LINEAR_NAMES``), the model has
        no jumps and takes no control. The canonical system may be nonlinear (the
        Hopf oscillator of :class:`LimitCycle`): it is autonomous, noise-free and not
        coupled to z and y, so its trajectory is computed once per grid; the features
        and the forcing scale may be redefined too. A subclass that adds a coupling
        term to the drift (obstacle avoidance, a nonlinear spring) is not linear:
        its rollouts run step by step through :func:`fepg.sde.simulate`.
        """
        cls = type(self)
        if any(getattr(cls, n) is not getattr(MovementPrimitive, n) for n in self._LINEAR_NAMES):
            return False
        if getattr(self.drift, "__func__", None) is not MovementPrimitive._drift:
            return False
        if self._chol is not None and (
            getattr(self.diffusion, "__func__", None) is not MovementPrimitive._diffusion
        ):
            return False
        return self.jumps is None and not self.takes_control

    def why_not_filter(self, method: str = "euler", **kwargs) -> str:
        """Why :meth:`rollout` would not use the linear filter ("" when it would).

        The filter gives the Euler scheme's paths of the linear transformation
        system, the whole batch at once. It does not apply to another scheme, a
        primitive that is not :attr:`linear_given_phase` (a redefined, e.g. coupled,
        drift), a ``policy`` (state feedback: the control depends on the path),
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
                f"{self.name} redefines its drift or diffusion (not the linear transformation "
                "system ds = F(s) dt + G(s) (θ dt + L dW) given the phase)"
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
        round-off): one product of cached filter responses (``_rollout``), so that line
        searches and learning curves are cheap. A primitive that is not
        :attr:`linear_given_phase` is simulated step by step, with zero noise.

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
        K at once: given the phase the transformation system

            z_{k+1} = z_k + (Δt_k/τ) (α_z β_z (g − y_k) − α_z z_k + a Φ_kᵀθ_i),
            y_{k+1} = y_k + (Δt_k/τ) z_k

        is linear, so its states are a fixed combination of the cached responses to
        the goal, the start and each basis input, weighted by θ_i: one product for
        all K. θ of the primitive is left unchanged.

        Parameters
        ----------
        t : array_like, shape (N+1,)
            Strictly increasing time grid.
        thetas : array_like, shape (K, P)
            One flat θ per rollout (DOF-major, as :meth:`get_params`), K >= 1.

        Returns
        -------
        ndarray, shape (K, N+1, n)

        Raises
        ------
        ValueError
            For a primitive that is not :attr:`linear_given_phase` (its rollouts of
            different θ cannot share one batch).
        """
        th = np.array(thetas, dtype=float)
        if th.ndim != 2 or th.shape[0] < 1 or th.shape[1] != self.n_params:
            raise ValueError(
                f"thetas must have shape (K, {self.n_params}) (one θ per row, K >= 1), "
                f"got shape {th.shape}"
            )
        if not np.all(np.isfinite(th)):
            raise ValueError("thetas contains NaN or inf")
        if not self.linear_given_phase:
            raise ValueError(
                f"{self.name} is not linear given the phase (it redefines its drift), so "
                "rollouts of different θ cannot be batched; use deterministic_states per θ"
            )
        return deterministic_rollouts(self, t, th)

    def _canonical_key(self) -> tuple:
        """What the canonical trajectory depends on (for the cache)."""
        return (self._tau,)

    # -- convenience ----------------------------------------------------------------
    def reset(self, y0: ArrayLike | None = None, dy0: ArrayLike | None = None) -> NDArray:
        """Initial state s₀, shape (n,); ``y0`` (if given) becomes the new start.

        Parameters
        ----------
        y0 : array_like, shape (D,), optional
            Start position (also used by the (g − y₀) forcing scaling).
        dy0 : array_like, shape (D,), optional
            Start velocity (z₀ = τ ẏ₀); default ``start_velocity`` (zero unless a
            demonstration was fitted).

        Returns
        -------
        ndarray, shape (n,)
            The initial state s₀.
        """
        if y0 is not None:
            self.start = y0
        x0 = np.empty(self.n_state)
        x0[: self.n_canonical] = self.canonical_initial_state()
        v0 = self.start_velocity if dy0 is None else self._dof_vector(dy0, "dy0")
        x0[self.z_index] = self._tau * v0
        x0[self.y_index] = self._start
        return x0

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
        if np.ndim(x) != 3 or np.shape(x)[2] != self.n_state:
            raise ValueError(
                f"paths must hold states of {self.name} (K, S, {self.n_state}), got paths.x of "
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

    # -- imitation --------------------------------------------------------------------
    def _fit_forcing(
        self,
        canonical: NDArray[np.float64],
        y: NDArray[np.float64],
        yd: NDArray[np.float64],
        ydd: NDArray[np.float64],
        regularization: float,
    ) -> None:
        """Ridge regression of θ on the forcing target f = τ²ÿ − α_z(β_z(g − y) − τẏ)."""
        self.start_velocity = yd[0].copy()
        tau = self._tau
        target = tau**2 * ydd - self.alpha_z * (self.beta_z * (self._goal - y) - tau * yd)
        phi = self.features(canonical)  # (T, B)
        scale = self.forcing_scale()
        if np.any(scale == 0):
            raise ValueError(
                f"cannot fit: the forcing scale is 0 for DOF(s) {np.flatnonzero(scale == 0)} "
                "(goal == start with scaling='goal'); use scaling='none' or an amplitude"
            )
        gram = phi.T @ phi
        lam = regularization * max(np.trace(gram) / self.n_basis, np.finfo(float).tiny)
        theta = np.linalg.solve(gram + lam * np.eye(self.n_basis), phi.T @ target) / scale
        self._theta = theta.T.copy()
