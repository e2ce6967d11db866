"""Matplotlib helpers: movement primitives (rollouts, basis, demonstration fits), PGSD
(sign-matrix validation, learning curves) and one learning run (its learning curve, and
θ₀ against the learned θ on each kind of task, as ``fepg run`` draws them).

Every helper draws into axes it is given (or into a new figure), returns the
figure or the axes, and never calls ``plt.show`` nor chooses a backend: call
``matplotlib.use("Agg")`` yourself for headless use.

>>> import numpy as np
>>> from fepg.primitives import PointAttractor
>>> from fepg.plot import plot_trajectories
>>> dmp = PointAttractor(10, exploration=0.5)
>>> paths = dmp.rollout(np.linspace(0.0, 1.0, 501), 20, seed=0)
>>> fig = plot_trajectories(dmp, paths)  # doctest: +SKIP
>>> fig.savefig("rollouts.png")  # doctest: +SKIP
"""

from ._learning import (
    plot_jump_shifts,
    plot_lq_rollouts,
    plot_metric_curve,
    plot_primitive_rollouts,
    plot_tracking_laps,
)
from ._pgsd import plot_learning_curves, plot_sign_validation
from ._primitives import plot_basis, plot_demo_fit, plot_trajectories

__all__ = [
    "plot_basis",
    "plot_demo_fit",
    "plot_jump_shifts",
    "plot_learning_curves",
    "plot_lq_rollouts",
    "plot_metric_curve",
    "plot_primitive_rollouts",
    "plot_sign_validation",
    "plot_tracking_laps",
    "plot_trajectories",
]
