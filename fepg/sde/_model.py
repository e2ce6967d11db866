"""Controlled jump-diffusion models: dx = F(t, x, u) dt + C(t, x) dw + h(t, x, marks) dP.

A model is data plus batched callables; it knows nothing about numerical schemes
or random numbers (those live in ``_noise`` and ``_schemes``). Shapes (and values)
are validated once per simulation by :meth:`JumpDiffusion.probe`; in the hot loop
the evaluation methods check only the shape of what the user's functions return
(O(1) per call), so a function whose output changes shape mid-run is named, not
broadcast.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["NOISE_FORMS", "Dimensions", "JumpDiffusion", "MarkSampler", "NoiseForm", "PoissonJumps"]

NoiseForm = Literal["general", "diagonal", "additive"]
NOISE_FORMS: tuple[str, ...] = ("general", "diagonal", "additive")

MarkSampler = Callable[[np.random.Generator, int], NDArray[np.float64]]


def _n_positional(fn: Callable, name: str) -> int:
    """Number of positional parameters ``fn`` accepts (``*args`` counts as many)."""
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):  # builtins, ufuncs: assume the fullest form
        return -1
    n = 0
    for p in sig.parameters.values():
        if p.kind is p.VAR_POSITIONAL:
            return -1
        if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) and p.default is p.empty:
            n += 1
    if n == 0:
        raise TypeError(f"{name} must accept positional arguments, got signature {sig}")
    return n


def _shape_error(fn_name: str, expected: tuple, got: object) -> ValueError:
    got_shape = getattr(got, "shape", None)
    what = f"shape {got_shape}" if got_shape is not None else f"a {type(got).__name__}"
    return ValueError(f"{fn_name} must return an array of shape {expected}, got {what}")


def _checked(value: object, shape: tuple, fn_name: str) -> NDArray[np.float64]:
    """O(1) on the hot path: ``value`` itself when it is a float array of ``shape``."""
    if value.__class__ is np.ndarray and value.shape == shape:
        return value
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise _shape_error(fn_name, shape, value) from None
    if arr.shape != shape:
        raise _shape_error(fn_name, shape, arr)
    return arr


def _as_float_array(
    value: object, fn_name: str, expected: tuple, finite: bool = False, t: float = 0.0
) -> NDArray[np.float64]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise _shape_error(fn_name, expected, value) from exc
    if arr.shape != expected:
        raise _shape_error(fn_name, expected, value)
    if finite and not np.all(np.isfinite(arr)):
        raise ValueError(f"{fn_name} returned NaN or inf at t = {t:.6g} (its first call)")
    return arr


@dataclass(frozen=True)
class Dimensions:
    """Sizes of a model instance: state n, Brownian m, control p, counters q.

    Attributes
    ----------
    n : int
        State dimension.
    m : int
        Number of Brownian motions (columns of C; m = n for diagonal noise).
    p : int
        Control dimension (0 when the drift takes no control).
    q : int
        Number of Poisson counters (0 without jumps).
    """

    n: int
    m: int
    p: int
    q: int


class PoissonJumps:
    """Compound Poisson jumps ``h(t, x, marks) dP`` with ``q`` independent counters.

    Parameters
    ----------
    rates : array_like, shape (q,)
        Constant intensities ``nu_i >= 0`` (``E dP_i = nu_i dt``).
    amplitude : callable
        ``amplitude(t, x)`` or, with marks, ``amplitude(t, x, marks)``; ``t`` is a
        float, ``x`` has shape (K, n) and ``marks`` shape (K, q). Returns the jump
        of the state caused by one event of each counter, shape (K, n, q). In a
        row, the column of the counter that fired holds the event's mark; the
        other columns hold NaN and their results are ignored.
    marks : callable, optional
        ``marks(rng, size) -> ndarray (size,)`` draws one mark per jump event,
        e.g. ``lambda rng, s: rng.lognormal(mu, delta, s)`` for Merton's model.
        One distribution is shared by all counters.

    Examples
    --------
    Merton's jump diffusion: log-normal multiplicative jumps ``x -> x * Y``

    >>> jumps = PoissonJumps(
    ...     rates=[0.5],
    ...     amplitude=lambda t, x, y: x[:, :, None] * (y[:, None, :] - 1.0),
    ...     marks=lambda rng, size: rng.lognormal(-0.1, 0.2, size),
    ... )
    """

    def __init__(
        self,
        rates: ArrayLike,
        amplitude: Callable[..., ArrayLike],
        marks: MarkSampler | None = None,
    ) -> None:
        try:
            r = np.atleast_1d(np.asarray(rates, dtype=float))
        except (TypeError, ValueError) as exc:
            raise TypeError(f"rates must be an array of floats, got {rates!r}") from exc
        if r.ndim != 1 or r.size == 0:
            raise ValueError(f"rates must have shape (q,) with q >= 1, got shape {r.shape}")
        if not np.all(np.isfinite(r)) or np.any(r < 0):
            raise ValueError(f"rates must be finite and >= 0, got {r.tolist()}")
        if not callable(amplitude):
            raise TypeError(f"amplitude must be callable, got {type(amplitude).__name__}")
        if marks is not None and not callable(marks):
            raise TypeError(f"marks must be callable (rng, size) -> array, got {marks!r}")
        n_args = _n_positional(amplitude, "amplitude")
        if marks is not None and n_args == 2:
            raise TypeError("amplitude must take (t, x, marks) when marks are given")
        if marks is None and n_args == 3:
            raise TypeError("amplitude takes (t, x, marks) but no marks sampler was given")
        self.rates = r
        self.amplitude = amplitude
        self.marks = marks

    @property
    def q(self) -> int:
        """Number of Poisson counters."""
        return self.rates.size

    def jump_sizes(
        self, t: float, x: NDArray[np.float64], marks: NDArray[np.float64] | None
    ) -> NDArray[np.float64]:
        """Jump of each counter, shape (K, n, q).

        Calls ``amplitude(t, x)``, or ``amplitude(t, x, marks)`` when the jumps
        have a mark sampler.

        Parameters
        ----------
        t : float
            Time argument passed to the amplitude.
        x : ndarray, shape (K, n)
            Pre-jump states.
        marks : ndarray, shape (K, q), or None
            Marks per row and counter (NaN in the columns of counters that did
            not fire); ignored when the jumps have no mark sampler.

        Returns
        -------
        ndarray, shape (K, n, q)
            Column ``i`` is the jump of the state caused by one event of counter i.
        """
        if self.marks is None:
            return self.amplitude(t, x)
        return self.amplitude(t, x, marks)

    def draw_marks(self, rng: np.random.Generator, size: int) -> NDArray[np.float64]:
        """Marks for ``size`` events (ones when the model has no marks).

        Parameters
        ----------
        rng : numpy.random.Generator
            Generator passed to the mark sampler.
        size : int
            Number of events.

        Returns
        -------
        ndarray, shape (size,)
            One mark per event.

        Raises
        ------
        ValueError
            If the mark sampler does not return shape (size,).
        """
        if self.marks is None:
            return np.ones(size)
        out = np.asarray(self.marks(rng, size), dtype=float)
        if out.shape != (size,):
            raise _shape_error("marks sampler", (size,), out)
        return out


class JumpDiffusion:
    r"""Controlled jump diffusion ``dx = F(t, x, u) dt + C(t, x) dw + h(t, x, marks) dP`` (Itô).

    Parameters
    ----------
    drift : callable
        ``drift(t, x)`` or ``drift(t, x, u)`` with ``t`` a float, ``x`` shape (K, n)
        and ``u`` shape (K, p); returns F, shape (K, n).
    diffusion : callable or array_like
        Depends on ``noise``:

        - ``"general"``: ``diffusion(t, x)`` returns C, shape (K, n, m);
        - ``"diagonal"``: ``diffusion(t, x)`` returns the diagonal of C, shape
          (K, n), with m = n independent Brownian motions;
        - ``"additive"``: a constant array C of shape (n, m), or ``diffusion(t)``
          returning one (state-independent noise).
    jumps : PoissonJumps, optional
        Poisson jump part; ``None`` for a pure diffusion.
    noise : {"general", "diagonal", "additive"}
        Declared structure of C; the cheaper forms let schemes skip work.
    diffusion_derivative : callable, optional
        For ``noise="diagonal"`` only: ``diffusion_derivative(t, x)`` returns
        ``dC_ii/dx_i``, shape (K, n). Required by the Milstein scheme.
    name : str, optional
        Used in error messages.

    Notes
    -----
    The model is only data and batched callables. Every function receives the
    whole batch of K paths at once, so nothing loops over paths in Python.
    """

    def __init__(
        self,
        drift: Callable[..., ArrayLike],
        diffusion: Callable[..., ArrayLike] | ArrayLike,
        jumps: PoissonJumps | None = None,
        *,
        noise: NoiseForm = "general",
        diffusion_derivative: Callable[..., ArrayLike] | None = None,
        name: str = "JumpDiffusion",
    ) -> None:
        if not callable(drift):
            raise TypeError(f"drift must be callable, got {type(drift).__name__}")
        if not isinstance(name, str):
            raise TypeError(f"name must be a str, got {type(name).__name__}")
        if noise not in NOISE_FORMS:
            raise ValueError(f"noise must be one of {NOISE_FORMS}, got {noise!r}")
        if jumps is not None and not isinstance(jumps, PoissonJumps):
            raise TypeError(f"jumps must be a PoissonJumps or None, got {type(jumps).__name__}")
        n_drift = _n_positional(drift, "drift")
        if n_drift not in (-1, 2, 3):
            raise TypeError(f"drift must take (t, x) or (t, x, u), it takes {n_drift} arguments")
        self.takes_control = n_drift != 2
        self.constant_diffusion: NDArray[np.float64] | None = None
        if noise == "additive" and not callable(diffusion):
            c = np.asarray(diffusion, dtype=float)
            if c.ndim != 2:
                raise ValueError(f"additive diffusion must have shape (n, m), got shape {c.shape}")
            if not np.all(np.isfinite(c)):
                raise ValueError("additive diffusion matrix contains NaN or inf")
            self.constant_diffusion = c
            self._constant_diffusion_t = np.ascontiguousarray(c.T)  # dw @ C^T, BLAS-friendly
        elif not callable(diffusion):
            raise TypeError(
                f"diffusion must be callable for noise={noise!r}; only noise='additive' "
                "accepts a constant matrix"
            )
        if diffusion_derivative is not None:
            if noise != "diagonal":
                raise ValueError("diffusion_derivative is only used with noise='diagonal'")
            if not callable(diffusion_derivative):
                raise TypeError("diffusion_derivative must be callable (t, x) -> (K, n)")
        self.drift = drift
        self.diffusion = diffusion
        self.jumps = jumps
        self.noise = noise
        self.diffusion_derivative = diffusion_derivative
        self.name = name

    # -- evaluation (unchecked; `probe` validates shapes once) -----------------
    def drift_at(
        self, t: float, x: NDArray[np.float64], u: NDArray[np.float64] | None
    ) -> NDArray[np.float64]:
        """F(t, x, u), shape (K, n), its shape checked (O(1); values: see :meth:`probe`).

        Parameters
        ----------
        t : float
            Time.
        x : ndarray, shape (K, n)
            States.
        u : ndarray, shape (K, p), or None
            Controls; not passed on when the drift takes only ``(t, x)``.

        Returns
        -------
        ndarray, shape (K, n)
            What the user's drift returns (as a float array).
        """
        f = self.drift(t, x, u) if self.takes_control else self.drift(t, x)
        return _checked(f, x.shape, f"{self.name} drift")

    def diffusion_at(self, t: float, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """C in its declared form: (K, n, m) general, (K, n) diagonal, (n, m) additive.

        Parameters
        ----------
        t : float
            Time.
        x : ndarray, shape (K, n)
            States; not used for additive noise (``diffusion(t)`` or the
            constant matrix).

        Returns
        -------
        ndarray, shape (K, n, m), (K, n) or (n, m)
            Its leading dimensions checked (O(1); m is checked against the noise by
            :meth:`apply_diffusion`, values by :meth:`probe`); the constant matrix
            itself, not a copy, for constant additive noise.
        """
        if self.constant_diffusion is not None:
            return self.constant_diffusion
        if self.noise == "diagonal":
            return _checked(self.diffusion(t, x), x.shape, f"{self.name} diffusion (diagonal)")
        if self.noise == "additive":
            c, lead = self.diffusion(t), x.shape[1:]
        else:
            c, lead = self.diffusion(t, x), x.shape
        if c.__class__ is not np.ndarray or c.shape[:-1] != lead:  # O(1)
            try:
                arr = np.asarray(c, dtype=float)
            except (TypeError, ValueError):
                arr = None
            if arr is None or arr.shape[:-1] != lead or arr.ndim != len(lead) + 1:
                want = (*lead, "m")
                raise _shape_error(f"{self.name} diffusion ({self.noise})", want, c)
            c = arr
        return c

    def diffusion_matrix(self, t: float, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """The full C, shape (K, n, m), whatever the declared form.

        Parameters
        ----------
        t : float
            Time.
        x : ndarray, shape (K, n)
            States.

        Returns
        -------
        ndarray, shape (K, n, m)
            Diagonal noise is expanded to (K, n, n) matrices (m = n); additive
            noise is a read-only broadcast view of the (n, m) matrix.
        """
        c = np.asarray(self.diffusion_at(t, x), dtype=float)
        k, n = x.shape
        if self.noise == "diagonal":
            out = np.zeros((k, n, n))
            idx = np.arange(n)
            out[:, idx, idx] = c
            return out
        if self.noise == "additive":
            return np.broadcast_to(c, (k, *c.shape))
        return c

    def apply_diffusion(
        self, c: NDArray[np.float64], dw: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """C dw for a batch: c in declared form, dw shape (K, m); returns (K, n).

        Parameters
        ----------
        c : ndarray, shape (K, n, m), (K, n) or (n, m)
            Diffusion in the declared form, as returned by :meth:`diffusion_at`.
        dw : ndarray, shape (K, m)
            Brownian increments (m = n for diagonal noise).

        Returns
        -------
        ndarray, shape (K, n)
            ``C dw`` per path.
        """
        if self.noise == "diagonal":
            return c * dw
        if c.shape[-1] != dw.shape[1]:  # O(1): m of a callable C must stay that of the noise
            raise ValueError(
                f"{self.name} diffusion ({self.noise}) returned {c.shape[-1]} columns (m) but "
                f"the noise has m = {dw.shape[1]} Brownian motions (its first call's m)"
            )
        if self.noise == "additive":
            if c is self.constant_diffusion:
                return dw @ self._constant_diffusion_t
            return dw @ np.ascontiguousarray(c.T)
        return np.einsum("knm,km->kn", c, dw)

    # -- validation -------------------------------------------------------------
    def probe(
        self,
        t0: float,
        x: NDArray[np.float64],
        u: NDArray[np.float64] | None,
        *,
        check_finite: bool = False,
    ) -> Dimensions:
        """Evaluate every function once on the batch ``x`` and check all shapes.

        Parameters
        ----------
        t0 : float
            Time of the evaluation.
        x : ndarray, shape (K, n)
            States.
        u : ndarray, shape (K, p), or None
            Controls, when a policy is used.
        check_finite : bool
            Also refuse outputs holding NaN or inf (naming the function).

        Returns
        -------
        Dimensions
            n, m, p and q of this model.
        """
        if not isinstance(x, np.ndarray) or x.ndim != 2:
            raise ValueError(f"x must be a batch of states (K, n), got shape {np.shape(x)}")
        k, n = x.shape
        fin = {"finite": check_finite, "t": float(t0)}
        if self.takes_control and u is None:
            raise TypeError(f"{self.name}: drift takes (t, x, u) but no policy was given")
        if not self.takes_control and u is not None:
            raise TypeError(f"{self.name}: a policy was given but drift takes only (t, x)")
        p = 0 if u is None else u.shape[1]
        f = self.drift_at(t0, x, u)
        _as_float_array(f, f"{self.name} drift", (k, n), **fin)
        c = self.diffusion_at(t0, x)
        if self.noise == "diagonal":
            _as_float_array(c, f"{self.name} diffusion (diagonal)", (k, n), **fin)
            m = n
            if self.diffusion_derivative is not None:
                d = self.diffusion_derivative(t0, x)
                _as_float_array(d, f"{self.name} diffusion_derivative", (k, n), **fin)
        else:
            try:
                c = np.asarray(c, dtype=float)
            except (TypeError, ValueError):
                raise _shape_error(f"{self.name} diffusion ({self.noise})", ("...",), c) from None
            if self.noise == "additive":
                if c.ndim != 2 or c.shape[0] != n:
                    raise _shape_error(f"{self.name} diffusion (additive)", (n, "m"), c)
                m = c.shape[1]
            else:
                if c.ndim != 3 or c.shape[:2] != (k, n):
                    raise _shape_error(f"{self.name} diffusion (general)", (k, n, "m"), c)
                m = c.shape[2]
            _as_float_array(c, f"{self.name} diffusion ({self.noise})", c.shape, **fin)
        q = 0
        if self.jumps is not None:
            q = self.jumps.q
            marks = None if self.jumps.marks is None else np.ones((k, q))
            h = self.jumps.jump_sizes(t0, x, marks)
            _as_float_array(h, f"{self.name} jump amplitude", (k, n, q), **fin)
        return Dimensions(n=n, m=m, p=p, q=q)
