"""The pieces :class:`fepg.tasks.SDETask` builds its models from.

The policy's controls and their Jacobian, the control channel ∂F/∂u, the drift, diffusion and
jump amplitude of the model with θ in the state (each path carries its own θ), and the
control cost's accumulators. Each is a small picklable class, so that the models travel to
an executor's workers.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde import JumpDiffusion, PoissonJumps, Step
from fepg.sde.checks import finite_array, nonnegative, output_array, weight_matrix

__all__ = [
    "AugmentedDiffusion",
    "AugmentedDrift",
    "ControlChannel",
    "ControlCostGradient",
    "ControlCostRate",
    "Controls",
    "DriftJacobian",
    "JumpAmplitude",
    "MarkedJumpAmplitude",
    "callable_name",
    "checked_output",
    "control_weight_matrix",
    "exploration_matrix",
]


def checked_output(value: Any, shape: tuple[int, ...], name: str) -> NDArray[np.float64]:
    """O(1) on the hot path: ``value`` itself when it is a float array of ``shape``."""
    if value.__class__ is np.ndarray and value.shape == shape and value.dtype == np.float64:
        return value
    return output_array(value, shape, name, finite=False)


def callable_name(fn: Any) -> str | None:
    if fn is None:
        return None
    name = getattr(fn, "__qualname__", type(fn).__qualname__)
    return f"{getattr(fn, '__module__', '?')}.{name}"


class Controls:
    """π_θ(t, x) and ∂π/∂θ for rows that each carry their θ: z = (x, θ), shape (K, n + P)."""

    def __init__(self, n, n_controls, n_params, features, policy, policy_jacobian) -> None:
        self.n, self.p, self.n_params = n, n_controls, n_params
        self.features, self.policy, self.policy_jacobian = features, policy, policy_jacobian

    def __call__(self, t: float, z: NDArray[np.float64]) -> NDArray[np.float64]:
        """The policy ``simulate`` calls: u (K, p) from the augmented state."""
        return self.control(t, z[:, : self.n], z[:, self.n :])

    def control(self, t, x, theta) -> NDArray[np.float64]:
        k = x.shape[0]
        if self.features is not None:
            phi = checked_output(self.features(t, x), (k, self.p, self.n_params), "features")
            return np.einsum("kpq,kq->kp", phi, theta)
        return checked_output(self.policy(t, x, theta), (k, self.p), "policy")

    def jacobian(self, t, x, theta) -> NDArray[np.float64]:
        """∂π/∂θ, shape (K, p, P)."""
        shape = (x.shape[0], self.p, self.n_params)
        if self.features is not None:
            return checked_output(self.features(t, x), shape, "features")
        return checked_output(self.policy_jacobian(t, x, theta), shape, "policy_jacobian")


class ControlChannel:
    """∂F/∂u, shape (K, n, p): the user's ``control_jacobian``, or, for a drift affine in u,
    the exact differences F(t, x, e_j) − F(t, x, 0) (one batched drift call)."""

    def __init__(self, model: JumpDiffusion, n_controls: int, control_jacobian) -> None:
        self.model, self.p, self.control_jacobian = model, n_controls, control_jacobian

    def __call__(self, t, x, u) -> NDArray[np.float64]:
        k, n = x.shape
        if self.control_jacobian is not None:
            uu = np.zeros((k, self.p)) if u is None else u
            return checked_output(
                self.control_jacobian(t, x, uu), (k, n, self.p), "control_jacobian"
            )
        p = self.p
        xs = np.tile(x, (p + 1, 1))
        us = np.zeros((p + 1, k, p))
        us[np.arange(1, p + 1), :, np.arange(p)] = 1.0
        f = self.model.drift_at(t, xs, us.reshape((p + 1) * k, p)).reshape(p + 1, k, n)
        return np.moveaxis(f[1:] - f[0], 0, 2)


class AugmentedDrift:
    """The augmented drift (F(t, x, u), dθ = 0), shape (K, n + P)."""

    def __init__(self, model: JumpDiffusion, n: int) -> None:
        self.model, self.n = model, n

    def __call__(self, t, z, u) -> NDArray[np.float64]:
        out = np.zeros(z.shape)
        out[:, : self.n] = self.model.drift_at(t, z[:, : self.n], u)
        return out


class AugmentedDiffusion:
    """The augmented noise matrix [C, B L] (zero rows for θ), shape (K, n + P, m + p)."""

    def __init__(self, model: JumpDiffusion, n: int, channel, exploration) -> None:
        self.model, self.n, self.channel, self.exploration = model, n, channel, exploration

    def __call__(self, t, z) -> NDArray[np.float64]:
        n, x = self.n, z[:, : self.n]
        c = self.model.diffusion_matrix(t, x)
        m = c.shape[2]
        extra = 0 if self.exploration is None else self.exploration.shape[1]
        out = np.zeros((z.shape[0], z.shape[1], m + extra))
        out[:, :n, :m] = c
        if extra:
            out[:, :n, m:] = self.channel(t, x, None) @ self.exploration
        return out


class JumpAmplitude:
    """The augmented jump amplitude (no jumps of θ), shape (K, n + P, q)."""

    def __init__(self, jumps: PoissonJumps, n: int, name: str) -> None:
        self.jumps, self.n, self.name = jumps, n, name

    def lifted(self, t, z, marks) -> NDArray[np.float64]:
        k, n, q = z.shape[0], self.n, self.jumps.q
        h = checked_output(self.jumps.jump_sizes(t, z[:, :n], marks), (k, n, q), self.name)
        out = np.zeros((k, z.shape[1], q))
        out[:, :n] = h
        return out

    def __call__(self, t, z) -> NDArray[np.float64]:
        return self.lifted(t, z, None)


class MarkedJumpAmplitude(JumpAmplitude):
    def __call__(self, t, z, marks) -> NDArray[np.float64]:  # type: ignore[override]
        return self.lifted(t, z, marks)


class DriftJacobian:
    """J_θF of the augmented drift, (∂F/∂u)(∂π/∂θ) in the first n rows, shape (K, n + P, P)."""

    def __init__(self, controls: Controls, channel: ControlChannel) -> None:
        self.controls, self.channel = controls, channel

    def __call__(self, t, z, u) -> NDArray[np.float64]:
        n, n_params = self.controls.n, self.controls.n_params
        x, theta = z[:, :n], z[:, n:]
        out = np.zeros((z.shape[0], z.shape[1], n_params))
        out[:, :n] = self.channel(t, x, u) @ self.controls.jacobian(t, x, theta)
        return out


class ControlCostRate:
    """½ u_kᵀ R u_k Δt_k of a step, shape (K,)."""

    def __init__(self, weight: NDArray[np.float64]) -> None:
        self.weight = weight

    def __call__(self, step: Step) -> NDArray[np.float64]:
        return 0.5 * step.dt * np.einsum("kp,pq,kq->k", step.u, self.weight, step.u)


class ControlCostGradient:
    """Δt_k (∂π/∂θ)ᵀ R u_k of a step (the control cost's explicit ∇_θ), shape (K, P)."""

    def __init__(self, controls: Controls, weight: NDArray[np.float64]) -> None:
        self.controls, self.weight = controls, weight

    def __call__(self, step: Step) -> NDArray[np.float64]:
        n = self.controls.n
        jac = self.controls.jacobian(step.t, step.x[:, :n], step.x[:, n:])
        return step.dt * np.einsum("kpq,pr,kr->kq", jac, self.weight, step.u)


def exploration_matrix(value: ArrayLike, p: int) -> NDArray[np.float64] | None:
    """L (p, p) of ε dt = L dW_e from a number σ (σ I), stds (p,) or L itself; None if 0."""
    arr = finite_array(value, "exploration")
    if arr.ndim == 0:
        mat = nonnegative(float(arr), "exploration") * np.eye(p)
    elif arr.shape == (p,):
        if np.any(arr < 0):
            raise ValueError(f"exploration stds must be >= 0, got {arr.tolist()}")
        mat = np.diag(arr)
    elif arr.shape == (p, p):
        mat = arr
    else:
        raise ValueError(
            f"exploration must be a number σ, stds of shape ({p},) or a matrix L of shape "
            f"({p}, {p}) (p = {p} controls), got shape {arr.shape}"
        )
    return mat if np.any(mat) else None


def control_weight_matrix(value: ArrayLike, p: int) -> NDArray[np.float64] | None:
    """R (p, p) from a number r (r I), a diagonal (p,) or R itself; None if 0."""
    arr = finite_array(value, "control_weight")
    if arr.ndim == 0:
        mat = nonnegative(float(arr), "control_weight") * np.eye(p)
    else:
        mat = weight_matrix(arr, p, "control_weight")
    return mat if np.any(mat) else None
