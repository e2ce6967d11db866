"""REINFORCE with Gaussian parameter noise: the PGSD paper's comparator on the arm (§IV-A).

The policy is the linear ``u = θᵀ φ(s, t)`` of :func:`run_online`. As in the
paper ("for algorithms that require a stochastic policy, we added Gaussian
noise to the parameters"), exploration perturbs the *parameters*, once per
episode: episode i runs ``θ_i = θ + σ ε_i``, ``ε_i ~ N(0, I)`` of shape (d, m),
for L steps and costs ``J_i = Σ_{t=0}^{L−1} C(s_{t+1}, u_t)`` with
``C(s, u) = (s − s*)ᵀ Q (s − s*) + uᵀ R u`` (each control is charged the state it
leads to, so the last control counts too). The REINFORCE / likelihood-ratio
estimate of ``∇_θ E_ε[J(θ + σ ε)]`` is

    ĝ = 1/(K σ) Σ_i (J_i − b_i) ε_i,    b_i = mean_{j≠i} J_j  (leave-one-out),

unbiased because b_i does not depend on ε_i (the score of N(θ, σ²I) at θ_i is
ε_i / σ). For a J quadratic in θ the smoothed objective differs from J by a
constant, so ĝ is then unbiased for the exact ∇J(θ) (tested in closed form).
Parameter noise rather than per-step action noise is the paper's choice and
keeps the score's variance independent of the episode length.

:func:`run_reinforce` steps ``θ ← θ − α ĝ`` in two modes:

- ``resets=False`` ("without resets"): every episode starts at the lap start
  ``s0`` at t = 0 and lasts ``episode_steps`` (one lap by default).
- ``resets=True`` ("with resets", the advantage the paper grants REINFORCE: the
  ability to reset to previous states observed along the trajectory): an
  ongoing *nominal* trajectory runs the current θ without parameter noise; at
  update j it is at state ``s_j`` at time ``t_j``, the K perturbed episodes of
  L = ``episode_steps`` steps all restart from ``(s_j, t_j)`` (the reference
  time-shifted to ``t_j``, periodic over the lap), and the nominal trajectory
  advances the same L steps. Every episode of an update sharing its start state
  keeps the baseline meaningful.

In both modes a nominal (noise-free-parameter) rollout runs alongside the K
episodes in the same batched ``system.step`` call; its mean step cost is the
learning curve (``costs``), so an update consumes K + 1 rollouts of L steps.

:func:`run_reinforce_online` is REINFORCE on one ongoing trajectory with no resets
and no simulator at all, the setting of the online PGSD loop: the K episodes of an
update are K consecutive L-step pieces of the single trajectory, each run with its
own perturbed θ_i and starting where the previous one ended. Its learning curve is
the per-step cost of that trajectory, on the same time axis as :func:`run_online`.
The episodes of an update start from different states, so the baseline removes
less of J_i's variance: this is what the resets buy.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._estimators import GradientEstimate
from ._pgsd_loops import LearningRecord, _check_theta
from ._signed import _horizon, _square, step_costs

# == the estimator ===========================================================================


def _positive(value: Any, name: str) -> float:
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return v


def reinforce_estimate(
    costs: ArrayLike, noise: ArrayLike, sigma: float, *, baseline: str = "leave_one_out"
) -> GradientEstimate:
    """REINFORCE gradient from K parameter-noise episodes.

    ``ĝ = 1/(K σ) Σ_i (J_i − b_i) ε_i`` with ``b_i`` the leave-one-out mean of
    the other costs (``baseline="leave_one_out"``), the plain mean including
    J_i (``"mean"``, biased by a factor (K − 1)/K) or zero (``"none"``).

    Parameters
    ----------
    costs : array_like, shape (K,)
        Episode costs J_i, K >= 2.
    noise : array_like, shape (K, ...)
        The standard normal ε_i of ``θ_i = θ + σ ε_i`` (e.g. (K, d, m)).
    sigma : float
        σ > 0.
    baseline : {"leave_one_out", "mean", "none"}

    Returns
    -------
    GradientEstimate
        ``gradient`` and ``stderr`` of shape (P,) (ε flattened, P = d m);
        ``per_sample`` (K, P) the terms ``(J_i − b_i) ε_i / σ``; ``value`` the
        mean cost with its standard error; ``ess`` = K.
    """
    j = np.asarray(costs, dtype=float)
    eps = np.asarray(noise, dtype=float)
    if j.ndim != 1 or j.size < 2:
        raise ValueError(f"costs must have shape (K,) with K >= 2, got shape {j.shape}")
    k = j.size
    if eps.ndim < 2 or eps.shape[0] != k:
        raise ValueError(f"noise must have shape ({k}, ...), got shape {eps.shape}")
    if not (np.all(np.isfinite(j)) and np.all(np.isfinite(eps))):
        raise ValueError("costs or noise contain NaN or inf")
    sig = _positive(sigma, "sigma")
    if baseline == "leave_one_out":
        b = (j.sum() - j) / (k - 1)
    elif baseline == "mean":
        b = np.full(k, j.mean())
    elif baseline == "none":
        b = np.zeros(k)
    else:
        raise ValueError(f"baseline must be 'leave_one_out', 'mean' or 'none', got {baseline!r}")
    per = (j - b)[:, None] * eps.reshape(k, -1) / sig
    return GradientEstimate(
        gradient=per.mean(axis=0),
        stderr=per.std(axis=0, ddof=1) / np.sqrt(k),
        value=float(j.mean()),
        value_stderr=float(j.std(ddof=1) / np.sqrt(k)),
        ess=float(k),
        n_paths=k,
        per_sample=per,
        weights=np.full(k, 1.0 / k),
    )


# == batched rollouts of K policies ==========================================================


def _rollouts(system, features, thetas, s0, t0, n_steps, rng, common_noise):
    """K closed-loop rollouts of ``u = θ_iᵀ φ(s, t)`` in one batched step per time step.

    thetas (K, d, m), s0 (n,) -> states (K, L+1, n), controls (K, L, m), refs (L+1, n).
    """
    k = thetas.shape[0]
    n, m = system.n_states, system.n_controls
    states = np.empty((k, n_steps + 1, n))
    controls = np.empty((k, n_steps, m))
    states[:, 0] = s0
    times = t0 + system.dt * np.arange(n_steps + 1)
    refs = np.asarray(features.targets(times), dtype=float).reshape(n_steps + 1, n)
    for step in range(n_steps):
        t = times[step]
        phi = np.asarray(features(states[:, step], np.full(k, t)), dtype=float)
        controls[:, step] = np.einsum("kd,kdm->km", phi, thetas)
        if common_noise:
            xi = np.tile(rng.standard_normal(system.n_noise), (k, 1))
        else:
            xi = rng.standard_normal((k, system.n_noise))
        states[:, step + 1] = system.step(states[:, step], controls[:, step], xi, t)
        if not np.all(np.isfinite(states[:, step + 1])):
            states[:, step + 1 :] = np.nan
            break
    return states, controls, refs


def _episode_costs(states, controls, refs, Q, R):
    k, steps, m = controls.shape
    n = states.shape[-1]
    c = step_costs(
        states[:, 1:].reshape(-1, n), controls.reshape(-1, m), np.tile(refs[1:], (k, 1)), Q, R
    )
    return c.reshape(k, steps).sum(axis=1)


def _setup(system, features, theta, Q, R, s0):
    n, m = system.n_states, system.n_controls
    s = np.asarray(features.targets(0.0) if s0 is None else s0, dtype=float)
    if s.shape != (n,):
        raise ValueError(f"s0 must have shape ({n},), got shape {s.shape}")
    if not np.all(np.isfinite(s)):
        raise ValueError("s0 contains NaN or inf")
    d = np.asarray(features(s, 0.0)).shape[-1]
    th = _check_theta(theta, d, m)
    _square(Q, n, "Q")
    _square(R, m, "R")
    return th, s


def _learning_args(step_size: Any, sigma: Any, n_episodes: Any) -> tuple[float, int]:
    """Check α >= 0, σ > 0 and K >= 2 of a learning loop; return (σ, K)."""
    if not np.isfinite(step_size) or step_size < 0:
        raise ValueError(f"step_size must be finite and >= 0, got {step_size!r}")
    k = _horizon(n_episodes, "n_episodes")
    if k < 2:
        raise ValueError(f"n_episodes must be >= 2, got {n_episodes!r}")
    return _positive(sigma, "sigma"), k


def reinforce_gradient(
    system: Any,
    features: Any,
    theta: ArrayLike,
    *,
    Q: ArrayLike,
    R: ArrayLike,
    sigma: float,
    n_episodes: int,
    n_steps: int,
    s0: ArrayLike | None = None,
    t0: float = 0.0,
    seed: int | np.random.Generator | None = None,
    common_noise: bool = False,
    baseline: str = "leave_one_out",
) -> GradientEstimate:
    """One REINFORCE estimate: K perturbed episodes of L steps from ``(s0, t0)``.

    Parameters
    ----------
    system : DiscreteSystem
        Anything with ``step(s (K, n), u (K, m), xi (K, n_noise), t)``, ``dt``,
        ``n_states``, ``n_controls``, ``n_noise`` (e.g. :class:`fepg.systems.TwoLinkArm`).
    features : ArmFeatures or object
        ``φ(s (K, n), t (K,)) -> (K, d)`` and ``targets(t (L,)) -> (L, n)``.
    theta : array_like, shape (d, m)
    Q : array_like, shape (n, n) or (n,)
    R : array_like, shape (m, m) or (m,)
    sigma : float
        Parameter-noise standard deviation σ > 0.
    n_episodes : int
        K >= 2.
    n_steps : int
        L, steps per episode.
    s0 : array_like, shape (n,), optional
        Start state; ``features.targets(0)`` by default.
    t0 : float
        Start time (the reference is read at ``t0 + k dt``).
    seed : int or numpy Generator, optional
        Draws ε (K, d, m) first, then the system noise ξ step by step.
    common_noise : bool
        Give all K episodes the same ξ (common random numbers; lower variance,
        not available on a real robot).
    baseline : {"leave_one_out", "mean", "none"}

    Returns
    -------
    GradientEstimate
        See :func:`reinforce_estimate`; ``gradient.reshape(d, m)`` is ĝ.
    """
    th, s = _setup(system, features, theta, Q, R, s0)
    k, steps = _horizon(n_episodes, "n_episodes"), _horizon(n_steps, "n_steps")
    if k < 2:
        raise ValueError(f"n_episodes must be >= 2, got {n_episodes!r}")
    sig = _positive(sigma, "sigma")
    rng = np.random.default_rng(seed)
    eps = rng.standard_normal((k, *th.shape))
    states, controls, refs = _rollouts(
        system, features, th + sig * eps, s, float(t0), steps, rng, common_noise
    )
    if not np.all(np.isfinite(states)):
        raise FloatingPointError("a perturbed episode diverged; lower sigma")
    costs = _episode_costs(states, controls, refs, Q, R)
    return reinforce_estimate(costs, eps, sig, baseline=baseline)


# == the learning loop =======================================================================


@dataclass(frozen=True)
class ReinforceRecord(LearningRecord):
    """What :func:`run_reinforce` produced (a :class:`LearningRecord` plus the episode costs).

    Attributes
    ----------
    costs : ndarray, shape (U,)
        Mean step cost ``C_k = e_kᵀ Q e_k + u_kᵀ R u_k`` (k = 0 .. L − 1, as
        :func:`run_episodic`) of the nominal rollout of θ at each update.
    tracking : ndarray, shape (U,)
        Its state part.
    thetas : ndarray, shape (U+1, d, m)
        θ before each update and after the last.
    states : ndarray, shape (L+1, n)
        The last nominal rollout.
    controls : ndarray, shape (L, m)
    episode_costs : ndarray, shape (U, K)
        J_i of every perturbed episode.
    start_times : ndarray, shape (U,)
        Start time of each update's episodes (all 0 without resets).
    """

    episode_costs: NDArray[np.float64]
    start_times: NDArray[np.float64]


def run_reinforce(
    system: Any,
    features: Any,
    theta0: ArrayLike,
    *,
    Q: ArrayLike,
    R: ArrayLike,
    step_size: float,
    sigma: float,
    n_updates: int,
    n_episodes: int = 10,
    episode_steps: int | None = None,
    resets: bool = False,
    seed: int | np.random.Generator | None = None,
    common_noise: bool = False,
    s0: ArrayLike | None = None,
) -> ReinforceRecord:
    """REINFORCE with a leave-one-out baseline: θ ← θ − α ĝ once per K episodes.

    The reference is the one carried by ``features`` (``targets(t)``), as in
    :func:`run_online`; see the module docstring for the two modes.

    Parameters
    ----------
    system : DiscreteSystem
        E.g. :class:`fepg.systems.TwoLinkArm`.
    features : ArmFeatures or object
        ``φ(s, t)`` batched over rows and ``targets(t)``.
    theta0 : array_like, shape (d, m)
    Q : array_like, shape (n, n) or (n,)
    R : array_like, shape (m, m) or (m,)
    step_size : float
        α >= 0 (ĝ is of a *summed* episode cost, so α scales like 1/L).
    sigma : float
        Parameter-noise σ > 0.
    n_updates : int
        U.
    n_episodes : int
        K >= 2 perturbed episodes per update.
    episode_steps : int, optional
        L; ``features.n_steps`` (one lap) by default.
    resets : bool
        True: episodes restart from the current state of the ongoing nominal
        trajectory at its current (time-shifted) reference time; False: every
        episode starts at ``s0``, t = 0.
    seed : int or numpy Generator, optional
        Per update: ε (K, d, m), then ξ of the K + 1 rollouts step by step.
    common_noise : bool
        All K + 1 rollouts of an update share ξ.
    s0 : array_like, shape (n,), optional
        Lap start; ``features.targets(0)`` by default.

    Returns
    -------
    ReinforceRecord

    Raises
    ------
    FloatingPointError
        If a rollout diverges (lower ``step_size`` or ``sigma``).
    """
    theta, s_start = _setup(system, features, theta0, Q, R, s0)
    sig, k = _learning_args(step_size, sigma, n_episodes)
    n_updates = _horizon(n_updates, "n_updates")
    if episode_steps is None:
        if not hasattr(features, "n_steps"):
            raise TypeError("episode_steps is required for features without n_steps")
        episode_steps = features.n_steps
    steps = _horizon(episode_steps, "episode_steps")
    rng = np.random.default_rng(seed)
    zero_r = np.zeros((system.n_controls, system.n_controls))
    thetas = [theta]
    costs, tracking = np.empty(n_updates), np.empty(n_updates)
    ep_costs, starts = np.empty((n_updates, k)), np.empty(n_updates)
    s, t = s_start, 0.0
    for j in range(n_updates):
        eps = rng.standard_normal((k, *theta.shape))
        batch = np.concatenate([theta[None], theta + sig * eps])
        states, controls, refs = _rollouts(system, features, batch, s, t, steps, rng, common_noise)
        if not np.all(np.isfinite(states)):
            raise FloatingPointError(f"a rollout diverged at update {j}; lower step_size or sigma")
        starts[j] = t
        nominal = (states[0, :-1], controls[0], refs[:-1])
        costs[j] = step_costs(*nominal, Q, R).mean()
        tracking[j] = step_costs(*nominal, Q, zero_r).mean()
        ep_costs[j] = _episode_costs(states[1:], controls[1:], refs, Q, R)
        grad = reinforce_estimate(ep_costs[j], eps, sig).gradient
        theta = theta - step_size * grad.reshape(theta.shape)
        thetas.append(theta)
        if resets:
            s, t = states[0, -1], t + steps * system.dt
    return ReinforceRecord(
        costs, tracking, np.array(thetas), states[0], controls[0], ep_costs, starts
    )


def run_reinforce_online(
    system: Any,
    features: Any,
    theta0: ArrayLike,
    *,
    Q: ArrayLike,
    R: ArrayLike,
    step_size: float,
    sigma: float,
    n_steps: int,
    n_episodes: int = 8,
    episode_steps: int = 50,
    seed: int | np.random.Generator | None = None,
    s0: ArrayLike | None = None,
) -> ReinforceRecord:
    """REINFORCE without resets along one ongoing trajectory (the online PGSD setting).

    The trajectory is cut into episodes of L steps; episode i runs
    ``θ + σ ε_i`` from wherever episode i − 1 ended, and after every K episodes
    ``θ ← θ − α ĝ`` with ĝ from :func:`reinforce_estimate` (leave-one-out
    baseline). Every step is a real step of the one system: nothing is
    restarted or simulated on the side.

    Parameters
    ----------
    system, features, theta0, Q, R, step_size, sigma
        As :func:`run_reinforce`.
    n_steps : int
        Length N of the trajectory (a last, incomplete update is not applied).
    n_episodes : int
        K >= 2 episodes per update.
    episode_steps : int
        L, steps per episode.
    seed : int or numpy Generator, optional
        Per episode: ε_i (d, m), then ξ step by step.
    s0 : array_like, shape (n,), optional
        Initial state; ``features.targets(0)`` by default.

    Returns
    -------
    ReinforceRecord
        ``costs`` and ``tracking`` (N,): per-step cost ``C_k`` of the trajectory
        (k = 0 .. N − 1, the convention of :func:`run_online`); ``thetas``
        (U+1, d, m) the unperturbed θ before each update and after the last;
        ``states`` (N+1, n) and ``controls`` (N, m) the whole trajectory;
        ``episode_costs`` (U, K) the J_i; ``start_times`` (U,) when each
        update's first episode began.

    Raises
    ------
    FloatingPointError
        If the trajectory diverges (lower ``step_size`` or ``sigma``).
    """
    theta, s = _setup(system, features, theta0, Q, R, s0)
    sig, k = _learning_args(step_size, sigma, n_episodes)
    n_total, steps = _horizon(n_steps, "n_steps"), _horizon(episode_steps, "episode_steps")
    rng = np.random.default_rng(seed)
    n, m = system.n_states, system.n_controls
    states, controls = np.empty((n_total + 1, n)), np.empty((n_total, m))
    states[0] = s
    thetas, ep_costs, starts = [theta], [], []
    eps, costs_j = np.empty((k, *theta.shape)), np.empty(k)
    done = 0
    while done < n_total:
        i = (done // steps) % k
        if i == 0:
            starts.append(done * system.dt)
        eps[i] = rng.standard_normal(theta.shape)
        length = min(steps, n_total - done)
        x, u, refs = _rollouts(
            system, features, (theta + sig * eps[i])[None], states[done], done * system.dt,
            length, rng, False,
        )  # fmt: skip
        if not np.all(np.isfinite(x)):
            raise FloatingPointError(
                f"the trajectory diverged in steps {done}..{done + length}; "
                "lower step_size or sigma"
            )
        states[done + 1 : done + length + 1], controls[done : done + length] = x[0, 1:], u[0]
        costs_j[i] = _episode_costs(x, u, refs, Q, R)[0]
        done += length
        if i == k - 1 and length == steps:
            ep_costs.append(costs_j.copy())
            grad = reinforce_estimate(costs_j, eps, sig).gradient
            theta = theta - step_size * grad.reshape(theta.shape)
            thetas.append(theta)
    refs = np.asarray(features.targets(system.dt * np.arange(n_total)), dtype=float)
    zero_r = np.zeros((m, m))
    costs = step_costs(states[:-1], controls, refs, Q, R)
    tracking = step_costs(states[:-1], controls, refs, Q, zero_r)
    return ReinforceRecord(
        costs, tracking, np.array(thetas), states, controls,
        np.array(ep_costs).reshape(-1, k), np.array(starts[: len(ep_costs)]),
    )  # fmt: skip
