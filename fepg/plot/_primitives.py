"""Plots of movement primitives: rollouts, basis functions, demonstration fits.

>>> import numpy as np
>>> from fepg.primitives import PointAttractor
>>> from fepg.plot import plot_trajectories
>>> dmp = PointAttractor(10, exploration=0.5)
>>> paths = dmp.rollout(np.linspace(0.0, 1.0, 501), 20, seed=0)
>>> fig = plot_trajectories(dmp, paths)  # doctest: +SKIP
>>> fig.savefig("rollouts.png")  # doctest: +SKIP
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.primitives import LimitCycle, MovementPrimitive, PointAttractor
from fepg.sde import Paths

__all__ = ["plot_basis", "plot_demo_fit", "plot_trajectories"]

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

_TWO_PI = 2.0 * np.pi
_PATH_STYLE = {"color": "C0", "lw": 0.7, "alpha": 0.35}
_MEAN_STYLE = {"color": "C3", "lw": 2.2}
_GOAL_STYLE = {"color": "0.3", "lw": 1.0, "ls": "--"}


def _check_primitive(primitive: object) -> None:
    if not isinstance(primitive, (PointAttractor, LimitCycle)):
        raise TypeError(
            f"primitive must be a PointAttractor or a LimitCycle, got {type(primitive).__name__}"
        )


def _wrap_angle(phi: NDArray[np.float64]) -> NDArray[np.float64]:
    """φ mod 2π along the last axis, with NaN before each wrap (no vertical jumps)."""
    wrapped = np.mod(phi, _TWO_PI)
    jumps = np.diff(wrapped, axis=-1) < -np.pi
    out = wrapped.astype(float, copy=True)
    out[..., 1:][jumps] = np.nan
    return out


def _canonical_panels(
    primitive: MovementPrimitive, xc: NDArray[np.float64]
) -> list[tuple[str, list[tuple[str, NDArray[np.float64]]]]]:
    """The canonical panels: (ylabel, [(name, values (K, S)), ...]) each."""
    if isinstance(primitive, LimitCycle):
        return [
            ("phase φ mod 2π", [("φ", xc[:, :, 0])]),
            ("oscillator v", [("v₁", xc[:, :, 1]), ("v₂", xc[:, :, 2])]),
        ]
    return [("phase x", [("x", xc[:, :, 0])])]


def _paths_and_mean(
    ax: Axes,
    t: NDArray[np.float64],
    values: NDArray[np.float64],
    keep: NDArray[np.bool_],
    n_show: int,
    *,
    name: str,
    color: str | None = None,
    wrap: bool = False,
    label: str | None = None,
) -> None:
    """Draw ``n_show`` paths of ``values`` (K, S) thin and the mean over ``keep`` thick."""
    k = values.shape[0]
    mean = values[keep].mean(axis=0) if keep.any() else np.full(values.shape[1], np.nan)
    if wrap:  # wrap after averaging: the mean of the unwrapped phases is the phase of the mean
        values, mean = _wrap_angle(values[:n_show]), _wrap_angle(mean)
    thin = dict(_PATH_STYLE, color=color or _PATH_STYLE["color"])
    thick = dict(_MEAN_STYLE, color=color or _MEAN_STYLE["color"])
    if k > 1:
        for i in range(min(n_show, k)):
            ax.plot(t, values[i], label=f"_path {i}", **thin)
    if label is None:
        label = f"{name}: mean of {int(keep.sum())} paths" if k > 1 else f"{name}: the path"
    ax.plot(t, mean, label=label, **thick)


def plot_trajectories(
    primitive: PointAttractor | LimitCycle,
    paths: Paths,
    *,
    dof: int = 0,
    axes: Sequence[Axes] | None = None,
    max_paths: int = 20,
) -> Figure:
    """Position, velocity and canonical state(s) of rollouts against time, in stacked panels.

    The first ``max_paths`` paths are drawn thin, the mean over all (finite) paths
    thick. Panels, top to bottom: position y (with the goal or anchor dashed),
    velocity ẏ, then the canonical system: the phase x for a
    :class:`~fepg.primitives.PointAttractor`; φ mod 2π and (v₁, v₂) for a
    :class:`~fepg.primitives.LimitCycle`.

    Parameters
    ----------
    primitive : PointAttractor or LimitCycle
        The primitive that produced ``paths`` (it locates y, z and the canonical
        states in the state vector).
    paths : Paths
        Rollouts, ``paths.x`` of shape (K, S, n) with n = ``primitive.n_states``
        and ``paths.t`` of shape (S,), e.g. from ``primitive.rollout(t, K)``.
    dof : int
        Degree of freedom whose y and ẏ are shown, ``0 <= dof < n_dofs``.
    axes : sequence of Axes, optional
        Axes to draw into: 3 for a point attractor, 4 for a limit cycle. A new
        figure with stacked panels sharing the time axis when omitted.
    max_paths : int
        At most this many individual paths are drawn (>= 0); the mean uses all.

    Returns
    -------
    Figure
        The figure holding the panels.

    Notes
    -----
    In each panel the individual paths are the lines labelled ``"_path i"`` (i
    the path index, hidden from legends) and the mean is the last line drawn.
    """
    _check_primitive(primitive)
    x = np.asarray(paths.x)
    if x.ndim != 3 or x.shape[2] != primitive.n_states:
        raise ValueError(
            f"paths.x must have shape (K, S, {primitive.n_states}) for this primitive, "
            f"got {x.shape}"
        )
    if isinstance(dof, bool) or not isinstance(dof, (int, np.integer)):
        raise TypeError(f"dof must be an int, got {dof!r}")
    if not 0 <= dof < primitive.n_dofs:
        raise ValueError(f"dof must be in [0, {primitive.n_dofs}), got {dof}")
    if isinstance(max_paths, bool) or not isinstance(max_paths, (int, np.integer)):
        raise TypeError(f"max_paths must be an int, got {max_paths!r}")
    if max_paths < 0:
        raise ValueError(f"max_paths must be >= 0, got {max_paths}")

    canonical = _canonical_panels(primitive, x[:, :, : primitive.n_canonical])
    n_panels = 2 + len(canonical)
    if axes is None:
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(
            n_panels, 1, sharex=True, figsize=(7.0, 1.9 * n_panels + 0.6), layout="constrained"
        )
    else:
        axes = list(np.ravel(np.asarray(axes, dtype=object)))
        if len(axes) != n_panels:
            raise ValueError(
                f"{type(primitive).__name__} needs {n_panels} axes (position, velocity, "
                f"{len(canonical)} canonical), got {len(axes)}"
            )
        fig = axes[0].figure

    t = np.asarray(paths.t)
    keep = ~paths.nonfinite
    k = x.shape[0]
    n_show = min(max_paths, k)
    y = primitive.positions(paths)[:, :, dof]
    yd = primitive.velocities(paths)[:, :, dof]

    ax_y, ax_v = axes[0], axes[1]
    _paths_and_mean(ax_y, t, y, keep, n_show, name="y")
    goal_name = "anchor" if isinstance(primitive, LimitCycle) else "goal"
    ax_y.axhline(primitive.goal[dof], label=f"{goal_name} g", **_GOAL_STYLE)
    ax_y.set_ylabel(f"position y{_sub(dof)}")
    ax_y.legend(loc="best", fontsize="small", frameon=False)
    shown = f"{n_show} of {k} paths drawn" if k > 1 else "1 path"
    ax_y.set_title(f"{primitive.name}, DOF {dof}: {shown}", fontsize="medium")

    _paths_and_mean(ax_v, t, yd, keep, n_show, name="ẏ")
    ax_v.axhline(0.0, color="0.7", lw=0.6)
    ax_v.set_ylabel(f"velocity ẏ{_sub(dof)}")

    for ax, (ylabel, series) in zip(axes[2:], canonical, strict=True):
        is_phi = ylabel.startswith("phase φ")
        several = len(series) > 1
        for j, (name, values) in enumerate(series):
            color, label = (f"C{j}", name) if several else (None, None)
            _paths_and_mean(
                ax, t, values, keep, n_show, name=name, color=color, wrap=is_phi, label=label
            )
        if is_phi:
            ax.set_ylim(-0.2, _TWO_PI + 0.2)
            ax.set_yticks([0, np.pi, _TWO_PI], ["0", "π", "2π"])
        if several:  # room above the curves for a one-row legend
            lo, hi = ax.get_ylim()
            ax.set_ylim(lo, hi + 0.35 * (hi - lo))
            ax.legend(loc="upper right", fontsize="small", frameon=False, ncols=len(series))
        ax.set_ylabel(ylabel)
    for ax in axes:
        ax.grid(True, lw=0.4, alpha=0.5)
    axes[-1].set_xlabel("time t")
    return fig


def _sub(d: int) -> str:
    """Subscript digits for a DOF index (y₀, y₁, ...)."""
    return str(d).translate(str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉"))


def plot_basis(
    primitive: PointAttractor | LimitCycle,
    t: ArrayLike | None = None,
    *,
    ax: Axes | None = None,
) -> Axes:
    """The normalised basis features Φ along the canonical trajectory.

    For a :class:`~fepg.primitives.PointAttractor` each feature
    ``Φ_i(x) = K_i(x) x / Σ_j K_j(x)`` (what multiplies θ_i in the forcing) is
    drawn against time, along the exact phase ``x(t) = primitive.phase(t)``,
    which is drawn dashed. For a :class:`~fepg.primitives.LimitCycle`,
    ``Φ_i(φ) = K_i(φ) / Σ_j K_j(φ)`` is drawn over φ ∈ [0, 2π), or against
    time along φ = t / τ when ``t`` is given.

    Parameters
    ----------
    primitive : PointAttractor or LimitCycle
        The primitive whose basis is drawn.
    t : array_like, shape (T,), optional
        Times (from the start of the movement). Default: 500 points on [0, τ]
        for a point attractor; for a limit cycle the default is the φ axis.
    ax : Axes, optional
        Axes to draw into; a new figure when omitted.

    Returns
    -------
    Axes
        The axes; lines 0 .. n_basis − 1 are Φ_1 .. Φ_B (a point attractor's
        phase line comes last).
    """
    _check_primitive(primitive)
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(7.0, 3.2), layout="constrained")
    if t is not None:
        t = np.asarray(t, dtype=float)
        if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)):
            raise ValueError(f"t must be a finite 1-d array of >= 2 times, got shape {t.shape}")

    if isinstance(primitive, LimitCycle):
        if t is None:
            axis = np.linspace(0.0, _TWO_PI, 720, endpoint=False)
            phi = axis
            ax.set_xlabel("phase φ")
            ax.set_xticks(np.arange(5) * np.pi / 2, ["0", "π/2", "π", "3π/2", "2π"], minor=False)
            ax.set_xlim(0.0, _TWO_PI)
        else:
            axis, phi = t, t / primitive.tau
            ax.set_xlabel("time t (φ = t / τ)")
        r = primitive.amplitude
        xc = np.column_stack([phi, r * np.cos(phi), r * np.sin(phi)])
        ylabel = "Φᵢ(φ)"
    else:
        axis = np.linspace(0.0, primitive.tau, 500) if t is None else t
        phase = primitive.phase(axis)
        xc = phase[:, None]
        ylabel = "Φᵢ(x(t))"
        ax.set_xlabel("time t")
    features = primitive.features(xc)  # (T, B)
    n_basis = features.shape[1]
    colors = _basis_colors(n_basis)
    for i in range(n_basis):
        ax.plot(axis, features[:, i], color=colors[i], lw=1.4, label=f"_Φ{i + 1}")
    if isinstance(primitive, PointAttractor):
        ax.plot(axis, phase, color="0.35", lw=1.0, ls="--", label="phase x(t)")
        ax.legend(loc="upper right", fontsize="small", frameon=False)
    ax.set_ylabel(ylabel)
    ax.set_ylim(bottom=0.0)
    ax.set_title(f"{primitive.name}: {n_basis} normalised basis features", fontsize="medium")
    ax.grid(True, lw=0.4, alpha=0.5)
    return ax


def _basis_colors(n: int) -> list:
    import matplotlib as mpl

    cmap = mpl.colormaps["viridis"]
    return [cmap(v) for v in np.linspace(0.0, 0.9, n)]


def plot_demo_fit(
    primitive: PointAttractor | LimitCycle,
    t_demo: ArrayLike,
    y_demo: ArrayLike,
    *,
    ax: Axes | None = None,
    method: str = "sri2",
) -> Axes:
    """A demonstration against the primitive's reproduction of it.

    The primitive is expected to have been fitted to the demonstration already
    (``primitive.fit(t_demo, y_demo)``, with the frequency for a limit cycle);
    it is not modified. The reproduction is the noise-free rollout (a copy of
    the primitive with exploration switched off) from ``primitive.reset()`` over
    the demonstration's time span, on a uniform grid of at least 1000 steps,
    drawn against ``t_demo[0] + t``.

    Parameters
    ----------
    primitive : PointAttractor or LimitCycle
        The fitted primitive.
    t_demo : array_like, shape (T,)
        Times of the demonstration (increasing).
    y_demo : array_like, shape (T,) or (T, D)
        Demonstrated positions, D = ``primitive.n_dofs``.
    ax : Axes, optional
        Axes to draw into; a new figure when omitted.
    method : str
        Integration scheme of :func:`fepg.sde.simulate` for the reproduction.

    Returns
    -------
    Axes
        The axes; per DOF d the lines labelled ``"demonstration"`` and
        ``"reproduction"`` (with `` (DOF d)`` appended when D > 1).
    """
    _check_primitive(primitive)
    t_demo = np.asarray(t_demo, dtype=float)
    y_demo = np.asarray(y_demo, dtype=float)
    if t_demo.ndim != 1 or t_demo.size < 2 or not np.all(np.diff(t_demo) > 0):
        raise ValueError(f"t_demo must be an increasing 1-d array, got shape {t_demo.shape}")
    if y_demo.ndim == 1:
        y_demo = y_demo[:, None]
    if y_demo.shape != (t_demo.size, primitive.n_dofs):
        raise ValueError(
            f"y_demo must have shape ({t_demo.size},) or ({t_demo.size}, {primitive.n_dofs}), "
            f"got {y_demo.shape}"
        )
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(7.0, 3.2), layout="constrained")

    quiet = copy.deepcopy(primitive)
    quiet.exploration = None
    grid = np.linspace(0.0, t_demo[-1] - t_demo[0], max(1001, t_demo.size))
    paths = quiet.rollout(grid, 1, method=method)
    y_rep = quiet.positions(paths)[0]  # (S, D)

    many = primitive.n_dofs > 1
    for d in range(primitive.n_dofs):
        suffix = f" (DOF {d})" if many else ""
        color = f"C{d}"
        ax.plot(
            t_demo, y_demo[:, d], color=color, lw=4.0, alpha=0.3, label="demonstration" + suffix
        )
        ax.plot(
            t_demo[0] + paths.t, y_rep[:, d], color=color, lw=1.4, label="reproduction" + suffix
        )
    ax.set_xlabel("time t")
    ax.set_ylabel("position y")
    ax.set_title(f"{primitive.name}: demonstration vs reproduction ({method})", fontsize="medium")
    ax.legend(loc="best", fontsize="small", frameon=False)
    ax.grid(True, lw=0.4, alpha=0.5)
    return ax
