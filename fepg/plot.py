"""Matplotlib helpers for movement primitives: rollouts, basis functions, demonstration fits.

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

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.primitives import LimitCycle, MovementPrimitive, PointAttractor
from fepg.sde import Paths

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["plot_basis", "plot_demo_fit", "plot_trajectories"]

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
        Rollouts, ``paths.x`` of shape (K, S, n) with n = ``primitive.n_state``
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
    if x.ndim != 3 or x.shape[2] != primitive.n_state:
        raise ValueError(
            f"paths.x must have shape (K, S, {primitive.n_state}) for this primitive, got {x.shape}"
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


# == PGSD: sign-matrix validation and learning curves (DESIGN.md §6) =========================

if TYPE_CHECKING:
    from fepg.gradients import SignValidation


def _scale_per_horizon(scale: ArrayLike, horizon: int, n: int) -> NDArray[np.float64]:
    """The fitted D of a :class:`SignValidation` as (H, n), whether it is (n,) or (H, n)."""
    d = np.asarray(scale, dtype=float)
    if d.shape == (n,):
        return np.broadcast_to(d, (horizon, n))
    if d.shape == (horizon, n):
        return d
    raise ValueError(f"validation.scale must have shape ({n},) or ({horizon}, {n}), got {d.shape}")


def plot_sign_validation(
    validation: SignValidation,
    jacobians: ArrayLike,
    sign: ArrayLike,
    *,
    t: ArrayLike | None = None,
    axes: Sequence[Axes] | None = None,
    state_names: Sequence[str] | None = None,
    control_names: Sequence[str] | None = None,
    clip: float = 2.0,
) -> Figure:
    """Exact Jacobians against the sign matrix S, and ‖E_{t,h}‖ over time.

    For each control column j one heatmap shows the normalised Jacobians
    ``D⁻¹ J[t, h][:, j] = S[:, j] + E[t, h][:, j]`` (time on x; one row per
    state i and horizon step h, grouped by state), with S's column as a strip
    on its right in the same colours: where the heatmap's colour matches the
    strip, S has the sign (and, near ±1, the size) of the exact derivative.
    A last panel draws ``‖E_{t,h}‖₂`` over t, one line per h, with ε dashed.

    Parameters
    ----------
    validation : SignValidation
        From :func:`fepg.gradients.validate_sign_matrix` on the same Jacobians.
    jacobians : array_like, shape (T, H, n, m)
        ``J[t, h] = ∂s_{t+h+1}/∂u_t``.
    sign : array_like, shape (n, m)
        The sign matrix S.
    t : array_like, shape (T,), optional
        Times of the steps (``arange(T)`` by default).
    axes : sequence of m + 1 Axes, optional
        The m heatmap axes, then the ‖E‖ axes; a new figure when omitted.
    state_names, control_names : sequence of str, optional
        Labels (``s0, s1, ...`` and ``u0, u1, ...`` by default).
    clip : float
        Colour range ``[−clip, clip]`` of the heatmaps (values beyond it saturate).

    Returns
    -------
    Figure
        The heatmap images carry the labels ``"D⁻¹J[:, u_j]"``, the strips
        ``"S[:, u_j]"``, and the norm lines ``"‖E‖ h=k"``.
    """
    import matplotlib.pyplot as plt

    j = np.asarray(jacobians, dtype=float)
    if j.ndim != 4:
        raise ValueError(f"jacobians must have shape (T, H, n, m), got shape {j.shape}")
    n_steps, horizon, n, m = j.shape
    s = np.asarray(sign, dtype=float)
    if s.shape != (n, m):
        raise ValueError(f"sign must have shape ({n}, {m}) to match the Jacobians, got {s.shape}")
    norms = np.asarray(validation.norms, dtype=float)
    if norms.shape != (n_steps, horizon):
        raise ValueError(
            f"validation.norms has shape {norms.shape}; the Jacobians need ({n_steps}, {horizon})"
            " (validate the same Jacobians)"
        )
    d = _scale_per_horizon(validation.scale, horizon, n)  # (H, n)
    tt = np.arange(n_steps, dtype=float) if t is None else np.asarray(t, dtype=float)
    if tt.shape != (n_steps,):
        raise ValueError(f"t must have shape ({n_steps},), got shape {tt.shape}")
    states = list(state_names) if state_names is not None else [f"s{i}" for i in range(n)]
    controls = list(control_names) if control_names is not None else [f"u{k}" for k in range(m)]
    if len(states) != n or len(controls) != m:
        raise ValueError(f"need {n} state names and {m} control names")
    if axes is None:
        fig, axes = plt.subplots(
            m + 1,
            1,
            figsize=(8.0, 2.3 * m + 2.2),
            layout="constrained",
            gridspec_kw={"height_ratios": [1.4] * m + [1.0]},
            sharex=True,
        )
    axes = list(np.ravel(axes))
    if len(axes) != m + 1:
        raise ValueError(f"axes must hold m + 1 = {m + 1} Axes, got {len(axes)}")
    fig = axes[0].figure

    normalised = j / d[None, :, :, None]  # (T, H, n, m): S + E
    half = 0.5 * (tt[1] - tt[0]) if n_steps > 1 else 0.5
    extent = (tt[0] - half, tt[-1] + half, n * horizon, 0)
    image = None
    for col, ax in enumerate(axes[:m]):
        # rows ordered (state i, horizon h): row i * H + h
        grid = normalised[:, :, :, col].transpose(2, 1, 0).reshape(n * horizon, n_steps)
        image = ax.imshow(
            np.ma.masked_invalid(grid),
            aspect="auto",
            interpolation="nearest",
            cmap="RdBu_r",
            vmin=-clip,
            vmax=clip,
            extent=extent,
            label=f"D⁻¹J[:, {controls[col]}]",
        )
        for i in range(1, n):
            ax.axhline(i * horizon, color="k", lw=0.6)
        ax.set_yticks((np.arange(n) + 0.5) * horizon, states)
        ax.set_ylabel(f"∂s/∂{controls[col]}\n(rows: h = 0..{horizon - 1})", fontsize="small")
        ax.set_title(
            f"D⁻¹ ∂s(t+h+1)/∂{controls[col]}(t) over t  vs  S[:, {controls[col]}] (strip)",
            fontsize="medium",
        )
        strip = ax.inset_axes((1.01, 0.0, 0.035, 1.0))
        strip.imshow(
            np.repeat(s[:, col], horizon)[:, None],
            aspect="auto",
            interpolation="nearest",
            cmap="RdBu_r",
            vmin=-clip,
            vmax=clip,
            extent=(0, 1, n * horizon, 0),
            label=f"S[:, {controls[col]}]",
        )
        for i in range(n):
            label = f"{s[i, col]:+.0f}" if s[i, col] != 0 else "0"
            strip.text(0.5, (i + 0.5) * horizon, label, ha="center", va="center")
        strip.set_xticks([])
        strip.set_yticks([])
        strip.set_xlabel("S", fontsize="small")
    if image is not None:
        fig.colorbar(image, ax=list(axes[:m]), label="D⁻¹ J = S + E", shrink=0.9, pad=0.06)

    ax = axes[m]
    colors = _basis_colors(horizon)
    every = max(1, -(-horizon // 6))  # label at most ~6 horizon steps (and the last)
    for h in range(horizon):
        label = f"‖E‖ h={h}" if h % every == 0 or h == horizon - 1 else None
        ax.plot(tt, norms[:, h], color=colors[h], lw=0.9, label=label)
    ax.axhline(
        validation.epsilon, color="0.3", lw=1.0, ls="--", label=f"ε = {validation.epsilon:.3g}"
    )
    ax.set_ylabel("‖E_(t,h)‖₂")
    ax.set_xlabel("time t")
    ax.set_ylim(bottom=0.0)
    ax.set_title(
        f"Theorem 1 residual: median ‖E‖ = {validation.median:.3g}; S's signs right "
        f"{validation.support_sign_fraction:.2f}, S's entry the row's largest "
        f"{validation.sign_fraction:.2f}",
        fontsize="medium",
    )
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="x-small", frameon=False)
    ax.grid(True, lw=0.4, alpha=0.5)
    return fig


def plot_learning_curves(
    records: dict[str, ArrayLike],
    *,
    ax: Axes | None = None,
    bin_size: int = 1,
    dt: float | None = None,
    level: float = 0.95,
    log: bool = True,
) -> Axes:
    """Cost per step (or per bin of steps) of several methods, mean with a t-interval band.

    Parameters
    ----------
    records : dict of str to array_like, shape (K, N) or (N,)
        Per method, the per-step costs of K runs (seeds) over N steps; a 1-d
        array is one run (no band). Methods may have different K, and N.
    ax : Axes, optional
        Axes to draw into; a new figure when omitted.
    bin_size : int
        Average each run over consecutive bins of this many steps first (e.g.
        a lap); a trailing partial bin is dropped.
    dt : float, optional
        Step length: the x axis is then time (bin centres times dt) rather
        than the step index.
    level : float
        Confidence level of the band: the ``level`` t-interval of the mean over
        the K runs, per bin.
    log : bool
        Logarithmic y axis.

    Returns
    -------
    Axes
        One line per method labelled with its name, and its band.
    """
    from scipy import stats

    if not isinstance(records, dict) or not records:
        raise ValueError("records must be a non-empty dict of method name -> costs")
    if isinstance(bin_size, bool) or not isinstance(bin_size, (int, np.integer)) or bin_size < 1:
        raise ValueError(f"bin_size must be an int >= 1, got {bin_size!r}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must lie in (0, 1), got {level!r}")
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(7.0, 3.6), layout="constrained")
    for k, (name, values) in enumerate(records.items()):
        c = np.asarray(values, dtype=float)
        if c.ndim == 1:
            c = c[None]
        if c.ndim != 2 or c.shape[1] < bin_size:
            raise ValueError(
                f"records[{name!r}] must have shape (K, N) or (N,) with N >= bin_size, "
                f"got {np.shape(values)}"
            )
        n_bins = c.shape[1] // bin_size
        binned = c[:, : n_bins * bin_size].reshape(c.shape[0], n_bins, bin_size).mean(-1)
        x = (np.arange(n_bins) + 0.5) * bin_size
        if dt is not None:
            x = x * dt
        mean = np.nanmean(binned, axis=0)
        color = f"C{k % 10}"
        ax.plot(x, mean, color=color, lw=1.6, label=name)
        runs = np.sum(np.isfinite(binned), axis=0)
        if np.any(runs > 1):
            with np.errstate(invalid="ignore", divide="ignore"):
                se = np.nanstd(binned, axis=0, ddof=1) / np.sqrt(runs)
                half = stats.t.ppf(0.5 + level / 2, np.maximum(runs - 1, 1)) * se
            lo, hi = mean - half, mean + half
            if log:
                lo = np.where(lo > 0, lo, mean / 10)
            ax.fill_between(x, lo, hi, color=color, alpha=0.2, lw=0)
    if log:
        ax.set_yscale("log")
    unit = "step" if bin_size == 1 else f"{bin_size} steps"
    ax.set_xlabel("time t" if dt is not None else "step")
    ax.set_ylabel(f"cost per step (mean over {unit})")
    ax.set_title(f"learning curves: mean over runs, {level:.0%} t-interval band", fontsize="medium")
    ax.legend(loc="best", fontsize="small", frameon=False)
    ax.grid(True, which="both", lw=0.4, alpha=0.4)
    return ax


__all__ += ["plot_learning_curves", "plot_sign_validation"]
