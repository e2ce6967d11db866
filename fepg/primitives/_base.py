"""The movement primitive as a controlled SDE: its transformation system, drift and noise.

For D degrees of freedom sharing one canonical system with c states, the state is

    s = (canonical (c), z_1 .. z_D, y_1 .. y_D),   n = c + 2 D,

and every primitive is the controlled SDE, linear in θ,

    ds = F(s) dt + G(s) (θ dt + L dW),     τ ż_d = α_z (β_z (g_d − y_d) − z_d) + f_d + τ² C_d,
                                            τ ẏ_d = z_d,
    f_d = a_d Φ(s)ᵀ θ_d,

with Φ the normalised basis features of the canonical state, a_d a per-DOF
forcing scale, C the sum of the coupling terms' accelerations (none by default) and
L L^T = Σ the covariance (per unit time) of the parameter-space exploration ε: ``θ + ε``
enters through the same channel as θ, so the Girsanov score of the gradient estimators
exists.

What a subclass may redefine is the model's *declared* parts: the canonical system
(``canonical_drift``, ``canonical_matrix``, ``canonical_initial_state``), the features Φ
and the forcing scale a; every code path (the linear filter, ``simulate``, the scores)
computes from them. The SDE built from those parts (``F``, ``G``, the drift, the noise)
is fixed: redefining it is refused when the class is created, and assigning it on an
instance is refused too. An extra acceleration is a coupling term.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Iterable
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde import JumpDiffusion

from ._coupling import CouplingTerm
from ._settings import PrimitiveSettings
from ._simulation import PrimitiveSimulation

__all__ = ["MovementPrimitive"]

_FIXED = frozenset(
    {
        "F", "G", "theta_jacobian", "noise_matrix", "forcing", "drift_given", "drift",
        "diffusion", "drift_at", "diffusion_at", "diffusion_matrix", "apply_diffusion",
        "linear_given_phase", "rollout", "deterministic_states", "deterministic_states_batch",
        "canonical_trajectory", "why_not_filter", "_drift", "_diffusion", "_affine_drift",
        "_linear_part", "_coupling_rows",
    }
)  # fmt: skip
"""Members computed from the declared parts on every code path: not redefinable."""

_CANONICAL = ("canonical_drift", "canonical_matrix", "phase")
"""Descriptions of one canonical system: a subclass redefines all that its base specialises."""

_PHASE_PARTS = frozenset(
    {"canonical_drift", "canonical_matrix", "canonical_initial_state", "features", "phase"}
)
"""What the cached phase data and affine drift are computed from."""

_MODEL_ATTRIBUTES = frozenset({"drift", "diffusion", "noise", "constant_diffusion", "jumps"})


class MovementPrimitive(PrimitiveSettings, PrimitiveSimulation, JumpDiffusion):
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
    coupling : CouplingTerm or sequence of CouplingTerm, optional
        Accelerations C(y, ẏ) added to the transformation system (e.g.
        :class:`ObstacleAvoidance2D`, :class:`VelocityLimit`); their sum enters every
        rollout. With coupling terms the rollouts are simulated step by step.
    """

    n_canonical: ClassVar[int]
    _phase_cacheable: ClassVar[bool] = True

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        redefined = sorted(_FIXED & set(cls.__dict__))
        if redefined:
            raise TypeError(
                f"{cls.__name__} redefines {', '.join(redefined)}, which MovementPrimitive "
                "computes on every code path (the linear filter, simulate, the Girsanov "
                "scores) from the declared parts; redefine canonical_drift / "
                "canonical_matrix / canonical_initial_state, features or forcing_scale "
                "instead, and add an acceleration with a coupling term (coupling=...)"
            )
        own = set(cls.__dict__)
        if own & set(_CANONICAL):
            missing = [
                name
                for name in _CANONICAL
                if name not in own
                and hasattr(cls, name)
                and getattr(cls, name) is not getattr(MovementPrimitive, name, None)
            ]
            if missing:
                raise TypeError(
                    f"{cls.__name__} redefines {', '.join(sorted(own & set(_CANONICAL)))} but "
                    f"not {', '.join(missing)}, which its base class specialises for its own "
                    "canonical system (the filter and fit would use the base's); redefine "
                    f"{', '.join(missing)} too (canonical_matrix returns None for a nonlinear "
                    "canonical system)"
                )
        if own & _PHASE_PARTS and not cls.__module__.startswith("fepg."):
            # a user's canonical system or features may depend on attributes the caches'
            # keys do not know: recompute the phase (and the affine part) on every call
            cls._phase_cacheable = False
        if (own & {"features", "forcing_scale"}) and "_forcing_one" not in own:
            # the base's one-phase fast forcing hard-codes its own features: fall back to
            # the generic one, which calls the redefined features and scale
            cls._forcing_one = MovementPrimitive._forcing_one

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
        coupling: CouplingTerm | Iterable[CouplingTerm] | None = None,
    ) -> None:
        self._init_settings(n_dofs, n_basis, tau, goal, start, alpha_z, beta_z)
        self._coupling: tuple[CouplingTerm, ...] = ()
        JumpDiffusion.__init__(
            self, self._drift, np.zeros((self.n_states, 0)), noise="additive",
            name=type(self).__name__,
        )  # fmt: skip
        self.exploration = exploration
        self.coupling = coupling
        self._sealed = True

    def __setattr__(self, name: str, value) -> None:
        if name in _FIXED or name in _MODEL_ATTRIBUTES:
            if self.__dict__.get("_sealed", False):
                raise AttributeError(
                    f"{type(self).__name__}.{name} is computed from the primitive's declared "
                    "parts on every code path and cannot be replaced; add an acceleration with "
                    "a coupling term (coupling=...), or subclass and redefine features, "
                    "forcing_scale or the canonical system"
                )
        object.__setattr__(self, name, value)

    def _set_exploration_model(self, chol: NDArray[np.float64] | None) -> None:
        """What the exploration changes in the SDE: the Brownian motion and its matrix."""
        set_ = object.__setattr__  # the model attributes are sealed against users only
        if chol is None:  # deterministic: no Brownian motion at all (m = 0)
            set_(self, "noise", "additive")
            set_(self, "diffusion", np.zeros((self.n_states, 0)))
            set_(self, "constant_diffusion", self.diffusion)
            self._constant_diffusion_t = np.ascontiguousarray(self.diffusion.T)
        else:
            set_(self, "noise", "general")
            set_(self, "diffusion", self._diffusion)
            set_(self, "constant_diffusion", None)

    @property
    def coupling(self) -> tuple[CouplingTerm, ...]:
        """The coupling terms, whose accelerations add up in the transformation system.

        Set it to a term, a sequence of terms or None (no coupling).
        """
        return self._coupling

    @coupling.setter
    def coupling(self, value: CouplingTerm | Iterable[CouplingTerm] | None) -> None:
        if value is None:
            terms: tuple = ()
        elif isinstance(value, CouplingTerm):
            terms = (value,)
        elif isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
            raise TypeError(
                "coupling must be a coupling term (a method acceleration(y, yd) -> (K, D)), "
                f"a sequence of them or None, got {type(value).__name__}"
            )
        else:
            terms = tuple(value)
        for term in terms:
            if not isinstance(term, CouplingTerm):
                raise TypeError(
                    "each coupling term needs a method acceleration(y, yd) -> (K, D); got "
                    f"a {type(term).__name__}"
                )
        self._coupling = terms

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

    # -- the SDE --------------------------------------------------------------------
    def canonical_matrix(self) -> NDArray[np.float64] | None:
        """M with d(canonical)/dt = canonical @ M.T when the canonical system is linear."""
        return None

    def _linear_part(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(Aᵀ, b) with the affine part of F: x @ Aᵀ + b (cached on τ, gains and goal)."""
        key = (self.alpha_z, self.beta_z, self._goal_version, self._canonical_key())
        if self._linear_key != key or not self._phase_cacheable:
            c, d, n = self.n_canonical, self.n_dofs, self.n_states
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
        if not isinstance(x, np.ndarray) or x.ndim != 2 or x.shape[1] != self.n_states:
            raise ValueError(
                f"{name} must be a batch of {self.name} states of shape (K, {self.n_states}), "
                f"got shape {np.shape(x)}"
            )
        return x

    def F(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Passive drift (θ = 0), coupling terms included: the drift is F(x) + G(x) θ.

        Parameters
        ----------
        x : ndarray, shape (K, n)
            States.

        Returns
        -------
        ndarray, shape (K, n)
            F(x).
        """
        out = self._affine_drift(self._states(x), None)
        if self._coupling:
            out[:, self.z_index] += self._coupling_rows(x)
        return out

    def _coupling_rows(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """τ C(y, ẏ): the coupling terms' part of ż, shape (K, D) (ż = τ ÿ)."""
        y, yd = x[:, self.y_index], x[:, self.z_index] / self._tau
        total = np.zeros_like(y)
        for term in self._coupling:  # a few terms; each takes the whole batch
            acc = term.acceleration(y, yd)
            if np.shape(acc) != y.shape:
                raise ValueError(
                    f"{self.name}: coupling term {term!r} returned an acceleration of shape "
                    f"{np.shape(acc)}, expected (K, D) = {y.shape}"
                )
            total += acc
        return self._tau * total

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
        if x.__class__ is not np.ndarray or x.ndim != 2 or x.shape[1] != self.n_states:
            self._states(x)  # raises, naming the shapes
        k = x.shape[0]
        phi = self.features(x[:, : self.n_canonical]) / self._tau
        out = np.zeros((k, self.n_states, self.n_dofs, self.n_basis))
        scale = self.forcing_scale()
        for d in range(self.n_dofs):  # D is small (a few DOFs); paths stay batched
            out[:, self.n_canonical + d, d, :] = scale[d] * phi
        return out.reshape(k, self.n_states, self.n_params)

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
            return np.zeros((self.n_states, 0))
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
            else:
                out = self._affine_drift(x, bias - b)
        else:
            out = self._affine_drift(x, None)
            out[:, self.z_index] += self.forcing(xc) / self._tau
        if self._coupling:
            out[:, self.z_index] += self._coupling_rows(x)
        return out

    def drift_given(
        self, x: NDArray[np.float64], thetas: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """The drift F(x_i) + G(x_i) θ_i with one θ per state, shape (K, n).

        Parameters
        ----------
        x : ndarray, shape (K, n)
            States.
        thetas : ndarray, shape (K, P)
            One flat θ per state (DOF-major).

        Returns
        -------
        ndarray, shape (K, n)
        """
        x = self._states(x)
        k = x.shape[0]
        if np.shape(thetas) != (k, self.n_params):
            raise ValueError(
                f"thetas must have shape (K, P) = ({k}, {self.n_params}), got {np.shape(thetas)}"
            )
        phi = self.features(x[:, : self.n_canonical])  # (K, B)
        forcing = np.einsum("kb,kdb->kd", phi, thetas.reshape(k, self.n_dofs, self.n_basis))
        out = self.F(x)
        out[:, self.z_index] += forcing * self.forcing_scale() / self._tau
        return out

    @property
    def linear_given_phase(self) -> bool:
        """Whether, given the phase, the transformation system is linear (no coupling).

        Declared by the model: True without coupling terms (the primitives' drift takes
        no control and has no jumps). The canonical system may be nonlinear (the Hopf
        oscillator of :class:`LimitCycle`): it is autonomous, noise-free and not coupled
        to z and y, so its trajectory is computed once per grid. Where it is True the
        rollouts are the linear filter's; with coupling terms, ``simulate`` step by step.
        """
        return not self._coupling

    def _diffusion(self, t: float, x: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.noise_matrix(x)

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
        x0 = np.empty(self.n_states)
        x0[: self.n_canonical] = self.canonical_initial_state()
        v0 = self.start_velocity if dy0 is None else self._dof_vector(dy0, "dy0")
        x0[self.z_index] = self._tau * v0
        x0[self.y_index] = self._start
        return x0
