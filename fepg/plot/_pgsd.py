"""Plots of the signed-derivative method: sign-matrix validation and learning curves (§6)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde.checks import count

from ._primitives import _basis_colors

__all__ = ["plot_learning_curves", "plot_sign_validation"]

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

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
    count(bin_size, "bin_size")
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
