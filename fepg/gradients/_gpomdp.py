r"""GPOMDP / the policy-gradient theorem: each step's score weighted by the costs to come.

From per-step costs c_{i,t} (K, N) and per-step scores s_{i,t} = ∇_θ log π(u_t | s_t)
(K, N, P) of K rollouts::

    G_{i,t} = Σ_{t′ ≥ t} c_{i,t′}                       (costs to come)
    ĝ       = mean_i Σ_t s_{i,t} (G_{i,t} − b_{i,t})

Past costs are dropped because E[s_t | s_0..s_t, u_0..u_{t−1}] = 0 makes them
contribute nothing but variance (REINFORCE keeps them). With discounted step costs
(γ^t included in c_t) this estimates the gradient of the discounted objective; the
terminal cost belongs to the last step (the step whose control it depends on).
Step costs are indexed by the control they charge (CONTRIBUTING.md): c_t may depend
on s_t and u_t and on nothing later.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from fepg.sde.checks import finite_array

from ._estimators import GradientEstimate

__all__ = ["GPOMDP", "GPOMDP_BASELINES"]

GPOMDP_BASELINES: tuple[str, ...] = ("leave_one_out", "optimal", "none")
"""The per-time-step baselines of :class:`GPOMDP`."""


@dataclass(frozen=True)
class GPOMDP:
    """The policy-gradient-theorem estimator with a per-time-step baseline b_t.

    Parameters
    ----------
    baseline : {"leave_one_out", "optimal", "none"}
        ``"leave_one_out"`` (default): b_{i,t} = mean_{j≠i} G_{j,t}, the other
        rollouts' costs to come at step t. It does not depend on rollout i, so the
        estimator stays *exactly* unbiased. ``"optimal"``: the variance-optimal
        per-step, per-parameter baseline b_{t,p} = E[s_{t,p} Y_p] / E[s_{t,p}²] with
        Y_p = Σ_τ s_{τ,p} G_τ, estimated leave-one-out (b_{i,t,p} from the other K − 1
        rollouts), so it too is *exactly* unbiased. It minimises
        Var(Σ_t s_{t,p}(G_t − b_{t,p})) jointly over all b_{t,p}, because scores of
        different steps are uncorrelated (E[s_t s_τ] = 0 for t ≠ τ), so the normal
        equations decouple. (Estimated from the whole batch instead, each of the N·P baselines
        correlates with the term it is subtracted from: a bias that grows with N·P/K,
        measured in benchmarks/README.md.) ``"none"``: b = 0.
    """

    baseline: Literal["leave_one_out", "optimal", "none"] = "leave_one_out"

    def __post_init__(self) -> None:
        if self.baseline not in GPOMDP_BASELINES:
            raise ValueError(f"baseline must be one of {GPOMDP_BASELINES}, got {self.baseline!r}")

    def __call__(self, step_costs: ArrayLike, step_scores: ArrayLike) -> GradientEstimate:
        """Estimate ∇J from per-step costs and per-step scores of K rollouts.

        Parameters
        ----------
        step_costs : array_like, shape (K, N)
            c_{i,t}, discounted if the objective is, K >= 2, finite.
        step_scores : array_like, shape (K, N, P)
            s_{i,t} = ∇_θ log π(u_t | s_t) of each step, finite.

        Returns
        -------
        GradientEstimate
            ``per_sample`` (K, P) the terms Σ_t s_{i,t}(G_{i,t} − b_{i,t}),
            ``gradient`` their mean, ``stderr`` their standard error (ddof = 1),
            ``value`` the mean total cost G_{i,0}, equal weights, ``ess`` = K.

        Raises
        ------
        ValueError
            If the shapes disagree, K < 2 or an input holds NaN or inf.
        """
        c = finite_array(step_costs, "step_costs")
        s = finite_array(step_scores, "step_scores")
        if c.ndim != 2 or c.shape[0] < 2 or c.shape[1] < 1:
            raise ValueError(f"step_costs must have shape (K, N) with K >= 2, got {c.shape}")
        k, n = c.shape
        if s.ndim != 3 or s.shape[:2] != (k, n) or s.shape[2] < 1:
            raise ValueError(f"step_scores must have shape ({k}, {n}, P), got {s.shape}")
        to_come = np.cumsum(c[:, ::-1], axis=1)[:, ::-1]  # G_{i,t}, (K, N)
        if self.baseline == "none":
            b = np.zeros((k, n, 1))
        elif self.baseline == "leave_one_out":
            b = ((to_come.sum(0) - to_come) / (k - 1))[:, :, None]
        else:
            y = np.einsum("itp,it->ip", s, to_come)  # Y_{i,p}
            own_num = s * y[:, None, :]  # rollout i's share of Σ_i s_{i,t,p} Y_{i,p}
            own_den = s**2
            num = own_num.sum(0) - own_num  # leave-one-out, (K, N, P)
            den = own_den.sum(0) - own_den
            b = np.divide(num, den, out=np.zeros_like(num), where=den > 0)
        terms = np.einsum("itp,itp->ip", s, to_come[:, :, None] - b)
        total = to_come[:, 0]
        return GradientEstimate(
            gradient=terms.mean(0),
            stderr=terms.std(0, ddof=1) / np.sqrt(k),
            value=float(total.mean()),
            value_stderr=float(total.std(ddof=1) / np.sqrt(k)),
            ess=float(k),
            n_paths=k,
            per_sample=terms,
            weights=np.full(k, 1.0 / k),
        )
