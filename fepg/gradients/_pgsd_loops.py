"""PGSD learning loops: receding-horizon online updates and episodic updates.

Both loops take an optional ``control_cost`` (e.g. :class:`ControlCost`: controls out of
range, controls changing too fast). Its gradient w.r.t. each u_t is exact (it needs no
model), so it is added, halved like the quadratic terms of :func:`control_gradients`, to
``∇_{u_t} J`` of either estimator (:class:`SignedDerivative` or :class:`ModelGradient`)::

    G ← G + (1/H) Σ_t φ(s_t, t) (½ ∂c/∂u_t)ᵀ         (masked entries stay zero)

Only the direct dependence of the control cost on u_t is differentiated (as for the
``R u_t`` term of PGSD), not its dependence through later states and the policy.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.systems import multi_step_jacobians

from ._control_costs import ControlCost
from ._signed import (
    ModelGradient,
    SignedDerivative,
    _horizon,
    apply_mask,
    check_mask,
    step_costs,
)

# == learning loops ==========================================================================


@dataclass(frozen=True)
class LearningRecord:
    """What a PGSD / true-gradient run produced.

    Attributes
    ----------
    costs : ndarray, shape (N,)
        Per-step costs C_k (online) or mean step cost per episode (episodic).
    tracking : ndarray, shape (N,)
        The state part ``(s − s*)ᵀ Q (s − s*)`` of the same.
    thetas : ndarray, shape (N+1, d, m)
        θ before each step / episode and after the last.
    states : ndarray, shape (K+1, n)
        The (last) trajectory.
    controls : ndarray, shape (K, m)
    """

    costs: NDArray[np.float64]
    tracking: NDArray[np.float64]
    thetas: NDArray[np.float64]
    states: NDArray[np.float64]
    controls: NDArray[np.float64]

    @property
    def theta(self) -> NDArray[np.float64]:
        """The final θ (d, m)."""
        return self.thetas[-1]


Features = Callable[[NDArray[np.float64], float], NDArray[np.float64]]


def _check_theta(theta0: ArrayLike, d: int, m: int) -> NDArray[np.float64]:
    th = np.array(theta0, dtype=float)
    if th.shape != (d, m):
        raise ValueError(f"theta must have shape (d, m) = ({d}, {m}), got shape {th.shape}")
    if not np.all(np.isfinite(th)):
        raise ValueError("theta contains NaN or inf")
    return th


def _closed_loop_a(system, features, theta, s, a, b, t0):
    """``A_k + B_k θᵀ ∂φ/∂s`` with a constant or (features.state_jacobian_varies) per-step ∂φ/∂s."""
    if getattr(features, "state_jacobian_varies", False):
        times = t0 + system.dt * np.arange(a.shape[0])
        dphi = np.asarray(features.state_jacobian(s, times))  # (T, d, n)
        return a + b @ np.einsum("dm,tdn->tmn", theta, dphi)
    return a + b @ (theta.T @ features.state_jacobian())


def _control_cost_term(control_cost, u, phi, previous, horizon, mask):
    """``(1/H) Σ_t φ_t (½ ∂c/∂u_t)ᵀ`` flattened (d m,), masked."""
    g = 0.5 * control_cost.gradient(u, previous)
    return apply_mask(phi.T @ g / horizon, mask).ravel()


def _window_gradient(
    system, estimator, features, theta, s, u, ref, phi, xi, t0, mask, control_cost=None, prev=None
):
    if isinstance(estimator, SignedDerivative):
        grad = estimator(s, u, ref, phi, mask).gradient
    else:
        a, b = system.jacobians(s[:-1], u, xi, t0)
        if estimator.closed_loop:
            a = _closed_loop_a(system, features, theta, s[:-1], a, b, t0)
        jac = multi_step_jacobians(a, b, estimator.horizon)
        grad = estimator(s, u, ref, phi, jac, mask).gradient
    if control_cost is not None:
        grad = grad + _control_cost_term(control_cost, u, phi, prev, estimator.horizon, mask)
    return grad


def _check_control_cost(control_cost, m):
    if control_cost is None:
        return None
    if not hasattr(control_cost, "gradient") or not hasattr(control_cost, "values"):
        raise TypeError(
            "control_cost must be a ControlCost (with values() and gradient()), got "
            f"{type(control_cost).__name__}"
        )
    if getattr(control_cost, "n_controls", m) != m:
        raise ValueError(
            f"control_cost is for {control_cost.n_controls} controls, the system has {m}"
        )
    return control_cost


def _setup(system, features, theta0, estimator, step_size, s0, mask):
    if not isinstance(estimator, (SignedDerivative, ModelGradient)):
        raise TypeError(
            f"estimator must be a SignedDerivative or ModelGradient, got {type(estimator).__name__}"
        )
    if isinstance(estimator, ModelGradient) and estimator.closed_loop:
        if not hasattr(features, "state_jacobian"):
            raise TypeError("closed_loop ModelGradient needs features with a state_jacobian()")
    if not np.isfinite(step_size) or step_size < 0:
        raise ValueError(f"step_size must be finite and >= 0, got {step_size!r}")
    n, m = system.n_states, system.n_controls
    s = np.asarray(features.targets(0.0) if s0 is None else s0, dtype=float)
    if s.shape != (n,):
        raise ValueError(f"s0 must have shape ({n},), got shape {s.shape}")
    d = np.asarray(features(s, 0.0)).shape[-1]
    theta = apply_mask(_check_theta(theta0, d, m), mask)
    return theta, s, check_mask(mask, theta.shape)


def run_online(
    system: Any,
    features: Any,
    theta0: ArrayLike,
    estimator: SignedDerivative | ModelGradient,
    *,
    step_size: float,
    n_steps: int,
    seed: int | np.random.Generator | None = None,
    exploration: float = 0.0,
    mask: ArrayLike | None = None,
    s0: ArrayLike | None = None,
    control_cost: ControlCost | None = None,
) -> LearningRecord:
    """Receding-horizon PGSD (or true-gradient PG) along one ongoing trajectory.

    At step k: ``u_k = θᵀ φ(s_k, t_k) + exploration · ε_k``, ``s_{k+1} =
    system.step(s_k, u_k, ξ_k, t_k)`` with ``ξ_k ~ N(0, I)`` from numpy; once
    H+1 states exist, θ ← θ − α G on the window ``s_{k+1−H} .. s_{k+1}``
    (Algorithm 1 with the latest H steps), masked entries kept at zero.

    Parameters
    ----------
    system : DiscreteSystem
        E.g. :class:`fepg.systems.TwoLinkArm`.
    features : ArmFeatures or object
        Callable ``φ(s, t) -> (d,)`` with ``targets(t) -> s*`` (n,) (and
        ``state_jacobian()`` (d, n) for a closed-loop :class:`ModelGradient`; with
        ``state_jacobian_varies = True``, e.g. :class:`CarFeatures`,
        ``state_jacobian(states, times)`` (T, d, n) is called per window instead).
    theta0 : array_like, shape (d, m)
    estimator : SignedDerivative or ModelGradient
        Carries S (or uses the system's exact Jacobians), Q, R and H.
    step_size : float
        α.
    n_steps : int
    seed : int or numpy Generator, optional
        Noise of the system (ξ) and of the exploration, drawn in that order per step.
    exploration : float
        Standard deviation of Gaussian noise added to the controls.
    mask : array_like of bool, shape (d, m), optional
    s0 : array_like, shape (n,), optional
        Initial state; the reference's first state by default.
    control_cost : ControlCost, optional
        Extra cost on the controls (range, rate of change); its exact gradient is
        added to the estimator's (module docstring). The window's first control
        has its change measured from the control before the window.

    Returns
    -------
    LearningRecord
        Per-step ``costs`` C_k = e_kᵀ Q e_k + u_kᵀ R u_k (+ the control cost c_k)
        (k = 0 .. n_steps − 1); ``tracking`` is the e_kᵀ Q e_k part.
    """
    theta, s, mk = _setup(system, features, theta0, estimator, step_size, s0, mask)
    cc = _check_control_cost(control_cost, system.n_controls)
    rng = np.random.default_rng(seed)
    h = estimator.horizon
    dt = system.dt
    n_steps = _horizon(n_steps, "n_steps")
    states = np.empty((n_steps + 1, system.n_states))
    refs = np.empty_like(states)
    controls = np.empty((n_steps, system.n_controls))
    phis = np.empty((n_steps, theta.shape[0]))
    xis = np.empty((n_steps, system.n_noise))
    thetas = np.empty((n_steps + 1, *theta.shape))
    states[0], refs[0] = s, features.targets(0.0)
    for k in range(n_steps):
        t = k * dt
        thetas[k] = theta
        phis[k] = features(states[k], t)
        xis[k] = rng.standard_normal(system.n_noise)
        controls[k] = theta.T @ phis[k]
        if exploration > 0:
            controls[k] += exploration * rng.standard_normal(system.n_controls)
        states[k + 1] = system.step(states[k], controls[k], xis[k][None], t)
        refs[k + 1] = features.targets(t + dt)
        if not np.all(np.isfinite(states[k + 1])):
            raise FloatingPointError(f"the state diverged at step {k}; lower step_size")
        if k + 1 >= h:
            w = slice(k + 1 - h, k + 2)
            wu = slice(k + 1 - h, k + 1)
            window = (states[w], controls[wu], refs[w], phis[wu], xis[wu])
            prev = controls[k - h] if k >= h else None
            grad = _window_gradient(
                system, estimator, features, theta, *window, (k + 1 - h) * dt, mk, cc, prev
            )
            theta = apply_mask(theta - step_size * grad.reshape(theta.shape), mk)
    thetas[-1] = theta
    zero_r = np.zeros((system.n_controls, system.n_controls))
    tracking = step_costs(states[:-1], controls, refs[:-1], estimator.Q, zero_r)
    costs = step_costs(states[:-1], controls, refs[:-1], estimator.Q, estimator.R)
    if cc is not None:
        costs = costs + cc.values(controls)
    return LearningRecord(costs, tracking, thetas, states, controls)


def rollout_policy(
    system: Any,
    features: Any,
    theta: ArrayLike,
    n_steps: int,
    *,
    seed: int | np.random.Generator | None = None,
    exploration: float = 0.0,
    s0: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Closed-loop rollout of the fixed linear policy ``u = θᵀ φ(s, t)``.

    Noise is drawn as in :func:`run_online` (ξ_k, then exploration), so the
    same seed gives the same noise as a learning run.

    Returns
    -------
    states : ndarray, shape (n_steps+1, n)
    controls : ndarray, shape (n_steps, m)
    features : ndarray, shape (n_steps, d)
    xi : ndarray, shape (n_steps, n_noise)
    """
    rng = np.random.default_rng(seed)
    th = np.asarray(theta, dtype=float)
    s = np.asarray(features.targets(0.0) if s0 is None else s0, dtype=float)
    states = np.empty((n_steps + 1, s.size))
    states[0] = s
    phis = np.empty((n_steps, th.shape[0]))
    controls = np.empty((n_steps, th.shape[1]))
    xis = np.empty((n_steps, system.n_noise))
    for k in range(n_steps):
        t = k * system.dt
        phis[k] = features(states[k], t)
        xis[k] = rng.standard_normal(system.n_noise)
        controls[k] = th.T @ phis[k]
        if exploration > 0:
            controls[k] += exploration * rng.standard_normal(th.shape[1])
        states[k + 1] = system.step(states[k], controls[k], xis[k][None], t)
    return states, controls, phis, xis


def run_episodic(
    system: Any,
    features: Any,
    theta0: ArrayLike,
    estimator: SignedDerivative | ModelGradient,
    *,
    step_size: float,
    n_episodes: int,
    n_steps: int,
    seed: int | np.random.Generator | None = None,
    exploration: float = 0.0,
    mask: ArrayLike | None = None,
    s0: ArrayLike | None = None,
    control_cost: ControlCost | None = None,
) -> LearningRecord:
    """Episodic PGSD: roll out a whole trajectory with θ fixed, then one update.

    The gradient of an episode is :func:`policy_gradient` over the full
    trajectory (horizon sums truncated at its end).

    Parameters
    ----------
    n_episodes : int
    n_steps : int
        Steps per episode.
    Others
        As :func:`run_online` (``control_cost``: over the whole episode, u_0 without
        a change term).

    Returns
    -------
    LearningRecord
        ``costs`` (n_episodes,): mean step cost of each episode (with the control
        cost); ``states`` and ``controls`` of the last episode.
    """
    theta, s_init, mk = _setup(system, features, theta0, estimator, step_size, s0, mask)
    cc = _check_control_cost(control_cost, system.n_controls)
    rng = np.random.default_rng(seed)
    n_episodes, n_steps = _horizon(n_episodes, "n_episodes"), _horizon(n_steps, "n_steps")
    times = system.dt * np.arange(n_steps + 1)
    refs = np.asarray(features.targets(times))
    thetas = [theta]
    costs, tracking = np.empty(n_episodes), np.empty(n_episodes)
    zero_r = np.zeros((system.n_controls, system.n_controls))
    for e in range(n_episodes):
        states, controls, phis, xis = rollout_policy(
            system, features, theta, n_steps, seed=rng, exploration=exploration, s0=s_init
        )
        if not np.all(np.isfinite(states)):
            raise FloatingPointError(f"the state diverged in episode {e}; lower step_size")
        costs[e] = step_costs(states[:-1], controls, refs[:-1], estimator.Q, estimator.R).mean()
        if cc is not None:
            costs[e] += cc.values(controls).mean()
        tracking[e] = step_costs(states[:-1], controls, refs[:-1], estimator.Q, zero_r).mean()
        grad = _window_gradient(
            system, estimator, features, theta, states, controls, refs, phis, xis, 0.0, mk, cc
        )
        theta = apply_mask(theta - step_size * grad.reshape(theta.shape), mk)
        thetas.append(theta)
    return LearningRecord(costs, tracking, np.array(thetas), states, controls)
