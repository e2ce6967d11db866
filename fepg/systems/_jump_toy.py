"""A one-shot quadruped front-leg "jump" toy, for the PGSD paper's LittleDog H = 1 rule (§IV-C).

The robot stands with its hind feet at the origin and its centre of mass (CoM)
``x0`` ahead of them, body pitch ``p0``, forward velocity ``v``, facing a step of
height ``h``: ``s = (p0, x0, v, h)``. The action u (m) is the *signed* weight
shift along the body axis before the push, negative = backwards, so the CoM
pushes off at ``x = x0 + u`` (the paper's "how far back to shift" is −u). Model
(a rigid body pivoting about the hind feet, gyration radius r):

- the push, plus the forward velocity arrested at the hind feet, gives the body
  a pitch-up rate ``ω0 = ω_push + v / r``;
- gravity's torque ``m g x`` about the hind feet decelerates it (small-angle,
  inertia ``m r²``), so energy balance gives the peak pitch
  ``p_peak = p0 + ω0² r² / (2 g x)`` for ``x > x_min``; with the CoM over or
  behind the hind feet (``x <= x_min``) nothing stops the rotation: ``p_peak = ∞``.

Outcome: **flipped backwards** (+1, :data:`JUMP_FLIPPED`) if ``p_peak > p_flip``;
**fell short** (−1, :data:`JUMP_SHORT`) if the front feet, at reach ℓ, do not
clear the step, ``ℓ sin(min(p_peak, π/2)) < h + clearance``; otherwise
**success** (0, :data:`JUMP_SUCCESS`). Execution noise ``N(0, u_noise²)`` is
added to u.

Why it has PGSD's sign structure: ``∂p_peak/∂u = −ω0² r² / (2 g x²) < 0`` for
every state, so the sign matrix of the pitch with respect to u is S = −1
everywhere, and for each s the successful u form one interval with "fell
short" above it and "flipped" below it. The one-step cost ``(p_peak − p*)²``
with an unknown target p* inside the success band has the signed gradient
``2 (p_peak − p*) S φ(s)``, whose sign alone is known from the outcome; with
H = 1 the PGSD step is the paper's rule (the learner,
:class:`fepg.train.JumpSignRule`, and the task, :func:`fepg.tasks.jump_task`, live above)

    θ ← θ − α φ(s)  (fell short),   θ (success),   θ + α φ(s)  (flipped),

i.e. ``θ ← θ + α o φ(s)`` with the outcome code o. The best u is a smooth,
nonlinear function of s (through ``ω0²`` and ``arcsin``), which the linear
policy ``u = θᵀ φ(s)`` only approximates. With the defaults the noise-free
success band is 0.7–17 cm wide (median 3.3 cm) over the state ranges; not
shifting (u = 0) succeeds on ≈ 23 % of states (the rest fall short); the
least-squares linear fit of the band centres succeeds on ≈ 94 % (with the
execution noise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde.checks import count, finite, nonnegative, positive
from fepg.sde.checks import seed as check_seed

__all__ = ["JUMP_FLIPPED", "JUMP_SHORT", "JUMP_STATE_NAMES", "JUMP_SUCCESS", "JumpToy"]

JUMP_SHORT: int = -1
"""Outcome code: the front feet did not clear the step (pitch too small)."""
JUMP_SUCCESS: int = 0
"""Outcome code: the front feet landed on the step."""
JUMP_FLIPPED: int = 1
"""Outcome code: the robot flipped over backwards (pitch too large)."""

JUMP_STATE_NAMES: tuple[str, ...] = ("pitch", "com_offset", "velocity", "step_height")


def _actions(u: ArrayLike, n: int) -> NDArray[np.float64]:
    """u as (N,): a scalar for every state, or one action per state."""
    arr = np.asarray(u, dtype=float)
    if arr.ndim > 1 or (arr.ndim == 1 and arr.shape[0] != n):
        raise ValueError(f"u must be a float or have shape ({n},), one per state, got {arr.shape}")
    return np.broadcast_to(arr, (n,))


def _gen(seed: int | np.random.Generator | None) -> np.random.Generator:
    return np.random.default_rng(check_seed(seed))


@dataclass(frozen=True)
class JumpToy:
    """The front-leg jump model (see the module docstring).

    Attributes
    ----------
    gyration : float
        r (m), hind feet to CoM / radius of gyration about the hind feet.
    push_rate : float
        ω_push (rad/s), pitch rate the push gives at zero velocity.
    reach : float
        ℓ (m), hind to front feet.
    clearance : float
        Margin (m) the front feet need above the step.
    flip_pitch : float
        p_flip (rad), peak pitch beyond which the robot flips backwards.
    x_min : float
        CoM positions ``x <= x_min`` (m) ahead of the hind feet flip.
    gravity : float
        g (m/s²).
    u_noise : float
        Standard deviation (m) of the execution noise on u.
    pitch_range, com_range, velocity_range, height_range : tuple of float
        Uniform ranges of the sampled states.
    """

    gyration: float = 0.15
    push_rate: float = 3.0
    reach: float = 0.30
    clearance: float = 0.01
    flip_pitch: float = 0.7
    x_min: float = 0.005
    gravity: float = 9.81
    u_noise: float = 0.004
    pitch_range: tuple[float, float] = (-0.05, 0.05)
    com_range: tuple[float, float] = (0.06, 0.12)
    velocity_range: tuple[float, float] = (0.0, 0.3)
    height_range: tuple[float, float] = (0.04, 0.12)

    def __post_init__(self) -> None:
        for name in ("gyration", "push_rate", "reach", "clearance", "flip_pitch", "gravity"):
            positive(getattr(self, name), name)
        nonnegative(self.u_noise, "u_noise")
        finite(self.x_min, "x_min")
        for name in ("pitch_range", "com_range", "velocity_range", "height_range"):
            if np.shape(getattr(self, name)) != (2,):
                raise ValueError(f"{name} must be (lo, hi), got {getattr(self, name)!r}")
            lo, hi = (finite(v, name) for v in getattr(self, name))
            if not lo <= hi:
                raise ValueError(f"{name} must be finite (lo, hi) with lo <= hi, got {(lo, hi)}")
        if self.height_range[1] + self.clearance >= self.reach:
            raise ValueError("the highest step plus clearance must be below the reach")

    # -- states and features -------------------------------------------------------
    @property
    def _ranges(self) -> NDArray[np.float64]:
        return np.array([self.pitch_range, self.com_range, self.velocity_range, self.height_range])

    def sample_states(
        self, n: int, seed: int | np.random.Generator | None = None
    ) -> NDArray[np.float64]:
        """n states drawn uniformly from the ranges: (n, 4) columns :data:`JUMP_STATE_NAMES`.

        Parameters
        ----------
        n : int
            Number of states (>= 1).
        seed : int, Generator or None
            Randomness, through ``numpy.random.default_rng(seed)``.

        Returns
        -------
        ndarray, shape (n, 4)
            Columns ``(p0, x0, v, h)``, each uniform over its ``*_range``.
        """
        count(n, "n")
        r = self._ranges
        return r[:, 0] + (r[:, 1] - r[:, 0]) * _gen(seed).random((int(n), 4))

    def check_states(self, s: ArrayLike) -> tuple[NDArray[np.float64], bool]:
        """States as a checked batch.

        Parameters
        ----------
        s : array_like, shape (4,) or (N, 4)
            States.

        Returns
        -------
        states : ndarray, shape (N, 4)
            The states as floats.
        single : bool
            Whether ``s`` was 1-d.
        """
        sb = np.asarray(s, dtype=float)
        if sb.ndim not in (1, 2) or sb.shape[-1] != 4:
            raise ValueError(f"s must have shape (4,) or (N, 4), got shape {sb.shape}")
        if not np.all(np.isfinite(sb)):
            raise ValueError("s contains NaN or inf")
        return np.atleast_2d(sb), sb.ndim == 1

    def features(self, s: ArrayLike) -> NDArray[np.float64]:
        """φ(s) = (1, each state scaled to [−1, 1] over its range).

        Centred and scaled so one sign step moves u by α times O(1) per
        feature (a constant range maps to 0).

        Parameters
        ----------
        s : array_like, shape (4,) or (N, 4)
            States.

        Returns
        -------
        ndarray, shape (5,) or (N, 5)
            The features.
        """
        sb, single = self.check_states(s)
        r = self._ranges
        half = np.where(r[:, 1] > r[:, 0], (r[:, 1] - r[:, 0]) / 2, 1.0)
        out = np.concatenate([np.ones((sb.shape[0], 1)), (sb - r.mean(axis=1)) / half], axis=1)
        return out[0] if single else out

    @property
    def n_features(self) -> int:
        """d = 5."""
        return 5

    # -- the model ------------------------------------------------------------------
    def peak_pitch(self, s: ArrayLike, u: ArrayLike) -> NDArray[np.float64]:
        """Peak body pitch (rad) of the jump: s (4,)/(N, 4), u scalar/(N,) -> scalar/(N,).

        ``p0 + (ω_push + v/r)² r² / (2 g (x0 + u))``, ``inf`` when
        ``x0 + u <= x_min``. No execution noise is added (see :meth:`outcome`).

        Parameters
        ----------
        s : array_like, shape (N, 4) or (4,)
            States ``(p0, x0, v, h)``.
        u : float or array_like, shape (N,)
            Weight shift (m) per state; a scalar is used for every state.

        Returns
        -------
        ndarray, shape (N,) (a numpy float for a single state)
            Peak pitch (rad), ``inf`` where nothing stops the rotation.
        """
        sb, single = self.check_states(s)
        ub = _actions(u, sb.shape[0])
        if not np.all(np.isfinite(ub)):
            raise ValueError("u contains NaN or inf")
        x = sb[:, 1] + ub
        omega = self.push_rate + sb[:, 2] / self.gyration
        with np.errstate(divide="ignore"):
            rise = (omega * self.gyration) ** 2 / (2 * self.gravity * np.maximum(x, 0.0))
        out = np.where(x > self.x_min, sb[:, 0] + rise, np.inf)
        return out[0] if single else out

    def outcome(
        self, s: ArrayLike, u: ArrayLike, seed: int | np.random.Generator | None = None
    ) -> NDArray[np.int64]:
        """Outcome codes (−1 short, 0 success, +1 flipped): s (N, 4), u (N,) -> (N,) int.

        ``u`` gets the execution noise ``N(0, u_noise²)`` from ``seed`` first
        (none when ``u_noise = 0``); a single state gives a numpy integer.

        Parameters
        ----------
        s : array_like, shape (N, 4) or (4,)
            States ``(p0, x0, v, h)``.
        u : float or array_like, shape (N,)
            Commanded weight shift (m) per state; a scalar is used for every state.
        seed : int, Generator or None
            Randomness of the execution noise, through ``numpy.random.default_rng``.

        Returns
        -------
        ndarray of int, shape (N,)
            :data:`JUMP_FLIPPED` (+1) where the peak pitch exceeds ``flip_pitch``,
            else :data:`JUMP_SHORT` (−1) where ``reach · sin(min(p_peak, π/2))``
            is below ``h + clearance``, else :data:`JUMP_SUCCESS` (0).
        """
        sb, single = self.check_states(s)
        ub = _actions(u, sb.shape[0]).copy()
        if self.u_noise > 0:
            ub += self.u_noise * _gen(seed).standard_normal(ub.shape)
        pitch = self.peak_pitch(sb, ub)
        lift = self.reach * np.sin(np.minimum(pitch, np.pi / 2))
        out = np.where(
            pitch > self.flip_pitch,
            JUMP_FLIPPED,
            np.where(lift < sb[:, 3] + self.clearance, JUMP_SHORT, JUMP_SUCCESS),
        ).astype(np.int64)
        return out[0] if single else out

    def success_band(self, s: ArrayLike) -> NDArray[np.float64]:
        """Noise-free interval ``(u_lo, u_hi]`` of successful actions.

        ``u_lo`` is where ``p_peak = p_flip``; ``u_hi`` where the front feet
        just clear the step. Rows with an empty band have ``u_lo >= u_hi``.

        Parameters
        ----------
        s : array_like, shape (N, 4)
            States.

        Returns
        -------
        ndarray, shape (N, 2)
            ``(u_lo, u_hi)`` of each state.
        """
        sb, _ = self.check_states(s)
        c = (self.push_rate * self.gyration + sb[:, 2]) ** 2 / (2 * self.gravity)
        p_clear = np.arcsin((sb[:, 3] + self.clearance) / self.reach)
        with np.errstate(divide="ignore"):
            x_lo = np.maximum(c / (self.flip_pitch - sb[:, 0]), self.x_min)
            x_hi = np.where(p_clear > sb[:, 0], c / (p_clear - sb[:, 0]), np.inf)
        return np.stack([x_lo - sb[:, 1], x_hi - sb[:, 1]], axis=1)
