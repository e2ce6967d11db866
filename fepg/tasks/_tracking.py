"""A tracking problem for a discrete system under a linear policy ``u = θᵀ φ(t, s)``.

:class:`TrackingTask` bundles what the PGSD paper's experiments share: the system,
the feature map (which carries the reference ``targets(t)``), the signed derivative S,
the weights Q and R of the step cost ``C = (s − s*)ᵀ Q (s − s*) + uᵀ R u``, the
horizon H, the PD start θ₀, the mask of free parameters and an optional control
cost. The factories :func:`fepg.tasks.arm_tracking` and :func:`fepg.tasks.car_tracking`
build the two experiments; the learning loops of :mod:`fepg.train` take a task.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.gradients import ModelGradient, SignedDerivative, check_sign_matrix, step_costs
from fepg.sde.checks import (
    boolean_mask,
    count,
    finite,
    finite_array,
    output_array,
    weight_matrix,
)
from fepg.systems import Trajectory, closed_loop_rollout

from ._control_costs import ControlCost

__all__ = ["TrackingTask"]


@dataclass(frozen=True)
class TrackingTask:
    """A reference-tracking problem for the PGSD, true-gradient and REINFORCE loops.

    Parameters
    ----------
    name : str
        Short name (``"arm"``, ``"car"``).
    system : DiscreteSystem
        ``step(t, s, u, xi)``, ``jacobians``, ``dt``, ``n_states`` n, ``n_controls`` m,
        ``n_noise``.
    features : FeatureMap
        ``φ(t, s) -> (d,)`` (batched: t (K,), s (K, n) -> (K, d)), ``targets(t)`` the
        reference s*(t), and ``state_jacobian(t, s)`` ∂φ/∂s for the closed-loop true
        gradient.
    sign : array_like, shape (n, m)
        The signed derivative S (one ±1 per row).
    Q : array_like, shape (n, n) or (n,)
    R : array_like, shape (m, m) or (m,)
    horizon : int
        H >= 1, the steps ahead each control is charged for by PGSD.
    theta0 : array_like, shape (d, m)
        The start of learning (the experiments' PD controller).
    lap_steps : int
        Steps of one lap of the (periodic) reference.
    mask : array_like of bool, shape (d, m), optional
        ``False``: θ entry fixed at zero.
    control_cost : ControlCost, optional
        Extra cost on the controls (range, rate of change).
    feedforward : callable, optional
        ``feedforward(t (N,)) -> (N, m)``: the controls along the reference (for LQR).
    settings : dict
        The factory's arguments, for reports.

    Notes
    -----
    Arrays are checked and converted once, here: ``Q`` and ``R`` are stored as
    square matrices, ``theta0`` is masked.
    """

    name: str
    system: Any
    features: Any
    sign: Any
    Q: Any
    R: Any
    horizon: int
    theta0: Any
    lap_steps: int
    mask: Any = None
    control_cost: ControlCost | None = None
    feedforward: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None
    settings: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for attr in ("step", "jacobians", "dt", "n_states", "n_controls", "n_noise"):
            if not hasattr(self.system, attr):
                raise TypeError(
                    f"system must be a DiscreteSystem (TwoLinkArm, RCCar), got "
                    f"{type(self.system).__name__} without {attr!r}"
                )
        if not (callable(self.features) and callable(getattr(self.features, "targets", None))):
            raise TypeError(
                f"features must be a feature map: callable φ(t, s) with targets(t), got "
                f"{type(self.features).__name__}"
            )
        if self.feedforward is not None and not callable(self.feedforward):
            raise TypeError(
                f"feedforward must be callable t (N,) -> (N, m), got {self.feedforward!r}"
            )
        n, m = self.system.n_states, self.system.n_controls
        set_ = object.__setattr__
        set_(self, "sign", check_sign_matrix(self.sign, n, m))
        set_(self, "Q", weight_matrix(self.Q, n, "Q"))
        set_(self, "R", weight_matrix(self.R, m, "R"))
        set_(self, "horizon", count(self.horizon, "horizon"))
        set_(self, "lap_steps", count(self.lap_steps, "lap_steps"))
        theta = finite_array(self.theta0, "theta0")
        s0 = output_array(self.features.targets(0.0), (n,), "features.targets (at t = 0)")
        # the feature map once, for one state and for a batch of two (K rows in, K rows out)
        phi = output_array(self.features(0.0, s0), ("d",), "features (of one state (n,))")
        d = phi.shape[0]
        output_array(
            self.features(np.zeros(2), np.stack([s0, s0])), (2, d), "features (of K = 2 states)"
        )
        if self.feedforward is not None:
            output_array(self.feedforward(np.zeros(2)), (2, m), "feedforward (of 2 times)")
        if theta.shape != (d, m):
            raise ValueError(f"theta0 must have shape (d, m) = ({d}, {m}), got {theta.shape}")
        mask = boolean_mask(self.mask, theta.shape)
        if mask is not None:
            theta[~mask] = 0.0
        set_(self, "mask", mask)
        set_(self, "theta0", theta)
        if self.control_cost is not None and not isinstance(self.control_cost, ControlCost):
            raise TypeError(
                f"control_cost must be a ControlCost, got {type(self.control_cost).__name__}"
            )
        if self.control_cost is not None and self.control_cost.n_controls != m:
            raise ValueError(
                f"control_cost is for {self.control_cost.n_controls} controls, the system has {m}"
            )

    # -- sizes and the reference ---------------------------------------------------------
    @property
    def s0(self) -> NDArray[np.float64]:
        """The start state (n,): the reference at t = 0."""
        return np.asarray(self.features.targets(0.0), dtype=float)

    @property
    def dt(self) -> float:
        """The system's step."""
        return float(self.system.dt)

    @property
    def theta_shape(self) -> tuple[int, int]:
        """(d, m), the shape of θ."""
        return self.theta0.shape

    def targets(self, n_steps: int, t0: float = 0.0) -> NDArray[np.float64]:
        """The reference s* at ``t0 + k dt``, k = 0 .. n_steps: shape (n_steps+1, n).

        Parameters
        ----------
        n_steps : int
            Number of steps N >= 1.
        t0 : float
            Time of step 0.

        Returns
        -------
        ndarray, shape (N+1, n)
            ``features.targets`` at the N + 1 times.
        """
        times = finite(t0, "t0") + self.dt * np.arange(count(n_steps, "n_steps") + 1)
        shape = (times.size, self.system.n_states)
        return output_array(self.features.targets(times), shape, "features.targets")

    def start_state(self, s0: ArrayLike | None = None) -> NDArray[np.float64]:
        """A start state, checked finite.

        Parameters
        ----------
        s0 : array_like, shape (n,), optional
            The state; :attr:`s0` when None.

        Returns
        -------
        ndarray, shape (n,)
            The start state.
        """
        n = self.system.n_states
        s = self.s0 if s0 is None else finite_array(s0, "s0")
        if s.shape != (n,):
            raise ValueError(f"s0 must have shape ({n},), got shape {s.shape}")
        return s

    def check_theta(self, theta: ArrayLike, name: str = "theta") -> NDArray[np.float64]:
        """θ as a float array of shape (d, m), finite, masked entries zero (a copy).

        Parameters
        ----------
        theta : array_like, shape (d, m)
            The parameters given.
        name : str
            The argument's name, for the error message.

        Returns
        -------
        ndarray, shape (d, m)
            A new float array with the entries outside :attr:`mask` set to zero.

        Raises
        ------
        ValueError
            If the shape is not (d, m) or an entry is NaN or inf.
        """
        th = finite_array(theta, name)
        if th.shape != self.theta_shape:
            raise ValueError(f"{name} must have shape {self.theta_shape}, got shape {th.shape}")
        if self.mask is not None:
            th[~self.mask] = 0.0
        return th

    def fingerprint(self) -> dict:
        """What identifies this task in a checkpoint (:func:`fepg.train.run_online`).

        The feature map is identified by the factory's ``settings`` and by its value
        φ(0, s0) at the start state.

        Returns
        -------
        dict
            JSON-able: the name, the settings, the system's repr, S, Q, R, H, θ₀, the lap,
            the mask, the control cost's repr, s0 and φ(0, s0).
        """
        s0 = self.s0
        return {
            "kind": "TrackingTask",
            "name": self.name,
            "settings": {k: repr(v) for k, v in sorted(self.settings.items())},
            "system": repr(self.system),
            "sign": self.sign.tolist(),
            "Q": self.Q.tolist(),
            "R": self.R.tolist(),
            "horizon": self.horizon,
            "theta0": self.theta0.tolist(),
            "lap_steps": self.lap_steps,
            "mask": None if self.mask is None else self.mask.tolist(),
            "control_cost": repr(self.control_cost),
            "s0": s0.tolist(),
            "phi0": np.asarray(self.features(0.0, s0), dtype=float).tolist(),
        }

    # -- estimators of this task -----------------------------------------------------------
    def signed_derivative(self) -> SignedDerivative:
        """PGSD with the task's S, Q, R and H.

        Returns
        -------
        SignedDerivative
            The estimator.
        """
        return SignedDerivative(self.sign, self.Q, self.R, self.horizon)

    def model_gradient(self, closed_loop: bool = True) -> ModelGradient:
        """The true gradient with the task's Q, R and H (see :class:`ModelGradient`).

        Parameters
        ----------
        closed_loop : bool
            Differentiate through the policy's feedback (else open loop).

        Returns
        -------
        ModelGradient
            The estimator.
        """
        return ModelGradient(self.Q, self.R, self.horizon, closed_loop=closed_loop)

    # -- policies, rollouts and costs --------------------------------------------------------
    def policy(self, theta: ArrayLike) -> Callable[[float, NDArray], NDArray]:
        """The policy ``u = θᵀ φ(t, s)``; θ (d, m) for one, θ (K, d, m) for K policies.

        Parameters
        ----------
        theta : array_like, shape (d, m) or (K, d, m)
            With K parameter sets, the policy takes a batch s (K, n) and gives path i
            the control of θ_i.

        Returns
        -------
        callable
            ``policy(t, s) -> u``.
        """
        th = finite_array(theta, "theta")
        if th.shape[-2:] != self.theta_shape or th.ndim not in (2, 3):
            d, m = self.theta_shape
            raise ValueError(f"theta must have shape ({d}, {m}) or (K, {d}, {m}), got {th.shape}")
        features = self.features
        if th.ndim == 3:
            k = th.shape[0]
            return lambda t, s: np.einsum("kd,kdm->km", features(np.full(k, t), s), th)
        return lambda t, s: features(t, s) @ th

    def rollout(
        self,
        theta: ArrayLike,
        n_steps: int,
        *,
        seed: int | np.random.Generator | np.random.SeedSequence | None = None,
        s0: ArrayLike | None = None,
        t0: float = 0.0,
        exploration: float = 0.0,
    ) -> Trajectory:
        """Closed-loop rollout of the fixed policy θ (:func:`fepg.systems.closed_loop_rollout`).

        Parameters
        ----------
        theta : array_like, shape (d, m)
        n_steps : int
        seed : int, Generator, SeedSequence or None
            ξ then exploration noise, per step (the stream of the learning loops).
        s0 : array_like, shape (n,), optional
            Start state; :attr:`s0` by default.
        t0 : float
            Start time.
        exploration : float
            Standard deviation of Gaussian control noise.

        Returns
        -------
        Trajectory
        """
        th = self.check_theta(theta)
        start = self.start_state(s0)
        return closed_loop_rollout(
            self.system, self.policy(th), start, n_steps, seed=seed, t0=t0, exploration=exploration
        )

    def step_costs(
        self, states: ArrayLike, controls: ArrayLike, t0: float = 0.0, *, tracking: bool = False
    ) -> NDArray[np.float64]:
        """Step costs ``C_k = e_kᵀ Q e_k + u_kᵀ R u_k (+ c_k)`` of a trajectory, k = 0 .. N−1.

        Parameters
        ----------
        states : array_like, shape (N+1, n)
        controls : array_like, shape (N, m)
        t0 : float
            Time of ``states[0]`` (the reference is read at ``t0 + k dt``).
        tracking : bool
            Only the state part ``e_kᵀ Q e_k``.

        Returns
        -------
        ndarray, shape (N,)
        """
        s, u = np.asarray(states, dtype=float), np.asarray(controls, dtype=float)
        ref = self.targets(u.shape[0], t0)[:-1]
        if tracking:
            return step_costs(s[:-1], u, ref, self.Q, np.zeros_like(self.R))
        out = step_costs(s[:-1], u, ref, self.Q, self.R)
        if self.control_cost is not None:
            out = out + self.control_cost.values(u)
        return out
