"""A user's own CasADi model as a fepg system: :func:`casadi_system`.

The model is the continuous-time SDE ``ds = F(s, u; ρ(t)) dt + G(s; ρ(t)) dW`` given
as CasADi expressions of the user's own symbols (or as ``casadi.Function`` objects).
The discrete step is built from it exactly as the shipped systems build theirs, with
``ΔW_k = √dt ξ_k``:

- ``integrator="euler"`` (Euler–Maruyama; equal to :func:`fepg.sde.simulate` with the
  Euler scheme on the same increments)::

      s_{k+1} = s_k + F(s_k, u_k) dt + G(s_k) √dt ξ_k

- ``integrator="semi_implicit"`` (symplectic Euler), for a state ``s = (q, v)`` of
  positions and velocities whose drift is ``F = (v, a(q, v, u))`` and whose noise
  enters the velocities only (``G = [0; G_v]``)::

      v_{k+1} = v_k + a(q_k, v_k, u_k) dt + G_v(s_k) √dt ξ_k,   q_{k+1} = q_k + v_{k+1} dt

Other splittings are not defined and are refused. The result is a
:class:`DiscreteSystem`: ``step``, ``rollout``, exact ``jacobians`` (``ca.jacobian`` of
the step), ``drift`` / ``diffusion`` and :meth:`DiscreteSystem.sde`.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from fepg.sde.checks import output_array, positive

from ._discrete import INTEGRATORS, DiscreteSystem

__all__ = ["casadi_system"]

_KINDS = (ca.SX, ca.MX)


def _kind_name(value: Any) -> str:
    return type(value).__name__


def _symbols(value: Any, name: str, kind: type | None) -> Any:
    """Check a column of purely symbolic SX (or MX) entries; return it."""
    if not isinstance(value, _KINDS):
        raise TypeError(
            f"{name} must be a casadi.SX (or casadi.MX) column of symbols, e.g. "
            f"casadi.SX.sym({name!r}, n), got {_kind_name(value)}"
        )
    if kind is not None and type(value) is not kind:
        raise TypeError(
            f"{name} must be a casadi.{kind.__name__} like state, got casadi.{_kind_name(value)}"
        )
    if value.shape[1] != 1 or value.shape[0] < 1:
        raise ValueError(
            f"{name} must be a column of symbols, shape (size, 1) with size >= 1, got shape "
            f"{value.shape}"
        )
    if not value.is_valid_input():
        raise ValueError(
            f"{name} must hold only symbols (casadi.{_kind_name(value)}.sym, or vertcat of "
            f"them), not expressions; got {value}"
        )
    return value


def _disjoint(named: Sequence[tuple[str, Any]]) -> None:
    """Refuse a symbol declared twice (in state and control, say)."""
    seen: list[tuple[str, Any]] = []
    for name, sym in named:
        for v in ca.symvar(sym):
            for other, w in seen:
                if ca.is_equal(v, w):
                    raise ValueError(f"symbol {v} is in both {other} and {name}")
            seen.append((name, v))


def _free(expr: Any, inputs: Sequence[tuple[str, Any]], name: str, refused: tuple) -> None:
    """Refuse an expression that depends on symbols other than the declared inputs."""
    if refused and ca.depends_on(expr, refused[1]):
        others = ", ".join(n for n, sym in inputs if sym.numel() > 0)
        raise ValueError(f"{name} must not depend on {refused[0]}, only on {others}; it does")
    known = [v for _, sym in inputs for v in ca.symvar(sym)]
    free = [v for v in ca.symvar(expr) if not any(ca.is_equal(v, w) for w in known)]
    if free:
        args = ", ".join(n for n, sym in inputs if sym.numel() > 0)
        raise ValueError(
            f"{name} depends on symbols that are not declared in {args}: "
            f"{', '.join(str(v) for v in free)}"
        )


def _call(fn: ca.Function, name: str, kind: type, inputs: Sequence[tuple[str, Any]]) -> Any:
    """Call a user's casadi.Function on the declared symbols; the last input (params) optional."""
    with_params = inputs[-1][1].numel() > 0
    allowed = [len(inputs) - 1] + ([len(inputs)] if with_params else [])
    n_in = fn.n_in()
    if n_in not in allowed:
        want = " or ".join("(" + ", ".join(n for n, _ in inputs[:k]) + ")" for k in allowed)
        extra = "" if with_params else " (params is not given)"
        raise ValueError(
            f"{name} must be a casadi.Function of {want}{extra}, it takes {n_in} inputs"
        )
    for i, (arg, sym) in enumerate(inputs[:n_in]):
        if fn.size_in(i) != sym.shape:
            raise ValueError(
                f"{name} input {i} ({arg}) must have shape {sym.shape}, the Function declares "
                f"{fn.size_in(i)}"
            )
    if fn.n_out() != 1:
        raise ValueError(f"{name} must be a casadi.Function with 1 output, it has {fn.n_out()}")
    try:
        return fn.call([sym for _, sym in inputs[:n_in]])[0]
    except RuntimeError as exc:
        raise TypeError(
            f"{name}: the casadi.Function could not be evaluated on casadi.{kind.__name__} "
            f"symbols ({str(exc).splitlines()[-1]})"
        ) from None


def _expression(
    value: Any,
    name: str,
    kind: type,
    inputs: Sequence[tuple[str, Any]],
    refused: tuple = (),
) -> Any:
    """An expression of the declared inputs, or a casadi.Function called on them."""
    if isinstance(value, ca.Function):
        return _call(value, name, kind, inputs)
    if isinstance(value, (list, tuple)):
        try:
            value = ca.vertcat(*value)
        except (NotImplementedError, TypeError, RuntimeError) as exc:
            raise TypeError(f"{name}: could not stack the entries with vertcat ({exc})") from None
    if isinstance(value, (ca.DM, numbers.Real, np.ndarray)) and not isinstance(value, bool):
        try:
            value = kind(ca.DM(value))
        except (NotImplementedError, TypeError, RuntimeError):
            raise TypeError(f"{name} must be an array of numbers, got {value!r:.80}") from None
    if not isinstance(value, _KINDS):
        raise TypeError(
            f"{name} must be a casadi.{kind.__name__} expression or a casadi.Function, got "
            f"{_kind_name(value)}"
        )
    if type(value) is not kind:
        raise TypeError(
            f"{name} is a casadi.{_kind_name(value)} expression but state is casadi."
            f"{kind.__name__}: use one symbol type throughout"
        )
    _free(value, inputs, name, refused)
    return value


def _names(value: Any, size: int, name: str) -> tuple[str, ...]:
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise TypeError(f"{name} must be a sequence of str, got {value!r}")
    out = tuple(value)
    if not all(isinstance(v, str) for v in out):
        raise TypeError(f"{name} must be a sequence of str, got {value!r}")
    if out and len(out) != size:
        raise ValueError(f"{name} must hold {size} names (or none), got {len(out)}")
    return out


def _semi_implicit_halves(s: ca.SX, drift: ca.SX, diffusion: ca.SX) -> int:
    """n/2 after checking ``s = (q, v)``, ``F[:n/2] = v`` and ``G[:n/2] = 0``."""
    n = s.numel()
    rule = (
        'integrator="semi_implicit" needs state = (q, v), positions then velocities of '
        "equal size, with drift[:n/2] = state[n/2:] (q̇ = v) and no noise on q"
    )
    if n % 2:
        raise ValueError(f"{rule}; state has n = {n}, an odd size")
    h = n // 2
    for i in range(h):
        if not ca.is_equal(drift[i], s[h + i], 1):
            raise ValueError(f"{rule}; drift[{i}] = {drift[i]} is not state[{h + i}] = {s[h + i]}")
    if diffusion.numel() and not ca.SX(diffusion[:h, :]).is_zero():
        raise ValueError(f"{rule}; diffusion[:{h}, :] = {diffusion[:h, :]} is not zero")
    return h


class _CasadiSystem(DiscreteSystem):
    """A :class:`DiscreteSystem` built by :func:`casadi_system` (see there)."""

    def __init__(
        self,
        *,
        name: str,
        state_names: tuple[str, ...],
        control_names: tuple[str, ...],
        dt: float,
        integrator: str,
        parameters: Callable[[NDArray[np.float64]], ArrayLike] | None,
        symbols: tuple[ca.SX, ca.SX, ca.SX, ca.SX],
        drift: ca.SX,
        diffusion: ca.SX,
        s_next: ca.SX,
    ) -> None:
        self.name = name
        self.state_names = state_names
        self.control_names = control_names
        self.dt = dt
        self.integrator = integrator
        self._parameters = parameters
        s, u, xi, rho = symbols
        self._build(s, u, xi, rho, drift, diffusion, s_next)

    def __repr__(self) -> str:
        return (
            f"casadi_system(name={self.name!r}, n_states={self.n_states}, "
            f"n_controls={self.n_controls}, n_noise={self.n_noise}, n_params={self.n_params}, "
            f"dt={self.dt}, integrator={self.integrator!r})"
        )

    def parameters(self, t: ArrayLike) -> NDArray[np.float64]:
        """ρ(t) from the ``parameters`` callable given to :func:`casadi_system`.

        Parameters
        ----------
        t : array_like, shape (K,)
            Times.

        Returns
        -------
        ndarray, shape (K, n_params)
            ρ(t), checked for shape and finiteness at every call.
        """
        times = np.atleast_1d(np.asarray(t, dtype=float))
        if self._parameters is None:
            return np.zeros((times.size, 0))
        return output_array(
            self._parameters(times), (times.size, self.n_params), f"{self.name}: parameters"
        )


def casadi_system(
    state: Any,
    control: Any,
    drift: Any,
    diffusion: Any = None,
    *,
    dt: float,
    integrator: str = "euler",
    params: Any = None,
    parameters: Callable[[NDArray[np.float64]], ArrayLike] | None = None,
    name: str = "system",
    state_names: Sequence[str] = (),
    control_names: Sequence[str] = (),
) -> DiscreteSystem:
    """A :class:`DiscreteSystem` from the user's own CasADi model ``ds = F dt + G dW``.

    Parameters
    ----------
    state : casadi.SX, shape (n, 1)
        The state symbols s (``casadi.SX.sym("s", n)`` or a ``vertcat`` of symbols).
        ``casadi.MX`` symbols are accepted too; the model is then expanded to SX
        (``Function.expand``), so it may use only operations SX supports.
    control : casadi.SX, shape (m, 1)
        The control symbols u, of the same type as ``state`` (m >= 1).
    drift : casadi.SX, shape (n, 1), or casadi.Function
        The continuous-time drift F: an expression of ``state``, ``control`` (and
        ``params``), a list of n scalar expressions, or a ``casadi.Function``
        ``(s[n], u[m]) -> F[n]`` (or ``(s, u, rho) -> F`` with ``params``).
    diffusion : casadi.SX, shape (n, m_noise), or casadi.Function, optional
        The continuous-time diffusion G: an expression of ``state`` (and ``params``,
        not of ``control``), or a ``casadi.Function`` ``(s) -> G`` (or
        ``(s, rho) -> G``); its columns are the m_noise Brownian motions (n_noise of
        the system). ``None``: a deterministic system, n_noise = 0.
    dt : float
        Step length [s], > 0.
    integrator : {"euler", "semi_implicit"}
        ``"euler"``: ``s' = s + F dt + G √dt ξ``. ``"semi_implicit"``: for
        ``s = (q, v)`` with ``F[:n/2] = v`` exactly and no noise on q:
        ``v' = v + F[n/2:] dt + G[n/2:] √dt ξ``, ``q' = q + v' dt``.
    params : casadi.SX, shape (P, 1), optional
        Symbols ρ of known time-varying data (a reference, a schedule) that drift and
        diffusion may depend on; their values come from ``parameters``.
    parameters : callable, optional
        ``parameters(t (K,)) -> ρ(t) (K, P)``; required with ``params``.
    name : str
        A CasADi name (a letter, then letters, digits and single underscores); names
        the built Functions and the SDE.
    state_names : sequence of str
        n names for reports (or none).
    control_names : sequence of str
        m names for reports (or none).

    Returns
    -------
    DiscreteSystem
        ``step(t, s, u, xi)``, ``rollout``, exact ``jacobians`` (from CasADi),
        ``drift``, ``diffusion`` and ``sde()``; it meets :class:`System`.

    Raises
    ------
    TypeError
        A symbol, expression or Function of the wrong type.
    ValueError
        A wrong shape, a symbol not declared, a duplicated symbol, a non-positive
        ``dt``, an unknown ``integrator`` or a model the semi-implicit step does not fit;
        the message names the argument, what was expected and what was given.

    Examples
    --------
    >>> import casadi as ca
    >>> s, u = ca.SX.sym("s", 2), ca.SX.sym("u")
    >>> pendulum = casadi_system(
    ...     s, u, ca.vertcat(s[1], -9.81 * ca.sin(s[0]) + u), ca.vertcat(0, 0.1), dt=0.01
    ... )
    >>> pendulum.step(0.0, [0.0, 1.0], [0.0]).round(6)
    array([0.01, 1.  ])
    """
    dt = positive(dt, "dt")
    if not isinstance(integrator, str) or integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
    if not isinstance(name, str) or not ca.Function.check_name(f"{name}_step"):
        raise ValueError(
            "name must be a CasADi name: a letter, then letters, digits and single "
            f"underscores, not ending with an underscore; got {name!r}"
        )
    s = _symbols(state, "state", None)
    kind = type(s)
    u = _symbols(control, "control", kind)
    if params is None:
        if parameters is not None:
            raise ValueError("parameters (the values ρ(t)) was given without params (symbols ρ)")
        rho = kind.sym("rho", 0)
    else:
        rho = _symbols(params, "params", kind)
        if not callable(parameters):
            raise TypeError(
                "params needs parameters, a callable t (K,) -> ρ(t) (K, "
                f"{rho.numel()}), got {parameters!r}"
            )
    _disjoint([("state", s), ("control", u), ("params", rho)])
    n, m = s.numel(), u.numel()
    names = (
        _names(state_names, n, "state_names"),
        _names(control_names, m, "control_names"),
    )
    f = _expression(drift, "drift", kind, [("state", s), ("control", u), ("params", rho)])
    if f.shape != (n, 1):
        raise ValueError(f"drift must have shape (n, 1) = ({n}, 1), got shape {f.shape}")
    if diffusion is None:
        g = kind(n, 0)
    else:
        g = _expression(
            diffusion, "diffusion", kind, [("state", s), ("params", rho)], ("control", u)
        )
        if g.shape[0] != n or g.shape[1] < 1:
            raise ValueError(
                f"diffusion must have shape (n, m_noise) = ({n}, m_noise) with m_noise >= 1 "
                f"(one column per Brownian motion), got shape {g.shape}"
            )
    if kind is ca.MX:  # to SX, on new symbols
        try:
            model = ca.Function(f"{name}_model", [s, u, rho], [f, g]).expand()
        except RuntimeError as exc:
            raise TypeError(
                f"the MX model cannot be expanded to SX ({str(exc).splitlines()[-1]}); "
                "write drift and diffusion with casadi.SX"
            ) from None
        s, u, rho = ca.SX.sym("s", n), ca.SX.sym("u", m), ca.SX.sym("rho", rho.numel())
        f, g = model(s, u, rho)
    xi = ca.SX.sym("xi", g.shape[1])
    if integrator == "euler":
        s_next = s + f * dt + g @ (np.sqrt(dt) * xi)
    else:
        h = _semi_implicit_halves(s, f, g)
        v_next = s[h:] + f[h:] * dt + g[h:, :] @ (np.sqrt(dt) * xi)
        s_next = ca.vertcat(s[:h] + v_next * dt, v_next)
    return _CasadiSystem(
        name=name,
        state_names=names[0],
        control_names=names[1],
        dt=dt,
        integrator=integrator,
        parameters=parameters,
        symbols=(s, u, xi, rho),
        drift=f,
        diffusion=g,
        s_next=s_next,
    )
