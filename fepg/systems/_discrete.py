"""The discrete-time system contract shared by the arm and the car.

A system is ``s_{k+1} = T(s_k, u_k, ξ_k; ρ(t_k))`` with state
``s`` (n), control ``u`` (p), standard normal noise ``ξ`` (m, drawn in numpy and
passed in, so common random numbers work) and known time-varying data ``ρ(t)``
(the car's reference; empty for the arm). It is also the time discretisation
of a continuous-time SDE ``ds = F(s, u; ρ(t)) dt + G(s; ρ(t)) dW`` that
:meth:`DiscreteSystem.sde` exports for :func:`fepg.sde.simulate`; with
``integrator="euler"`` the step *is* Euler–Maruyama with ``ΔW_k = √dt ξ_k``::

    s_{k+1} = s_k + F(s_k, u_k) dt + G(s_k) √dt ξ_k

A user's own model is built with :func:`fepg.systems.casadi_system` (the documented
way); the shipped systems subclass :class:`DiscreteSystem`, build SX expressions and call
:meth:`DiscreteSystem._build` once. Every Function (single point, mapped per batch size,
``mapaccum`` per horizon) is built once per instance and cached.
"""

from __future__ import annotations

from collections import OrderedDict

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde import JumpDiffusion

from ._batch import _CACHE_SIZE, Batched, as_batch, as_sequence

__all__ = ["INTEGRATORS", "DiscreteSystem"]

INTEGRATORS: tuple[str, ...] = ("euler", "semi_implicit")


class DiscreteSystem:
    """Base of the CasADi models: step, rollout, exact Jacobians, SDE.

    Build one from your own CasADi expressions with :func:`fepg.systems.casadi_system`.

    Attributes
    ----------
    n_states, n_controls, n_noise, n_params : int
        n, p, m and the size of ρ(t).
    dt : float
        Step length of the discrete system.
    integrator : str
        ``"euler"`` (explicit; equals :func:`fepg.sde.simulate` with the Euler
        scheme) or ``"semi_implicit"`` (symplectic Euler: velocities first,
        positions with the new velocities).
    step_function : casadi.Function
        ``(s[n], u[p], xi[m], rho[n_params]) -> s_next[n]``, one point.
    jacobian_function : casadi.Function
        ``(s, u, xi, rho) -> (s_next, A = ∂s_next/∂s [n x n], B = ∂s_next/∂u [n x p])``.
    drift_function : casadi.Function
        ``(s, u, rho) -> F[n]``, continuous time.
    diffusion_function : casadi.Function
        ``(s, rho) -> G[n x m]``, continuous time.
    """

    name: str = "system"
    state_names: tuple[str, ...] = ()
    control_names: tuple[str, ...] = ()

    def _build(self, s, u, xi, rho, drift, diffusion, s_next) -> None:
        """Build and cache every Function from SX symbols and expressions."""
        self.n_states, self.n_controls = s.numel(), u.numel()
        self.n_noise, self.n_params = xi.numel(), rho.numel()
        names = ["s", "u", "xi", "rho"]
        self.step_function = ca.Function(
            f"{self.name}_step", [s, u, xi, rho], [s_next], names, ["s_next"]
        )
        self.jacobian_function = ca.Function(
            f"{self.name}_jacobians",
            [s, u, xi, rho],
            [s_next, ca.jacobian(s_next, s), ca.jacobian(s_next, u)],
            names,
            ["s_next", "A", "B"],
        )
        self.drift_function = ca.Function(
            f"{self.name}_drift", [s, u, rho], [drift], ["s", "u", "rho"], ["F"]
        )
        self.diffusion_function = ca.Function(
            f"{self.name}_diffusion", [s, rho], [diffusion], ["s", "rho"], ["G"]
        )
        self._step = Batched(self.step_function)
        self._jac = Batched(self.jacobian_function)
        self._drift = Batched(self.drift_function)
        self._diffusion = Batched(self.diffusion_function)
        self._rollouts: OrderedDict[int, Batched] = OrderedDict()
        self._sde: JumpDiffusion | None = None

    # -- time-varying data --------------------------------------------------------
    def parameters(self, t: ArrayLike) -> NDArray[np.float64]:
        """ρ(t), the time-varying parameters; time-invariant systems return an empty (K, 0) array.

        Parameters
        ----------
        t : array_like, shape (K,)
            Times.

        Returns
        -------
        ndarray, shape (K, n_params)
            ρ(t).
        """
        return np.zeros((np.size(t), 0))

    def _times(self, t: ArrayLike, k: int, name: str = "t") -> NDArray[np.float64]:
        arr = np.asarray(t, dtype=float)
        if arr.ndim == 0:
            if not np.isfinite(arr):
                raise ValueError(f"{name} must be finite, got {float(arr)!r}")
            return np.full(k, float(arr))
        if arr.shape != (k,):
            raise ValueError(f"{name} must be a float or have shape ({k},), got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contains NaN or inf")
        return arr

    def _rho(self, times: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.n_params == 0:
            return np.zeros((1, 0))  # broadcast by map
        return self.parameters(times)

    def _xi(self, xi: ArrayLike | None, k: int) -> NDArray[np.float64]:
        if xi is None:
            return np.zeros((1, self.n_noise))
        return as_batch(xi, self.n_noise, "xi", rows=k)[0]

    # -- noise conventions ----------------------------------------------------------
    def xi_from_dw(self, dW: ArrayLike) -> NDArray[np.float64]:
        """Standard normal step noise ``ξ = ΔW / √dt`` from Brownian increments.

        Parameters
        ----------
        dW : array_like, shape (..., m)
            E.g. ``Paths.dW`` (K, N, m) of a simulation on a grid of step ``dt``.

        Returns
        -------
        ndarray, shape (..., m)
        """
        arr = np.asarray(dW, dtype=float)
        if arr.ndim == 0 or arr.shape[-1] != self.n_noise:
            raise ValueError(f"dW must have shape (..., {self.n_noise}), got shape {arr.shape}")
        return arr / np.sqrt(self.dt)

    # -- evaluation -------------------------------------------------------------------
    def step(
        self, t: ArrayLike, s: ArrayLike, u: ArrayLike, xi: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """One step ``s_{k+1} = T(s_k, u_k, ξ_k; ρ(t_k))`` for a batch (time first, as ``drift``).

        Parameters
        ----------
        t : float or array_like, shape (K,)
            Time of the step (only used by time-varying systems).
        s : array_like, shape (n,) or (K, n)
        u : array_like, shape (p,) or (K, p)
        xi : array_like, shape (K, m), optional
            Standard normal noise; zero when omitted.

        Returns
        -------
        ndarray, shape (K, n), or (n,) when ``s`` was 1-d
        """
        sb, single = as_batch(s, self.n_states, "s")
        k = sb.shape[0]
        ub = as_batch(u, self.n_controls, "u", rows=k)[0]
        out = self._step(k, sb, ub, self._xi(xi, k), self._rho(self._times(t, k)))[0]
        return out[0] if single else out

    def rollout(
        self,
        s0: ArrayLike,
        controls: ArrayLike,
        xi: ArrayLike | None = None,
        t0: ArrayLike = 0.0,
    ) -> NDArray[np.float64]:
        """Open-loop rollout of T steps for K paths, in one CasADi call (``mapaccum``, ``map``).

        Parameters
        ----------
        s0 : array_like, shape (n,) or (K, n)
        controls : array_like, shape (T, p) or (K, T, p)
        xi : array_like, shape (T, m) or (K, T, m), optional
            Standard normal noise of every step; zero when omitted.
        t0 : float or array_like, shape (K,)
            Time of the first step, shared or per path; step k is at ``t0 + k dt``
            (only used by time-varying systems).

        Returns
        -------
        ndarray, shape (K, T+1, n), or (T+1, n) for a single path
            ``s_0 .. s_T``.
        """
        s0b, single0 = as_batch(s0, self.n_states, "s0")
        ub, single_u = as_sequence(controls, self.n_controls, "controls")
        k = max(s0b.shape[0], ub.shape[0])
        n_steps = ub.shape[1]
        for arr, name in ((s0b, "s0"), (ub, "controls")):
            if arr.shape[0] not in (1, k):
                raise ValueError(f"{name} holds {arr.shape[0]} paths, expected 1 or {k}")
        if xi is None:
            xib = np.zeros((1, n_steps, self.n_noise))
        else:
            xib = as_sequence(xi, self.n_noise, "xi", steps=n_steps)[0]
            if xib.shape[0] not in (1, k):
                raise ValueError(f"xi holds {xib.shape[0]} paths, expected 1 or {k}")
            k = max(k, xib.shape[0])
        fold = self._rollouts.get(n_steps)
        if fold is None:
            fold = Batched(self.step_function.mapaccum(f"{self.name}_rollout", n_steps))
            self._rollouts[n_steps] = fold
            if len(self._rollouts) > _CACHE_SIZE:
                self._rollouts.popitem(last=False)
        t0_arr = np.asarray(t0, dtype=float)
        per_path = t0_arr.ndim > 0
        steps = self.dt * np.arange(n_steps)
        if per_path:
            t0_arr = self._times(t0_arr, k, "t0")
        elif not np.isfinite(t0_arr):
            raise ValueError(f"t0 must be finite, got {float(t0_arr)!r}")
        if self.n_params == 0:
            rho_cols = np.zeros((n_steps, 0))
        elif per_path:  # one time grid per path: (K T, n_params), path-major like the controls
            rho_cols = self.parameters((t0_arr[:, None] + steps).ravel())
        else:  # the same rho(t_k) for every path: broadcast by map
            rho_cols = self.parameters(float(t0_arr) + steps)
        args = [
            np.broadcast_to(s0b, (k, self.n_states)).T,
            np.broadcast_to(ub, (k, n_steps, self.n_controls)).reshape(-1, self.n_controls).T,
            # the rows given: a deterministic system has n_noise = 0 columns
            np.broadcast_to(xib, (k, n_steps, self.n_noise)).reshape(k * n_steps, self.n_noise).T,
            rho_cols.T,
        ]
        res = fold.mapped(k)(*args).full()  # (n, K T)
        traj = res.T.reshape(k, n_steps, self.n_states)
        out = np.concatenate([np.broadcast_to(s0b, (k, self.n_states))[:, None], traj], axis=1)
        return out[0] if (single0 and single_u and k == 1) else out

    def jacobians(
        self,
        states: ArrayLike,
        controls: ArrayLike,
        xi: ArrayLike | None = None,
        t0: ArrayLike = 0.0,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Exact one-step Jacobians along a trajectory, in one CasADi call.

        ``A_k = ∂s_{k+1}/∂s_k`` and ``B_k = ∂s_{k+1}/∂u_k``, evaluated at
        ``(s_k, u_k, ξ_k)``.

        Parameters
        ----------
        states : array_like, shape (T, n)
            ``s_0 .. s_{T-1}`` (drop the final state of a rollout).
        controls : array_like, shape (T, p)
        xi : array_like, shape (T, m), optional
            The noise of each step (the Jacobians depend on it when the noise is
            multiplicative); zero when omitted.
        t0 : float or array_like, shape (T,)
            Start time (step k at ``t0 + k dt``) or the time of every step.

        Returns
        -------
        A : ndarray, shape (T, n, n)
        B : ndarray, shape (T, n, p)
        """
        if np.ndim(states) != 2 or np.shape(states)[1] != self.n_states:
            raise ValueError(
                f"states must have shape (T, {self.n_states}), got shape {np.shape(states)}"
            )
        sb = as_batch(states, self.n_states, "states")[0]
        n_steps = sb.shape[0]
        if np.ndim(controls) != 2 or np.shape(controls)[0] != n_steps:
            raise ValueError(
                f"controls must have shape ({n_steps}, {self.n_controls}) to match states "
                f"({n_steps} steps), got shape {np.shape(controls)}; for a rollout of T+1 "
                "states pass states[:-1]"
            )
        ub = as_batch(controls, self.n_controls, "controls", rows=n_steps)[0]
        times = np.asarray(t0, dtype=float)
        if times.ndim == 0:
            times = float(times) + self.dt * np.arange(n_steps)
        times = self._times(times, n_steps)
        _, a, b = self._jac(n_steps, sb, ub, self._xi(xi, n_steps), self._rho(times))
        # a one-column matrix (B for m = 1, A for n = 1) comes back as a vector: (T, n, 1)
        n, m = self.n_states, self.n_controls
        return a.reshape(n_steps, n, n), b.reshape(n_steps, n, m)

    def drift(self, t: float, s: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray:
        """Continuous-time drift F, batched: s (K, n), u (K, p) -> (K, n).

        The drift of :meth:`sde`; inputs are not checked (no conversion, no
        finiteness test), as in the hot loop of :func:`fepg.sde.simulate`.

        Parameters
        ----------
        t : float
            Time, shared by the batch; gives ρ(t) for time-varying systems.
        s : ndarray, shape (K, n)
            States.
        u : ndarray, shape (K, p)
            Controls.

        Returns
        -------
        ndarray, shape (K, n)
            ``F(s, u; ρ(t))``.
        """
        k = s.shape[0]
        return self._drift(k, s, u, self._rho(np.array([t])))[0]

    def diffusion(self, t: float, s: NDArray[np.float64]) -> NDArray[np.float64]:
        """Continuous-time diffusion G, batched: s (K, n) -> (K, n, m).

        The diffusion of :meth:`sde` (``noise="general"``); inputs are not checked.

        Parameters
        ----------
        t : float
            Time, shared by the batch; gives ρ(t) for time-varying systems.
        s : ndarray, shape (K, n)
            States.

        Returns
        -------
        ndarray, shape (K, n, m)
            ``G(s; ρ(t))``, also for m = 1.
        """
        k = s.shape[0]
        g = self._diffusion(k, s, self._rho(np.array([t])))[0]
        return g if g.ndim == 3 else g[:, :, None]  # m = 1 comes back as a vector

    def sde(self) -> JumpDiffusion:
        """The continuous-time model ``ds = F dt + G dW`` for :func:`fepg.sde.simulate`.

        ``drift(t, s, u)`` and ``diffusion(t, s)`` (``noise="general"``, shape
        (K, n, m)) evaluate the mapped CasADi Functions once per step. Simulated
        with ``method="euler"`` on a grid of step ``dt`` and the policy's
        controls, it reproduces :meth:`rollout` with ``xi = xi_from_dw(paths.dW)``
        when ``integrator="euler"``.

        Returns
        -------
        JumpDiffusion
            The model, with controls (``drift(t, s, u)``).
        """
        if self._sde is None:
            self._sde = JumpDiffusion(self.drift, self.diffusion, noise="general", name=self.name)
        return self._sde
